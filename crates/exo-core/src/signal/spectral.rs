//! Welch power spectral density and the median frequency of a spectrum.
//!
//! `welch` equals `scipy.signal.welch(x, fs, nperseg=, noverlap=)` with SciPy's defaults:
//! periodic Hann window, `detrend='constant'` per segment, `scaling='density'`
//! (`|X|^2 / (fs * sum(w^2))`), one-sided with the factor 2 on every bin except DC and (for even
//! `nperseg`) Nyquist, segments averaged by the mean, `nfft = nperseg`. Segments start at
//! multiples of `nperseg - noverlap`; a tail shorter than a segment is dropped, as in SciPy.
//! The FFT is `rustfft` (any length, mixed radix / Bluestein), so `nperseg` of 500 or 1000
//! costs no more than a power of two.
//!
//! `median_frequency` is F_median of eq (1) of the co-contraction study
//! (`emg-stiffness-command-strategies.md`, section 2.7): the frequency splitting the power in
//! the band [f1, f2] into two equal halves.

use std::f64::consts::PI;

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

use super::error::{SignalError, check_finite, check_positive};

/// A one-sided power spectral density.
#[derive(Debug, Clone, PartialEq)]
pub struct Psd {
    /// Bin frequencies `k * fs / nperseg`, k = 0..=nperseg/2 (same unit as `fs`).
    pub frequencies: Vec<f64>,
    /// Power spectral density at each bin (unit^2 / Hz when `fs` is in Hz).
    pub density: Vec<f64>,
}

impl Psd {
    /// Median frequency of this spectrum in the optional band; see [`median_frequency`].
    pub fn median_frequency(&self, band: Option<(f64, f64)>) -> Result<f64, SignalError> {
        median_frequency(&self.frequencies, &self.density, band)
    }
}

/// The periodic ("DFT-even") Hann window of length `n`: `0.5 - 0.5 cos(2 pi k / n)`, as
/// `scipy.signal.get_window('hann', n)`.
pub fn hann_periodic(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| 0.5 - 0.5 * (2.0 * PI * k as f64 / n as f64).cos())
        .collect()
}

/// Welch PSD of `x` sampled at `fs`, segments of `nperseg` samples overlapping by `noverlap`
/// (default `nperseg / 2`). Unlike SciPy, which shrinks `nperseg` to `x.len()` with a warning,
/// `nperseg > x.len()` is an error.
pub fn welch(
    x: &[f64],
    fs: f64,
    nperseg: usize,
    noverlap: Option<usize>,
) -> Result<Psd, SignalError> {
    check_positive("fs", fs)?;
    check_finite("x", x)?;
    if nperseg == 0 {
        return Err(SignalError::InvalidCount {
            name: "nperseg",
            value: 0,
            requirement: "must be >= 1".to_owned(),
        });
    }
    if x.len() < nperseg {
        return Err(SignalError::TooShort {
            name: "x",
            len: x.len(),
            requirement: format!("welch needs at least nperseg = {nperseg} samples"),
        });
    }
    let noverlap = noverlap.unwrap_or(nperseg / 2);
    if noverlap >= nperseg {
        return Err(SignalError::InvalidCount {
            name: "noverlap",
            value: noverlap,
            requirement: format!("must be < nperseg = {nperseg}"),
        });
    }
    let hop = nperseg - noverlap;
    let n_segments = (x.len() - noverlap) / hop;
    let window = hann_periodic(nperseg);
    let scale = 1.0 / (fs * window.iter().map(|w| w * w).sum::<f64>());
    let n_bins = nperseg / 2 + 1;

    let fft = FftPlanner::<f64>::new().plan_fft_forward(nperseg);
    let mut buf = vec![Complex::new(0.0, 0.0); nperseg];
    let mut scratch = vec![Complex::new(0.0, 0.0); fft.get_inplace_scratch_len()];
    let mut density = vec![0.0; n_bins];
    for s in 0..n_segments {
        let seg = &x[s * hop..s * hop + nperseg];
        let mean = seg.iter().sum::<f64>() / nperseg as f64;
        for ((b, v), w) in buf.iter_mut().zip(seg).zip(&window) {
            *b = Complex::new((v - mean) * w, 0.0);
        }
        fft.process_with_scratch(&mut buf, &mut scratch);
        for (d, b) in density.iter_mut().zip(&buf) {
            *d += b.norm_sqr();
        }
    }
    // One-sided: double all bins but DC and, for even nperseg, Nyquist.
    let doubled_end = if nperseg.is_multiple_of(2) {
        n_bins - 1
    } else {
        n_bins
    };
    for (k, d) in density.iter_mut().enumerate() {
        let one_sided = if k >= 1 && k < doubled_end { 2.0 } else { 1.0 };
        *d *= one_sided * scale / n_segments as f64;
    }
    let frequencies = (0..n_bins)
        .map(|k| k as f64 * fs / nperseg as f64)
        .collect();
    Ok(Psd {
        frequencies,
        density,
    })
}

