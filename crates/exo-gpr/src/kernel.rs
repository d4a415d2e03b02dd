//! Covariance functions, in the form scikit-learn fits them for this problem:
//! `ConstantKernel(c) * Base(length_scale) + WhiteKernel(noise_level)`.
//!
//! The base kernels are those of Rasmussen & Williams, *Gaussian Processes for Machine
//! Learning* (2006), eq 4.9 (squared exponential, the paper's eq 16) and eq 4.17 (Matern with
//! nu = 1/2, 3/2, 5/2). Distances are Euclidean after dividing each input by its length scale,
//! computed in the same order as scikit-learn (`cdist(X / l, Y / l)`), so predictions agree to
//! rounding.
//!
//! Between two *different* points the white-noise term is zero (scikit-learn's
//! `WhiteKernel(X, Y)` with `Y` given); it enters only the prior variance at a query point
//! (`kernel_.diag(X)`), which scikit-learn's `predict(return_std=True)` includes.

use crate::error::GprError;
use crate::linalg::check_non_negative;

/// The largest number of model inputs supported (queries are scaled into a stack array).
pub const MAX_INPUTS: usize = 8;

/// The stationary base of the kernel, without amplitude.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum KernelFamily {
    /// Squared exponential `exp(-r^2 / 2)` (scikit-learn `RBF`; paper eq 16).
    Rbf,
    /// Matern nu = 1/2: `exp(-r)`.
    Matern12,
    /// Matern nu = 3/2: `(1 + sqrt(3) r) exp(-sqrt(3) r)`.
    Matern32,
    /// Matern nu = 5/2: `(1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)`.
    Matern52,
}

impl KernelFamily {
    /// The Matern family for smoothness `nu` (0.5, 1.5 or 2.5).
    pub fn matern(nu: f64) -> Result<Self, GprError> {
        if nu == 0.5 {
            Ok(Self::Matern12)
        } else if nu == 1.5 {
            Ok(Self::Matern32)
        } else if nu == 2.5 {
            Ok(Self::Matern52)
        } else {
            Err(GprError::UnsupportedNu { value: nu })
        }
    }

    /// The Matern smoothness, or `None` for the RBF.
    pub fn nu(self) -> Option<f64> {
        match self {
            Self::Rbf => None,
            Self::Matern12 => Some(0.5),
            Self::Matern32 => Some(1.5),
            Self::Matern52 => Some(2.5),
        }
    }

    /// The correlation `k(r) / c` as a function of the squared scaled distance `r2 >= 0`.
    #[inline(always)]
    pub fn correlation(self, r2: f64) -> f64 {
        // Same operation order as scikit-learn's RBF and Matern `__call__`.
        match self {
            Self::Rbf => exp_nonpositive(-0.5 * r2),
            Self::Matern12 => exp_nonpositive(-r2.sqrt()),
            Self::Matern32 => {
                let k = r2.sqrt() * 3.0_f64.sqrt();
                (1.0 + k) * exp_nonpositive(-k)
            }
            Self::Matern52 => {
                let k = r2.sqrt() * 5.0_f64.sqrt();
                (1.0 + k + k * k / 3.0) * exp_nonpositive(-k)
            }
        }
    }
}

/// `exp(x)` for `x <= 0` (kernel arguments), within 2 ulp of the correctly rounded value.
///
/// Branch-free so that the kernel-row loops vectorize (libm's `exp` is a call per element):
/// `x = k ln 2 + r` with `|r| <= ln 2 / 2` (Cody-Waite split of ln 2), `exp(r)` by its Taylor
/// polynomial of degree 13 (truncation below 1e-17 relative), and `2^k` assembled in the exponent
/// bits. Results below `exp(-708)` (about 3e-308) are flushed to 0, where they cannot change a
/// prediction.
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // fdlibm's split of ln 2: the high part has 32 significant bits, so k * LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    // Adding 1.5 * 2^52 rounds to an integer held in the low mantissa bits.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    let xc = x.max(-708.0);
    let t = xc * LOG2E + SHIFTER;
    let k = t - SHIFTER;
    let r = (xc - k * LN2_HI) - k * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0; // 1/13!
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    // 2^k: k is the integer in the low bits of t (two's complement offset from SHIFTER's bits).
    let k_int = t.to_bits().wrapping_sub(SHIFTER.to_bits());
    let scale = f64::from_bits(k_int.wrapping_add(1023) << 52);
    let y = p * scale;
    if x < -708.0 { 0.0 } else { y }
}

