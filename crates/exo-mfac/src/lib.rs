#![doc = include_str!("../README.md")]
// Clamping is written `x.max(lo).min(hi)` throughout: `f64::clamp` panics on NaN or crossed
// bounds, and a controller must not.
#![allow(clippy::manual_clamp)]

mod mfac;
pub mod horizon;
pub mod law;
pub mod settings;

pub use mfac::{Mfac, MfacError, MfacOutput, SolvePath};
pub use law::{
    AssistanceInput, AssistanceLaw, AssistanceOutput, AssistanceStatus, ConstantFraction,
    ForceLimits, NoAssistance, PAPER_CONSTANT_FRACTION,
};
pub use settings::{MfacSettings, MfacSettingsBuilder, SettingsError, TaylorOrder};
