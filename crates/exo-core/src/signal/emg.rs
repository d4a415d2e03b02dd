//! EMG post-processing of Fig. 5 / Sec. III-A of the MFAC paper
//! (`mfac-knee-exoskeleton.md`): full-wave rectification, the low-pass envelope, normalization
//! by MVC (eq 7), resampling 1000 Hz -> 200 Hz onto the kinematics timestamps, and the equally
//! spaced subsampling that picks 250 training points per motion pattern (Sec. III-B).

use super::error::{SignalError, check_finite};
use super::sos::{Sos, SosFilter, sosfilt, sosfiltfilt};

/// Full-wave rectification `|x|`.
pub fn rectify(x: &[f64]) -> Result<Vec<f64>, SignalError> {
    check_finite("x", x)?;
    Ok(x.iter().map(|v| v.abs()).collect())
}

/// Whether the envelope low-pass runs forward only or forward and backward.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// `sosfiltfilt`: no phase lag, squared magnitude response; offline only (the paper's choice).
    Zero,
    /// `sosfilt` from zero state: what an online filter sees, with the filter's group delay.
    Causal,
}

/// Envelope `lowpass(|x|)`: rectification followed by `lowpass` (e.g. `butter(2, LowPass(1.0),
/// Some(1000.0))`, the paper's 2nd-order 1 Hz filter), zero-phase or causal.
pub fn envelope(x: &[f64], lowpass: &Sos, phase: Phase) -> Result<Vec<f64>, SignalError> {
    let r = rectify(x)?;
    match phase {
        Phase::Zero => sosfiltfilt(lowpass, &r),
        Phase::Causal => sosfilt(lowpass, &r),
    }
}

/// Online envelope: `step(x)` returns the causal envelope sample. Allocation-free after `new`.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeFilter {
    filter: SosFilter,
}

impl EnvelopeFilter {
    /// An envelope detector with the given low-pass, starting at rest.
    pub fn new(lowpass: &Sos) -> Self {
        Self {
            filter: SosFilter::new(lowpass),
        }
    }

    /// Rectifies and filters one sample; a non-finite `x` is rejected, the state unchanged.
    #[inline]
    pub fn step(&mut self, x: f64) -> Result<f64, SignalError> {
        self.filter.step(x.abs())
    }

    /// Returns to rest.
    pub fn reset(&mut self) {
        self.filter.reset();
    }
}

/// How [`MvcNormalization`] removes the rest baseline before dividing by the MVC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestSubtraction {
    /// `M = (x - rest) / (mvc - rest)`: the baseline taken off the amplitude, as the
    /// co-contraction study (`emg-stiffness-command-strategies.md`) does.
    Amplitude,
    /// `M = sqrt(x^2 - rest^2) / sqrt(mvc^2 - rest^2)`: the baseline taken off the power. Electrode
    /// and amplifier noise is independent of the muscle's signal, so their powers add and an
    /// amplitude estimate (RMS or rectified mean of a Gaussian signal) of the sum is
    /// `sqrt(s^2 + n^2)`; subtracting in power recovers `s` without the bias at low levels that
    /// amplitude subtraction leaves (Clancy, Morin & Merletti, J. Electromyogr. Kinesiol. 12,
    /// 2002, Sec. 5). Below rest the clamped value is 0; unclamped, it continues linearly,
    /// `(x - rest) / sqrt(mvc^2 - rest^2)`, so the map stays increasing and is eq 7 itself when
    /// `rest = 0`.
    Power,
}

/// Normalization by MVC, eq 7 (`M = EMG / MVC`) with an optional rest baseline subtracted
/// first ([`RestSubtraction`]; with `rest = 0` both forms are eq 7 itself).
///
/// Clamping: eq 7 defines `0 <= M <= 1`, and the fatigue model (eqs 8-9) needs M in that range,
/// so with `clamp = true` values are clamped to [0, 1] (an envelope dipping below rest after
/// filtering, or a dynamic contraction above the isometric MVC). `clamp = false` returns the
/// raw ratio, e.g. to inspect how often the MVC is exceeded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MvcNormalization {
    mvc: f64,
    rest: f64,
    clamp: bool,
    subtraction: RestSubtraction,
}

impl MvcNormalization {
    /// Amplitude subtraction; validates `mvc > rest`, both finite.
    pub fn new(mvc: f64, rest: f64, clamp: bool) -> Result<Self, SignalError> {
        Self::with_subtraction(mvc, rest, clamp, RestSubtraction::Amplitude)
    }

    /// Validates `mvc > rest`, both finite, and for [`RestSubtraction::Power`] `rest >= 0` (an
    /// envelope level).
    pub fn with_subtraction(
        mvc: f64,
        rest: f64,
        clamp: bool,
        subtraction: RestSubtraction,
    ) -> Result<Self, SignalError> {
        if !mvc.is_finite() {
            return Err(SignalError::NonFinite {
                name: "mvc",
                value: mvc,
            });
        }
        if !rest.is_finite() {
            return Err(SignalError::NonFinite {
                name: "rest",
                value: rest,
            });
        }
        if mvc <= rest {
            return Err(SignalError::MvcNotAboveRest { mvc, rest });
        }
        if subtraction == RestSubtraction::Power && rest < 0.0 {
            return Err(SignalError::NegativeRest { rest });
        }
        Ok(Self {
            mvc,
            rest,
            clamp,
            subtraction,
        })
    }

