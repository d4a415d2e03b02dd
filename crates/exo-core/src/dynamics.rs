//! Rigid-body dynamics on the compiled model: mass matrix, inverse and forward dynamics.
