#![doc = include_str!("../README.md")]

mod defuzz;
mod engine;
mod error;
mod membership;
mod rulebase;
pub mod rules;
mod variable;

pub use defuzz::{Discretisation, MAX_POINTS};
pub use engine::{Defuzzifier, Inference, Mamdani, Settings, Status};
pub use error::FuzzyError;
pub use membership::MembershipFn;
pub use rulebase::{Connective, Rule, RuleBase};
pub use variable::{FuzzySet, LinguisticVariable, Term, Universe};
