//! A sparse GP for bounded inference time (the paper's Sec. IV future work): the variational
//! free energy (VFE) approximation of Titsias (2009) with `M` inducing points taken from the
//! training inputs, built from an exact model's training set and hyperparameters.
//!
//! With `u` the latent values at inducing inputs `Z`, `K_uu = k(Z, Z) + jitter I`,
//! `K_uf = k(Z, X)`, `sigma^2 = noise_level + regularization` (the exact model's diagonal noise):
//!
//! - `L_u = chol(K_uu)`, `A = L_u^-1 K_uf / sigma`, `B = I + A A^T`, `L_B = chol(B)`,
//!   `c = L_B^-1 A y / sigma`, `w = L_u^-T L_B^-T c` (computed once);
//! - mean `mu(x) = k_u(x) . w` (O(M)), which equals the DTC/SoR mean
//!   `sigma^-2 k_u^T (K_uu + sigma^-2 K_uf K_fu)^-1 K_uf y` (Quinonero-Candela & Rasmussen 2005);
//! - variance `k(x, x) - |L_u^-1 k_u|^2 + |L_B^-1 L_u^-1 k_u|^2` (O(M^2)), where `k(x, x)`
//!   includes the white noise as in the exact model (scikit-learn convention).
//!
//! Why VFE: the hyperparameters are fixed to the exact model's, and for fixed hyperparameters and
//! `Z` the VFE posterior over `u` is the KL-optimal approximation of the exact posterior
//! (Titsias 2009), so its mean is the natural approximation of the exact mean. FITC changes the
//! noise model (a heteroscedastic diagonal correction) and is known to misbehave
//! (Bauer, van der Wilk & Rasmussen 2016); SoR's variance collapses to 0 far from `Z`, which
//! would defeat the std-based fallback, whereas the DTC/VFE variance returns to the prior.
//!
//! Inducing points: greedy selection by largest conditional variance, i.e. a pivoted Cholesky
//! of `k(X, X)` (Fine & Scheinberg 2001; recommended for sparse variational GPs by Burt,
//! Rasmussen & van der Wilk 2020, "Convergence of sparse variational inference in Gaussian
//! process regression", JMLR 21). Each step adds the training input the current points explain
//! worst. It is deterministic (ties go to the lower index), so no seed is needed, and it keeps
//! `K_uu` well conditioned.

use nalgebra::{DMatrix, DVector};

use crate::error::{GprError, PredictError};
use crate::estimate::{ActivationModel, FallbackPolicy, TrainingBox};
use crate::exact::GprModel;
use crate::kernel::Kernel;
use crate::linalg::{
    check_finite, check_non_negative, check_packed_factor, dot, forward_substitute, packed_len,
};
use crate::meta::{ModelMeta, OutputNormalization};
use crate::points::{ScaledPoints, noise_floor_std};

/// Diagonal jitter added to `K_uu`, relative to the kernel amplitude.
pub const JITTER_RELATIVE: f64 = 1e-8;
/// The pivoted Cholesky stops early when the largest residual variance falls below this
/// fraction of the amplitude (the remaining inputs are already explained).
const PIVOT_FLOOR_RELATIVE: f64 = 1e-10;

/// Everything a sparse model is made of, as built by [`SparseGprModel::from_exact`] or read
/// from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseParts {
    /// The kernel (the exact model's).
    pub kernel: Kernel,
    /// Number of inputs `d`.
    pub n_inputs: usize,
    /// Inducing inputs, row-major `M x d`, raw units.
    pub inducing_points: Vec<f64>,
    /// Mean weights `w` (normalized output units).
    pub weights: Vec<f64>,
    /// Lower Cholesky factor of `K_uu + jitter I`, packed row-major.
    pub cholesky_kuu: Vec<f64>,
    /// Lower Cholesky factor of `B = I + A A^T`, packed row-major.
    pub cholesky_b: Vec<f64>,
    /// `sigma^2` used in the construction.
    pub noise_variance: f64,
    /// The jitter added to `K_uu`.
    pub jitter: f64,
    /// Target normalization (the exact model's).
    pub output: OutputNormalization,
    /// The box of the full training set.
    pub training_box: TrainingBox,
    /// Number of training points the model was built from.
    pub n_train: usize,
    /// Names, units, provenance.
    pub meta: ModelMeta,
}