/// `amplitude * family(length_scale) + WhiteKernel(noise_level)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Kernel {
    family: KernelFamily,
    amplitude: f64,
    length_scale: Vec<f64>,
    noise_level: f64,
}

impl Kernel {
    /// Builds a kernel. `length_scale` has one value (isotropic) or one per input; the input
    /// count is checked when the kernel is put into a model. `noise_level` is the WhiteKernel
    /// variance (0 when the fitted kernel has none).
    pub fn new(
        family: KernelFamily,
        amplitude: f64,
        length_scale: Vec<f64>,
        noise_level: f64,
    ) -> Result<Self, GprError> {
        if !amplitude.is_finite() {
            return Err(GprError::NonFiniteValue {
                field: "kernel.amplitude",
                value: amplitude,
            });
        }
        if amplitude <= 0.0 {
            return Err(GprError::NotPositive {
                field: "kernel.amplitude",
                value: amplitude,
            });
        }
        if length_scale.is_empty() {
            return Err(GprError::Empty {
                field: "kernel.length_scale",
            });
        }
        if length_scale.len() > MAX_INPUTS {
            return Err(GprError::InputCount {
                max: MAX_INPUTS,
                found: length_scale.len(),
            });
        }
        for (index, &value) in length_scale.iter().enumerate() {
            if !value.is_finite() {
                return Err(GprError::NonFinite {
                    field: "kernel.length_scale",
                    index,
                    value,
                });
            }
            if value <= 0.0 {
                return Err(GprError::NotPositive {
                    field: "kernel.length_scale",
                    value,
                });
            }
        }
        check_non_negative("kernel.noise_level", noise_level)?;
        Ok(Self {
            family,
            amplitude,
            length_scale,
            noise_level,
        })
    }

    /// The base family.
    pub fn family(&self) -> KernelFamily {
        self.family
    }

    /// The ConstantKernel factor `c` (signal variance, `sigma_f^2` of eq 16).
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Length scales: one (isotropic) or one per input.
    pub fn length_scale(&self) -> &[f64] {
        &self.length_scale
    }

    /// Whether one length scale is shared by all inputs.
    pub fn is_isotropic(&self) -> bool {
        self.length_scale.len() == 1
    }

    /// The WhiteKernel variance.
    pub fn noise_level(&self) -> f64 {
        self.noise_level
    }

    /// The prior variance at any point, `k(x, x) = c + noise_level` (scikit-learn's
    /// `kernel_.diag`).
    pub fn prior_variance(&self) -> f64 {
        self.amplitude + self.noise_level
    }

    /// The length scale of input `j`.
    #[inline(always)]
    pub(crate) fn length_scale_of(&self, j: usize) -> f64 {
        if self.length_scale.len() == 1 {
            self.length_scale[0]
        } else {
            self.length_scale[j]
        }
    }

    /// Checks the length-scale count against the number of inputs.
    pub(crate) fn check_inputs(&self, n_inputs: usize) -> Result<(), GprError> {
        if n_inputs == 0 || n_inputs > MAX_INPUTS {
            return Err(GprError::InputCount {
                max: MAX_INPUTS,
                found: n_inputs,
            });
        }
        if self.length_scale.len() != 1 && self.length_scale.len() != n_inputs {
            return Err(GprError::LengthScaleCount {
                expected: n_inputs,
                found: self.length_scale.len(),
            });
        }
        Ok(())
    }