/// Median frequency of the spectrum `(f, pxx)` within the band `[f1, f2]` (inclusive; default:
/// all bins): the frequency F with equal power below and above it inside the band.
///
/// Discretization (exactly): take the bins with `f1 <= f[i] <= f2`; the cumulative power at bin
/// j is the trapezoidal integral `C[j] = sum_{i<j} (pxx[i] + pxx[i+1]) / 2 * (f[i+1] - f[i])`;
/// with `H = C[last] / 2`, find the first j with `C[j+1] >= H` and interpolate linearly:
/// `F = f[j] + (H - C[j]) / (C[j+1] - C[j]) * (f[j+1] - f[j])`. Band edges are not interpolated.
pub fn median_frequency(
    f: &[f64],
    pxx: &[f64],
    band: Option<(f64, f64)>,
) -> Result<f64, SignalError> {
    if f.len() != pxx.len() {
        return Err(SignalError::LengthMismatch {
            name_a: "f",
            len_a: f.len(),
            name_b: "pxx",
            len_b: pxx.len(),
        });
    }
    check_finite("f", f)?;
    check_finite("pxx", pxx)?;
    for i in 1..f.len() {
        if f[i] <= f[i - 1] {
            return Err(SignalError::NotIncreasing {
                name: "f",
                requirement: "strictly increasing",
                index: i,
                value: f[i],
                prev_index: i - 1,
                prev: f[i - 1],
            });
        }
    }
    if let Some(i) = pxx.iter().position(|&v| v < 0.0) {
        return Err(SignalError::InvalidValue {
            name: "pxx",
            value: pxx[i],
            requirement: "non-negative (a power density)",
        });
    }
    let (lo, hi) = match band {
        Some((lo, hi)) => {
            if !lo.is_finite() {
                return Err(SignalError::NonFinite {
                    name: "band[0]",
                    value: lo,
                });
            }
            if !hi.is_finite() {
                return Err(SignalError::NonFinite {
                    name: "band[1]",
                    value: hi,
                });
            }
            if lo >= hi {
                return Err(SignalError::InvalidValue {
                    name: "band[1]",
                    value: hi,
                    requirement: "greater than band[0]",
                });
            }
            (lo, hi)
        }
        None => (
            f.first().copied().unwrap_or(0.0),
            f.last().copied().unwrap_or(0.0),
        ),
    };
    let start = f.iter().position(|&v| v >= lo).unwrap_or(f.len());
    let stop = f.iter().rposition(|&v| v <= hi).map_or(0, |i| i + 1);
    if stop < start + 2 {
        return Err(SignalError::TooShort {
            name: "f",
            len: stop.saturating_sub(start),
            requirement: format!("the band [{lo}, {hi}] must contain at least 2 frequency bins"),
        });
    }
    let (f, p) = (&f[start..stop], &pxx[start..stop]);
    let mut cum = Vec::with_capacity(f.len());
    cum.push(0.0);
    for i in 1..f.len() {
        let c = cum[i - 1] + (p[i - 1] + p[i]) / 2.0 * (f[i] - f[i - 1]);
        cum.push(c);
    }
    let total = cum[cum.len() - 1];
    if total <= 0.0 {
        return Err(SignalError::ZeroPower { low: lo, high: hi });
    }
    let half = total / 2.0;
    let j = (0..f.len() - 1)
        .find(|&j| cum[j + 1] >= half)
        .unwrap_or(f.len() - 2);
    let width = cum[j + 1] - cum[j];
    Ok(f[j] + (half - cum[j]) / width * (f[j + 1] - f[j]))
}