/// A VFE sparse GP ready to predict.
#[derive(Debug, Clone)]
pub struct SparseGprModel {
    parts: SparseParts,
    /// The inducing inputs divided by the length scales.
    z_scaled: ScaledPoints,
    /// `c * w`, so the mean needs only the correlations.
    weights_scaled: Vec<f64>,
    policy: FallbackPolicy,
    scratch: Vec<f64>,
}

impl SparseGprModel {
    /// Validates the parts: dimensions, finiteness, positive factor diagonals, and that
    /// `cholesky_kuu` factors `k(Z, Z) + jitter I` for the stored kernel and points.
    pub fn new(parts: SparseParts) -> Result<Self, GprError> {
        let d = parts.n_inputs;
        let z_scaled =
            ScaledPoints::new(&parts.kernel, "inducing_points", &parts.inducing_points, d)?;
        let m = z_scaled.len();
        if parts.weights.len() != m {
            return Err(GprError::Length {
                field: "weights",
                expected: m,
                found: parts.weights.len(),
            });
        }
        check_finite("weights", &parts.weights)?;
        for (field, l) in [
            ("cholesky_kuu", &parts.cholesky_kuu),
            ("cholesky_b", &parts.cholesky_b),
        ] {
            check_packed_factor(field, l, m)?;
        }
        for (field, value) in [
            ("noise_variance", parts.noise_variance),
            ("jitter", parts.jitter),
        ] {
            check_non_negative(field, value)?;
        }
        if parts.noise_variance <= 0.0 {
            return Err(GprError::NoNoise {
                value: parts.noise_variance,
            });
        }
        parts.output.validate()?;
        parts.meta.validate(d)?;
        if parts.training_box.min().len() != d {
            return Err(GprError::Length {
                field: "training_box.min",
                expected: d,
                found: parts.training_box.min().len(),
            });
        }
        if parts.n_train < m {
            return Err(GprError::InducingCount {
                m,
                n_train: parts.n_train,
            });
        }
        check_kuu_factor(&parts)?;

        let amplitude = parts.kernel.amplitude();
        let weights_scaled = parts.weights.iter().map(|w| amplitude * w).collect();
        Ok(Self {
            z_scaled,
            weights_scaled,
            policy: FallbackPolicy::default(),
            scratch: vec![0.0; m],
            parts,
        })
    }

