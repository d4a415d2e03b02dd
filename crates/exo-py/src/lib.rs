//! Python bindings of the exo stack: the native module `exo._exo`.
//!
//! Thin by design: each area lives in its own file and converts numpy arrays and Python
//! arguments into the Rust types, validating at the edge; the math stays in the Rust crates.

use pyo3::prelude::*;

mod arm;
mod core;
mod experiment;
mod fuzzy;
mod gpr;
mod knee;
mod log;
mod mfac;
mod signal;
mod stiffness;

/// A Python ValueError with `e`'s message: how every binding reports a refused argument.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    pyo3::exceptions::PyValueError::new_err(e.to_string())
}

/// The native module `exo._exo`; the Python package `exo` re-exports it.
#[pymodule]
fn _exo(py: Python<'_>, m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    arm::register(py, m)?;
    core::register(py, m)?;
    experiment::register(py, m)?;
    fuzzy::register(py, m)?;
    gpr::register(py, m)?;
    knee::register(py, m)?;
    log::register(py, m)?;
    mfac::register(py, m)?;
    signal::register(py, m)?;
    stiffness::register(py, m)?;
    Ok(())
}
