//! What the controller gets from a model: the activation estimate `E` of the paper (the
//! predicted mean of eq 18, clamped to [0, 1] for the fatigue model of eq 8) together with the
//! raw mean, the predictive std, and whether the query lies outside the training data, so the
//! controller can fall back to a safe assistance level.

use crate::error::{GprError, PredictError};
use crate::kernel::MAX_INPUTS;
use crate::linalg::check_non_negative;

/// The axis-aligned box spanned by the training inputs (raw units), per input.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingBox {
    min: Vec<f64>,
    max: Vec<f64>,
}

impl TrainingBox {
    /// The box of row-major `n x d` inputs. `x` must be non-empty and finite (checked by the
    /// model constructors before this is called).
    pub(crate) fn of_rows(x: &[f64], d: usize) -> Self {
        let mut min = vec![f64::INFINITY; d];
        let mut max = vec![f64::NEG_INFINITY; d];
        for row in x.chunks_exact(d) {
            for j in 0..d {
                min[j] = min[j].min(row[j]);
                max[j] = max[j].max(row[j]);
            }
        }
        Self { min, max }
    }

    /// Builds a box from its bounds (as stored in a sparse model file).
    pub fn new(min: Vec<f64>, max: Vec<f64>) -> Result<Self, GprError> {
        if min.is_empty() {
            return Err(GprError::Empty {
                field: "training_box.min",
            });
        }
        if max.len() != min.len() {
            return Err(GprError::Length {
                field: "training_box.max",
                expected: min.len(),
                found: max.len(),
            });
        }
        for (index, (&lo, &hi)) in min.iter().zip(&max).enumerate() {
            if !lo.is_finite() {
                return Err(GprError::NonFinite {
                    field: "training_box.min",
                    index,
                    value: lo,
                });
            }
            if !hi.is_finite() {
                return Err(GprError::NonFinite {
                    field: "training_box.max",
                    index,
                    value: hi,
                });
            }
            if hi < lo {
                return Err(GprError::TrainingBoxMismatch {
                    bound: "max",
                    index,
                    stored: hi,
                    computed: lo,
                });
            }
        }
        Ok(Self { min, max })
    }

    /// Lower bound per input.
    pub fn min(&self) -> &[f64] {
        &self.min
    }

    /// Upper bound per input.
    pub fn max(&self) -> &[f64] {
        &self.max
    }

    /// Whether `x` lies inside the box widened on each side by `margin` times its width.
    #[inline]
    pub fn contains(&self, x: &[f64], margin: f64) -> bool {
        self.min
            .iter()
            .zip(&self.max)
            .zip(x)
            .all(|((&lo, &hi), &v)| {
                let pad = margin * (hi - lo);
                v >= lo - pad && v <= hi + pad
            })
    }
}

/// When an estimate is flagged as outside the training data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallbackPolicy {
    /// Widen the training box by this fraction of its width on each side before testing
    /// (0 = the strict box). Must be >= 0.
    pub box_margin: f64,
    /// Flag estimates whose predictive std (output units, white noise included as in
    /// scikit-learn) exceeds this bound; `None` disables the std test.
    pub max_std: Option<f64>,
}

impl Default for FallbackPolicy {
    fn default() -> Self {
        Self {
            box_margin: 0.0,
            max_std: None,
        }
    }
}

impl FallbackPolicy {
    /// Checks the policy against a model whose smallest possible std is `noise_floor`.
    pub(crate) fn validate(&self, noise_floor: f64) -> Result<(), GprError> {
        check_non_negative("fallback.box_margin", self.box_margin)?;
        if let Some(max_std) = self.max_std {
            if !max_std.is_finite() {
                return Err(GprError::NonFiniteValue {
                    field: "fallback.max_std",
                    value: max_std,
                });
            }
            if max_std <= 0.0 {
                return Err(GprError::NotPositive {
                    field: "fallback.max_std",
                    value: max_std,
                });
            }
            if max_std <= noise_floor {
                return Err(GprError::MaxStdBelowNoiseFloor {
                    max_std,
                    floor: noise_floor,
                });
            }
        }
        Ok(())
    }
}

/// One activation estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The estimate `E` fed to the fatigue model: the mean clamped to [0, 1].
    pub activation: f64,
    /// The predictive mean before clamping (eq 18, un-normalized).
    pub mean: f64,
    /// The predictive std (output units), or `None` when only the mean was computed.
    pub std: Option<f64>,
    /// The query lies outside the (margin-widened) training box.
    pub outside_training_box: bool,
    /// The predictive std exceeds the policy's `max_std`.
    pub std_above_bound: bool,
}

impl Estimate {
    pub(crate) fn new(
        mean: f64,
        std: Option<f64>,
        outside_training_box: bool,
        policy: &FallbackPolicy,
    ) -> Self {
        let std_above_bound = matches!((std, policy.max_std), (Some(s), Some(bound)) if s > bound);
        Self {
            activation: mean.clamp(0.0, 1.0),
            mean,
            std,
            outside_training_box,
            std_above_bound,
        }
    }

    /// Whether the query is outside the training data by any test of the policy: the
    /// controller should not trust `activation` and fall back.
    pub fn outside_training_data(&self) -> bool {
        self.outside_training_box || self.std_above_bound
    }
}

/// A model that estimates activation from (knee internal torque, knee flexion angle).
pub trait ActivationModel {
    /// Number of inputs.
    fn n_inputs(&self) -> usize;
    /// Predictive mean at `x` (eq 18, un-normalized), without allocating.
    fn predict_mean(&self, x: &[f64]) -> Result<f64, PredictError>;
    /// Predictive mean and std at `x`, using the model's preallocated scratch.
    fn predict_mean_std(&mut self, x: &[f64]) -> Result<(f64, f64), PredictError>;
    /// The training box.
    fn training_box(&self) -> &TrainingBox;
    /// The fallback policy.
    fn fallback_policy(&self) -> &FallbackPolicy;

    /// The clamped estimate with its std and fallback flags.
    fn estimate(&mut self, x: &[f64]) -> Result<Estimate, PredictError> {
        let (mean, std) = self.predict_mean_std(x)?;
        let outside = !self
            .training_box()
            .contains(x, self.fallback_policy().box_margin);
        Ok(Estimate::new(
            mean,
            Some(std),
            outside,
            self.fallback_policy(),
        ))
    }

    /// The clamped estimate from the mean only (cheaper); only the box test applies.
    fn estimate_mean_only(&self, x: &[f64]) -> Result<Estimate, PredictError> {
        let mean = self.predict_mean(x)?;
        let outside = !self
            .training_box()
            .contains(x, self.fallback_policy().box_margin);
        Ok(Estimate::new(mean, None, outside, self.fallback_policy()))
    }
}

/// Validates a query and divides it by the length scales (as scikit-learn does, `X / l`),
/// into a stack array.
#[inline(always)]
pub(crate) fn scaled_query(
    x: &[f64],
    n_inputs: usize,
    length_scale: &[f64; MAX_INPUTS],
) -> Result<[f64; MAX_INPUTS], PredictError> {
    if x.len() != n_inputs {
        return Err(PredictError::InputCount {
            expected: n_inputs,
            found: x.len(),
        });
    }
    let mut q = [0.0; MAX_INPUTS];
    for (j, &v) in x.iter().enumerate() {
        if !v.is_finite() {
            return Err(PredictError::NonFiniteInput { index: j, value: v });
        }
        q[j] = v / length_scale[j];
    }
    Ok(q)
}
