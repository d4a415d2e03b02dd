//! The crate's one error type. Construction errors name the variable, set or rule and carry the
//! bad value; the one run-time error ([`FuzzyError::NonFiniteInput`]) holds no heap data, so
//! returning it from `evaluate` allocates nothing.

use std::fmt;

/// Why a fuzzy system could not be built, or why one evaluation was refused.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum FuzzyError {
    /// An input to `evaluate` was NaN or infinite (finite inputs outside the universe are clamped).
    NonFiniteInput {
        /// Which input: 0 or 1.
        input: usize,
        /// The value received.
        value: f64,
    },
    /// A universe bound is not finite, or `min >= max`, or `max - min` overflows.
    InvalidUniverse {
        /// Lower bound given.
        min: f64,
        /// Upper bound given.
        max: f64,
    },
    /// A linguistic variable has no fuzzy sets.
    NoSets {
        /// The variable.
        variable: String,
    },
    /// A membership function's parameters are not finite, not ordered, or of zero width.
    InvalidMembership {
        /// The variable.
        variable: String,
        /// The set.
        set: String,
        /// Its parameters (a, b, c for a triangle; a, b, c, d for a trapezoid).
        params: Vec<f64>,
        /// What is wrong with them.
        reason: &'static str,
    },
    /// A set's support lies wholly outside its variable's universe, so it can never fire.
    SetOutsideUniverse {
        /// The variable.
        variable: String,
        /// The set.
        set: String,
    },
    /// Sets must be listed in strictly increasing order of where their core starts, with
    /// unique names, so that set indices order the linguistic terms (NB < NS < Z < ...).
    UnsortedSets {
        /// The variable.
        variable: String,
        /// The first set that breaks the order or repeats a name.
        set: String,
    },
    /// The rule base is empty.
    NoRules,
    /// A rule refers to a set index that its variable does not have, or to no input at all.
    RuleOutOfRange {
        /// Position of the rule in the rule base.
        rule: usize,
        /// The variable whose set index is out of range (`"none"` if the rule has no antecedent).
        variable: String,
        /// The index given.
        index: usize,
        /// How many sets the variable has.
        sets: usize,
    },
    /// A rule table's shape differs from the numbers of sets of the two inputs.
    TableShape {
        /// Rows x columns of the table.
        table: (usize, usize),
        /// Sets of input 0 x sets of input 1.
        sets: (usize, usize),
    },
    /// The output discretisation is unusable: fewer than 2 points, a step that is not finite
    /// and positive, too many points, or points that are not strictly increasing.
    InvalidDiscretisation {
        /// The field at fault (`points` or `step`).
        field: &'static str,
        /// The value given.
        value: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl fmt::Display for FuzzyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFiniteInput { input, value } => write!(f, "fuzzy input {input} is not finite: {value}"),
            Self::InvalidUniverse { min, max } => {
                write!(f, "invalid universe [{min}, {max}]: bounds must be finite with min < max")
            }
            Self::NoSets { variable } => write!(f, "variable `{variable}` has no fuzzy sets"),
            Self::InvalidMembership { variable, set, params, reason } => {
                write!(f, "set `{set}` of variable `{variable}` has invalid parameters {params:?}: {reason}")
            }
            Self::SetOutsideUniverse { variable, set } => {
                write!(f, "set `{set}` of variable `{variable}` lies outside the universe and can never fire")
            }
            Self::UnsortedSets { variable, set } => write!(
                f,
                "sets of variable `{variable}` must be sorted by core and uniquely named; `{set}` breaks this"
            ),
            Self::NoRules => write!(f, "the rule base is empty"),
            Self::RuleOutOfRange { rule, variable, index, sets } => {
                write!(f, "rule {rule} refers to set {index} of `{variable}`, which has {sets} sets")
            }
            Self::TableShape { table, sets } => {
                write!(f, "rule table is {}x{} but the inputs have {}x{} sets", table.0, table.1, sets.0, sets.1)
            }
            Self::InvalidDiscretisation { field, value, reason } => {
                write!(f, "invalid output discretisation: {field} = {value}: {reason}")
            }
        }
    }
}

impl std::error::Error for FuzzyError {}