    /// `k(a, b)` without the white-noise term, for two points in raw input units.
    pub fn cross(&self, a: &[f64], b: &[f64]) -> f64 {
        let mut r2 = 0.0;
        for (j, (&aj, &bj)) in a.iter().zip(b).enumerate() {
            let l = self.length_scale_of(j);
            let d = aj / l - bj / l;
            r2 += d * d;
        }
        self.amplitude * self.family.correlation(r2)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn rejects_bad_hyperparameters_by_name() {
        let e = Kernel::new(KernelFamily::Rbf, 0.0, vec![1.0], 0.0).unwrap_err();
        assert_eq!(e.to_string(), "kernel.amplitude must be > 0 (got 0)");
        let e = Kernel::new(KernelFamily::Rbf, 1.0, vec![1.0, -2.0], 0.0).unwrap_err();
        assert_eq!(e.to_string(), "kernel.length_scale must be > 0 (got -2)");
        let e = Kernel::new(KernelFamily::Rbf, 1.0, vec![f64::NAN], 0.0).unwrap_err();
        assert_eq!(e.to_string(), "kernel.length_scale[0] is not finite (NaN)");
        let e = Kernel::new(KernelFamily::Rbf, 1.0, vec![1.0], -1e-3).unwrap_err();
        assert_eq!(
            e.to_string(),
            "kernel.noise_level must be >= 0 (got -0.001)"
        );
        let e = Kernel::new(KernelFamily::Rbf, 1.0, vec![], 0.0).unwrap_err();
        assert_eq!(e.to_string(), "kernel.length_scale is empty");
        let e = KernelFamily::matern(2.0).unwrap_err();
        assert_eq!(e.to_string(), "kernel.nu must be 0.5, 1.5 or 2.5 (got 2)");
        let k = Kernel::new(KernelFamily::Rbf, 1.0, vec![1.0, 2.0, 3.0], 0.0).unwrap();
        assert_eq!(
            k.check_inputs(2).unwrap_err().to_string(),
            "kernel.length_scale has 3 values, expected 1 (isotropic) or 2 (one per input)"
        );
    }

    #[test]
    fn fast_exp_is_within_two_ulp_of_libm() {
        let mut worst = 0.0_f64;
        for i in 0..=200_000 {
            let x = -708.0 * (i as f64 / 200_000.0).powi(3);
            let (a, b) = (exp_nonpositive(x), x.exp());
            let ulp = (b.to_bits() as i64 - a.to_bits() as i64).unsigned_abs();
            worst = worst.max(ulp as f64);
            assert!(ulp <= 2, "exp({x}) = {a} vs libm {b} ({ulp} ulp)");
        }
        assert!(worst <= 2.0);
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-709.0), 0.0);
        assert_eq!(exp_nonpositive(-1e300), 0.0);
        assert_eq!(exp_nonpositive(f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn correlations_match_closed_forms() {
        let r: f64 = 0.7;
        let r2 = r * r;
        assert!((KernelFamily::Rbf.correlation(r2) - (-0.5 * r2).exp()).abs() < 1e-15);
        assert!((KernelFamily::Matern12.correlation(r2) - (-r).exp()).abs() < 1e-15);
        let s3 = 3.0_f64.sqrt() * r;
        assert!((KernelFamily::Matern32.correlation(r2) - (1.0 + s3) * (-s3).exp()).abs() < 1e-15);
        let s5 = 5.0_f64.sqrt() * r;
        let m52 = (1.0 + s5 + 5.0 * r2 / 3.0) * (-s5).exp();
        assert!((KernelFamily::Matern52.correlation(r2) - m52).abs() < 1e-15);
        for f in [
            KernelFamily::Rbf,
            KernelFamily::Matern12,
            KernelFamily::Matern32,
            KernelFamily::Matern52,
        ] {
            assert_eq!(f.correlation(0.0), 1.0);
        }
    }
}
