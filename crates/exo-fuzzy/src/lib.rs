//! Mamdani fuzzy inference.