    /// Builds the VFE approximation of `exact` with `m` inducing points chosen from its
    /// training inputs (fewer if the pivoted Cholesky finds the rest already explained).
    pub fn from_exact(exact: &GprModel, m: usize) -> Result<Self, GprError> {
        let p = exact.parts();
        let d = p.n_inputs;
        let n = exact.n_train();
        if m == 0 || m > n {
            return Err(GprError::InducingCount { m, n_train: n });
        }
        let kernel = &p.kernel;
        let sigma2 = kernel.noise_level() + p.regularization;
        if sigma2.is_nan() || sigma2 <= 0.0 {
            return Err(GprError::NoNoise { value: sigma2 });
        }
        let rows: Vec<&[f64]> = p.x_train.chunks_exact(d).collect();
        let pivots = greedy_pivots(kernel, &rows, m);
        let mu = pivots.len();
        let z: Vec<f64> = pivots
            .iter()
            .flat_map(|&i| rows[i].iter().copied())
            .collect();
        let zrows: Vec<&[f64]> = z.chunks_exact(d).collect();
        let jitter = JITTER_RELATIVE * kernel.amplitude();
        let kuu = DMatrix::from_fn(mu, mu, |a, b| {
            if a == b {
                kernel.amplitude() + jitter
            } else {
                kernel.cross(zrows[a], zrows[b])
            }
        });
        let kuf = DMatrix::from_fn(mu, n, |a, i| kernel.cross(zrows[a], rows[i]));
        let lu = kuu
            .cholesky()
            .ok_or(GprError::NotPositiveDefinite {
                what: "K_uu + jitter I",
            })?
            .l();
        let sigma = sigma2.sqrt();
        let a = lu
            .solve_lower_triangular(&kuf)
            .ok_or(GprError::NotPositiveDefinite {
                what: "K_uu + jitter I",
            })?
            / sigma;
        let b = DMatrix::identity(mu, mu) + &a * a.transpose();
        let lb = b
            .cholesky()
            .ok_or(GprError::NotPositiveDefinite { what: "I + A A^T" })?
            .l();
        let y = DVector::from_column_slice(&p.y_train);
        let ay = &a * y / sigma;
        let c = lb
            .solve_lower_triangular(&ay)
            .ok_or(GprError::NotPositiveDefinite { what: "I + A A^T" })?;
        let t = lb
            .transpose()
            .solve_upper_triangular(&c)
            .ok_or(GprError::NotPositiveDefinite { what: "I + A A^T" })?;
        let w = lu
            .transpose()
            .solve_upper_triangular(&t)
            .ok_or(GprError::NotPositiveDefinite {
                what: "K_uu + jitter I",
            })?;
        let pack = |l: &DMatrix<f64>| {
            let mut v = Vec::with_capacity(packed_len(mu));
            for i in 0..mu {
                for j in 0..=i {
                    v.push(l[(i, j)]);
                }
            }
            v
        };
        let mut meta = p.meta.clone();
        let mut details = serde_json::Map::new();
        details.insert("method".into(), "vfe".into());
        details.insert(
            "inducing_selection".into(),
            "greedy-conditional-variance (pivoted Cholesky)".into(),
        );
        details.insert("m_requested".into(), m.into());
        details.insert("m".into(), mu.into());
        details.insert("n_train".into(), n.into());
        details.insert("built_at".into(), crate::meta::utc_now_iso8601().into());
        meta.provenance
            .training
            .insert("sparse".into(), details.into());
        Self::new(SparseParts {
            kernel: kernel.clone(),
            n_inputs: d,
            inducing_points: z,
            weights: w.as_slice().to_vec(),
            cholesky_kuu: pack(&lu),
            cholesky_b: pack(&lb),
            noise_variance: sigma2,
            jitter,
            output: p.output,
            training_box: ActivationModel::training_box(exact).clone(),
            n_train: n,
            meta,
        })
    }

    /// The parts the model was built from.
    pub fn parts(&self) -> &SparseParts {
        &self.parts
    }

    /// Number of inducing points.
    pub fn n_inducing(&self) -> usize {
        self.z_scaled.len()
    }

    /// Names, units and provenance.
    pub fn meta(&self) -> &ModelMeta {
        &self.parts.meta
    }

    /// The smallest std the model can predict: the white noise, in output units.
    pub fn noise_floor_std(&self) -> f64 {
        noise_floor_std(&self.parts.kernel, &self.parts.output)
    }

    /// Sets when estimates are flagged as outside the training data.
    pub fn set_fallback_policy(&mut self, policy: FallbackPolicy) -> Result<(), GprError> {
        policy.validate(self.noise_floor_std())?;
        self.policy = policy;
        Ok(())
    }

    /// The predictive mean at `x`, in O(M), without allocating.
    pub fn predict_mean(&self, x: &[f64]) -> Result<f64, PredictError> {
        let q = self.z_scaled.query(x)?;
        let mut sum = 0.0;
        self.z_scaled.correlation_blocks::<MAX_INDUCING_STACK>(
            self.parts.kernel.family(),
            &q,
            |start, k| sum += dot(k, &self.weights_scaled[start..start + k.len()]),
        );
        Ok(self.parts.output.y_std * sum + self.parts.output.y_mean)
    }

