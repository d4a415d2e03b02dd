//! The error type of the signal-processing functions.

/// What went wrong in a signal-processing call. Every variant names the offending argument and
/// carries its value, so the message alone tells the caller what to fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SignalError {
    /// The filter order is outside `1..=MAX_ORDER`.
    #[error("filter order N must satisfy 1 <= N <= {max}, got {order}")]
    InvalidOrder {
        /// The requested order.
        order: usize,
        /// The largest accepted order.
        max: usize,
    },
    /// A critical frequency is outside the open interval (0, fs/2).
    #[error("{name} = {value} must satisfy 0 < {name} < fs/2 = {nyquist}")]
    CutoffOutOfRange {
        /// Which frequency (`Wn`, `Wn[0]` or `Wn[1]`).
        name: &'static str,
        /// The frequency as given (Hz when `fs` is given, else normalized to Nyquist = 1).
        value: f64,
        /// The Nyquist frequency in the same unit (1 when normalized).
        nyquist: f64,
    },
    /// The two band edges are not increasing.
    #[error("band edges must satisfy Wn[0] < Wn[1], got Wn = [{low}, {high}]")]
    BandEdgesNotIncreasing {
        /// `Wn[0]`.
        low: f64,
        /// `Wn[1]`.
        high: f64,
    },
    /// A scalar argument is outside its domain.
    #[error("{name} = {value} is invalid: must be {requirement}")]
    InvalidValue {
        /// The argument.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A count or length argument is outside its domain.
    #[error("{name} = {value} is invalid: {requirement}")]
    InvalidCount {
        /// The argument.
        name: &'static str,
        /// Its value.
        value: usize,
        /// What it must be.
        requirement: String,
    },
    /// A single sample fed to an online filter is NaN or infinite (the state is left unchanged).
    #[error("{name} = {value} is not finite")]
    NonFinite {
        /// The argument.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An element of an input array is NaN or infinite.
    #[error("{name}[{index}] = {value} is not finite")]
    NonFiniteSample {
        /// The array.
        name: &'static str,
        /// The first offending index.
        index: usize,
        /// The value there.
        value: f64,
    },
    /// An input array is too short for the operation.
    #[error("{name} has {len} samples; {requirement}")]
    TooShort {
        /// The array.
        name: &'static str,
        /// Its length.
        len: usize,
        /// What the operation needs.
        requirement: String,
    },
    /// Two arrays that must have the same length do not.
    #[error("{name_a} has {len_a} samples but {name_b} has {len_b} samples; they must match")]
    LengthMismatch {
        /// First array.
        name_a: &'static str,
        /// Its length.
        len_a: usize,
        /// Second array.
        name_b: &'static str,
        /// Its length.
        len_b: usize,
    },
    /// A timestamp or frequency array is not increasing.
    #[error(
        "{name} must be {requirement}, but {name}[{index}] = {value} follows {name}[{prev_index}] = {prev}"
    )]
    NotIncreasing {
        /// The array.
        name: &'static str,
        /// `"strictly increasing"` or `"non-decreasing"`.
        requirement: &'static str,
        /// Index of the offending element.
        index: usize,
        /// Its value.
        value: f64,
        /// Index of the element before it.
        prev_index: usize,
        /// The value before it.
        prev: f64,
    },
    /// A target point lies outside the range covered by the source points.
    #[error("{name}[{index}] = {value} lies outside the source range [{low}, {high}]")]
    OutsideRange {
        /// The array of targets.
        name: &'static str,
        /// Index of the offending target.
        index: usize,
        /// Its value.
        value: f64,
        /// First source point.
        low: f64,
        /// Last source point.
        high: f64,
    },
    /// A second-order-section array is malformed.
    #[error("sos section {section}: {message}")]
    InvalidSos {
        /// Index of the section.
        section: usize,
        /// What is wrong with it.
        message: String,
    },
    /// The MVC level does not exceed the rest level, so normalization (eq 7) is undefined.
    #[error("mvc = {mvc} must be greater than rest = {rest}")]
    MvcNotAboveRest {
        /// MVC level.
        mvc: f64,
        /// Rest level.
        rest: f64,
    },
    /// A rest level below zero, which no envelope has, given to power subtraction.
    #[error("rest = {rest} must be >= 0 to be subtracted in power")]
    NegativeRest {
        /// Rest level.
        rest: f64,
    },
    /// The power spectral density has no power in the band, so no median frequency exists.
    #[error(
        "pxx has zero total power in the band [{low}, {high}]; the median frequency is undefined"
    )]
    ZeroPower {
        /// Lower band edge used.
        low: f64,
        /// Upper band edge used.
        high: f64,
    },
    /// Filter design reached a state SciPy's algorithm asserts against (a defect, not bad input).
    #[error("internal filter-design error: {0}")]
    Design(&'static str),
}

/// Checks that every element of `x` is finite; the error names `name` and the first bad index.
pub(crate) fn check_finite(name: &'static str, x: &[f64]) -> Result<(), SignalError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SignalError::NonFiniteSample {
            name,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Checks that `x` is finite and strictly positive.
pub(crate) fn check_positive(name: &'static str, value: f64) -> Result<(), SignalError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SignalError::InvalidValue {
            name,
            value,
            requirement: "finite and > 0",
        })
    }
}