    /// The same normalization, clamped to [0, 1] or not.
    pub fn with_clamp(self, clamp: bool) -> Self {
        Self { clamp, ..self }
    }

    /// The MVC level.
    pub fn mvc(&self) -> f64 {
        self.mvc
    }

    /// The rest level.
    pub fn rest(&self) -> f64 {
        self.rest
    }

    /// Normalizes one sample; the caller passes a finite value (NaN stays NaN).
    #[inline]
    pub fn apply(&self, x: f64) -> f64 {
        let m = match self.subtraction {
            RestSubtraction::Amplitude => (x - self.rest) / (self.mvc - self.rest),
            RestSubtraction::Power => {
                let r2 = self.rest * self.rest;
                let full = self.mvc * self.mvc - r2;
                if x >= self.rest {
                    ((x * x - r2) / full).sqrt()
                } else {
                    (x - self.rest) / full.sqrt()
                }
            }
        };
        if self.clamp { m.clamp(0.0, 1.0) } else { m }
    }

    /// Normalizes a whole signal, which must be finite.
    pub fn normalize(&self, x: &[f64]) -> Result<Vec<f64>, SignalError> {
        check_finite("x", x)?;
        Ok(x.iter().map(|&v| self.apply(v)).collect())
    }
}

/// Normalizes a whole signal with amplitude subtraction; see [`MvcNormalization`].
pub fn normalize_mvc(x: &[f64], mvc: f64, rest: f64, clamp: bool) -> Result<Vec<f64>, SignalError> {
    MvcNormalization::new(mvc, rest, clamp)?.normalize(x)
}

fn check_increasing(name: &'static str, t: &[f64], strict: bool) -> Result<(), SignalError> {
    for i in 1..t.len() {
        if t[i] < t[i - 1] || (strict && t[i] == t[i - 1]) {
            return Err(SignalError::NotIncreasing {
                name,
                requirement: if strict {
                    "strictly increasing"
                } else {
                    "non-decreasing"
                },
                index: i,
                value: t[i],
                prev_index: i - 1,
                prev: t[i - 1],
            });
        }
    }
    Ok(())
}

/// Resamples `(t_src, x)` onto `t_dst` by linear interpolation (as `numpy.interp`, without its
/// extrapolation): used to bring 1000 Hz EMG onto the 200 Hz kinematics timestamps.
///
/// `t_src` must be strictly increasing with at least 2 points, `t_dst` non-decreasing, and every
/// `t_dst` inside `[t_src[0], t_src[last]]`; all finite.
pub fn resample_to(t_src: &[f64], x: &[f64], t_dst: &[f64]) -> Result<Vec<f64>, SignalError> {
    if t_src.len() != x.len() {
        return Err(SignalError::LengthMismatch {
            name_a: "t_src",
            len_a: t_src.len(),
            name_b: "x",
            len_b: x.len(),
        });
    }
    if t_src.len() < 2 {
        return Err(SignalError::TooShort {
            name: "t_src",
            len: t_src.len(),
            requirement: "interpolation needs at least 2 source points".to_owned(),
        });
    }
    check_finite("t_src", t_src)?;
    check_finite("x", x)?;
    check_finite("t_dst", t_dst)?;
    check_increasing("t_src", t_src, true)?;
    check_increasing("t_dst", t_dst, false)?;
    let (low, high) = (t_src[0], t_src[t_src.len() - 1]);
    if let Some(index) = t_dst.iter().position(|&t| t < low || t > high) {
        return Err(SignalError::OutsideRange {
            name: "t_dst",
            index,
            value: t_dst[index],
            low,
            high,
        });
    }
    // Both sorted: one merge walk, O(n + m).
    let mut j = 0;
    Ok(t_dst
        .iter()
        .map(|&t| {
            while j + 2 < t_src.len() && t_src[j + 1] < t {
                j += 1;
            }
            let (t0, t1) = (t_src[j], t_src[j + 1]);
            let w = (t - t0) / (t1 - t0);
            x[j] + w * (x[j + 1] - x[j])
        })
        .collect())
}

/// Indices of `k` points equally spaced over `0..n`, first and last included:
/// `round_half_even(i * (n - 1) / (k - 1))` for i = 0..k, with the last index exactly `n - 1`
/// (this is `numpy.round(numpy.linspace(0, n - 1, k)).astype(int)`); `k = 1` gives `[0]`.
/// Needs `1 <= k <= n`, so the indices are distinct and increasing.
pub fn equally_spaced_indices(n: usize, k: usize) -> Result<Vec<usize>, SignalError> {
    if k == 0 || k > n {
        return Err(SignalError::InvalidCount {
            name: "k",
            value: k,
            requirement: format!("must satisfy 1 <= k <= n = {n}"),
        });
    }
    if k == 1 {
        return Ok(vec![0]);
    }
    let step = (n - 1) as f64 / (k - 1) as f64;
    Ok((0..k)
        .map(|i| {
            if i == k - 1 {
                n - 1
            } else {
                (i as f64 * step).round_ties_even() as usize
            }
        })
        .collect())
}

/// The `k` equally spaced samples of `x` at [`equally_spaced_indices`]`(x.len(), k)`.
pub fn equally_spaced<T: Copy>(x: &[T], k: usize) -> Result<Vec<T>, SignalError> {
    Ok(equally_spaced_indices(x.len(), k)?
        .into_iter()
        .map(|i| x[i])
        .collect())
}