    /// The predictive mean and std at `x`, in O(M^2), using the preallocated scratch.
    pub fn predict_mean_std(&mut self, x: &[f64]) -> Result<(f64, f64), PredictError> {
        let q = self.z_scaled.query(x)?;
        let k = &mut self.scratch;
        self.z_scaled
            .correlations(self.parts.kernel.family(), &q, 0, k);
        let mean =
            self.parts.output.y_std * dot(k, &self.weights_scaled) + self.parts.output.y_mean;
        let amplitude = self.parts.kernel.amplitude();
        for v in k.iter_mut() {
            *v *= amplitude;
        }
        let q_uu = forward_substitute(&self.parts.cholesky_kuu, k);
        let s_uu = forward_substitute(&self.parts.cholesky_b, k);
        let var = (self.parts.kernel.prior_variance() - q_uu + s_uu).max(0.0);
        let y_std = self.parts.output.y_std;
        Ok((mean, (var * (y_std * y_std)).sqrt()))
    }
}

/// Inducing points evaluated per block in `predict_mean` (stack buffer).
const MAX_INDUCING_STACK: usize = 64;

impl ActivationModel for SparseGprModel {
    fn n_inputs(&self) -> usize {
        self.parts.n_inputs
    }
    fn predict_mean(&self, x: &[f64]) -> Result<f64, PredictError> {
        SparseGprModel::predict_mean(self, x)
    }
    fn predict_mean_std(&mut self, x: &[f64]) -> Result<(f64, f64), PredictError> {
        SparseGprModel::predict_mean_std(self, x)
    }
    fn training_box(&self) -> &TrainingBox {
        &self.parts.training_box
    }
    fn fallback_policy(&self) -> &FallbackPolicy {
        &self.policy
    }
}

/// Pivoted Cholesky of `k(X, X)`: up to `m` indices, each the point of largest residual variance.
fn greedy_pivots(kernel: &Kernel, rows: &[&[f64]], m: usize) -> Vec<usize> {
    let n = rows.len();
    let floor = PIVOT_FLOOR_RELATIVE * kernel.amplitude();
    let mut residual = vec![kernel.amplitude(); n];
    let mut factor: Vec<Vec<f64>> = Vec::with_capacity(m);
    let mut pivots = Vec::with_capacity(m);
    let mut taken = vec![false; n];
    for _ in 0..m {
        let mut best: Option<usize> = None;
        for i in 0..n {
            if !taken[i] && best.is_none_or(|b| residual[i] > residual[b]) {
                best = Some(i);
            }
        }
        let Some(p) = best else { break };
        if residual[p] <= floor {
            break;
        }
        let pivot = residual[p].sqrt();
        let mut row = vec![0.0; n];
        for i in 0..n {
            if taken[i] {
                continue;
            }
            let mut v = if i == p {
                kernel.amplitude()
            } else {
                kernel.cross(rows[p], rows[i])
            };
            for f in &factor {
                v -= f[p] * f[i];
            }
            row[i] = v / pivot;
            residual[i] -= row[i] * row[i];
        }
        taken[p] = true;
        pivots.push(p);
        factor.push(row);
    }
    pivots
}

/// Checks that the stored `L_u` factors `k(Z, Z) + jitter I` (relative tolerance 1e-8).
fn check_kuu_factor(parts: &SparseParts) -> Result<(), GprError> {
    let d = parts.n_inputs;
    let z: Vec<&[f64]> = parts.inducing_points.chunks_exact(d).collect();
    let m = z.len();
    let l = &parts.cholesky_kuu;
    let scale = parts.kernel.amplitude() + parts.jitter;
    let mut worst = 0.0_f64;
    for i in 0..m {
        for j in 0..=i {
            let lij = dot(
                &l[packed_len(i)..packed_len(i) + j + 1],
                &l[packed_len(j)..packed_len(j) + j + 1],
            );
            let kij = if i == j {
                parts.kernel.amplitude() + parts.jitter
            } else {
                parts.kernel.cross(z[i], z[j])
            };
            worst = worst.max((lij - kij).abs());
        }
    }
    let tolerance = 1e-8 * scale;
    if worst.is_nan() || worst > tolerance {
        return Err(GprError::Metadata {
            field: "cholesky_kuu",
            detail: format!(
                "does not factor k(Z, Z) + jitter I for the stored kernel and inducing points (max error {worst:e} > {tolerance:e})"
            ),
        });
    }
    Ok(())
}
