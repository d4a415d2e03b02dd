//! The EMG chain and the measures of the stiffness study (Borzelli et al.,
//! `emg-stiffness-command-strategies.md`), offline, on whole recordings.
//!
//! - **The band-pass "20-500 Hz" at 1 kHz.** The study samples at 1000 Hz, so 500 Hz is the
//!   Nyquist frequency: a digital Butterworth band edge must lie below it (the bilinear
//!   transform maps Nyquist to infinite analogue frequency; SciPy refuses `Wn >= 1`). A band
//!   whose upper edge is the Nyquist frequency is a high-pass: [`study_band`] is the 20 Hz
//!   Butterworth high-pass, everything above 20 Hz up to Nyquist passing, which is what the
//!   stated band asks of a 1 kHz signal (the anti-aliasing below 500 Hz is the amplifier's). The
//!   study calls it "zero-lag fourth-order" (Sec. 2.2) and "second order" (Secs. 2.5, 2.7): a
//!   2nd-order design run forward and backward is both, and that is what [`envelope_100hz`]
//!   does; the spectra ([`median_frequency_of`]) use the same high-pass.
//! - **The envelope** (Sec. 2.2, Figs. 5-6): rectified, low-passed by a zero-lag 4th-order
//!   Butterworth at 5 Hz (a 2nd-order design forward and backward) and resampled to 100 Hz (every
//!   tenth sample at 1 kHz: after a 5 Hz low-pass nothing aliases).
//! - **Task error** (Sec. 2.4): the RMS of wrist angle minus target angle over a repetition.
//! - **Metabolic cost** (Sec. 2.5): `eps = sum(m_ECR^2 + m_FCR^2)` over a repetition's samples.
//! - **Median frequency** (Sec. 2.7): the Welch PSD with 0.5 s overlap (segments of 1 s, 50 %:
//!   the 500 overlapping points of the study at 1 kHz; the periodic Hann window of SciPy, where
//!   Matlab's `pwelch` default is Hamming: the median frequency moves by far less than a bin)
//!   and the frequency splitting its power in 20-500 Hz in halves; its fatigue measure is the
//!   least-squares slope over the repetitions ([`regression_slope`]).
//! - **Online** ([`OnlineStudyEnvelope`]): the same chain causal, sample by sample, for a device
//!   that commands from it as it records (the study's chain is offline and zero-lag; a device
//!   cannot look ahead): the band and the 5 Hz low-pass each run once forward (2nd order, so
//!   half the offline attenuation), rectification between, every tenth output kept at 1 kHz.
//!   The causal 5 Hz low-pass delays the envelope by about 45 ms, inside the 30-100 ms by which
//!   EMG leads tension (the study's Introduction).

use super::error::{SignalError, check_finite, check_positive};
use super::{Band, Sos, butter, median_frequency, sosfiltfilt, welch};

/// The study's sampling rate of the raw EMG, Hz.
pub const STUDY_FS_HZ: f64 = 1000.0;

/// The band's lower edge, Hz.
pub const STUDY_HIGH_PASS_HZ: f64 = 20.0;

/// The envelope's low-pass cut-off, Hz.
pub const STUDY_ENVELOPE_HZ: f64 = 5.0;

/// The rate the envelope is resampled to, Hz.
pub const STUDY_ENVELOPE_RATE_HZ: f64 = 100.0;

/// The study's "20-500 Hz" band at `fs` (2nd order, to be run forward and backward): the
/// 20 Hz high-pass when 500 Hz is at or above Nyquist, the band-pass otherwise.
pub fn study_band(fs: f64) -> Result<Sos, SignalError> {
    check_positive("fs", fs)?;
    if 500.0 >= fs / 2.0 {
        butter(2, Band::HighPass(STUDY_HIGH_PASS_HZ), Some(fs))
    } else {
        butter(2, Band::BandPass(STUDY_HIGH_PASS_HZ, 500.0), Some(fs))
    }
}

/// Raw EMG at `fs` (a multiple of 100 Hz) to the study's 100 Hz envelope: band (zero lag),
/// rectification, the 5 Hz low-pass (zero lag), every `fs / 100`-th sample.
pub fn envelope_100hz(raw: &[f64], fs: f64) -> Result<Vec<f64>, SignalError> {
    check_positive("fs", fs)?;
    let step = fs / STUDY_ENVELOPE_RATE_HZ;
    if (step - step.round()).abs() > 1e-9 || step < 1.0 {
        return Err(SignalError::InvalidValue {
            name: "fs",
            value: fs,
            requirement: "a multiple of 100 Hz",
        });
    }
    let band = sosfiltfilt(&study_band(fs)?, raw)?;
    let rectified: Vec<f64> = band.iter().map(|v| v.abs()).collect();
    let low = butter(2, Band::LowPass(STUDY_ENVELOPE_HZ), Some(fs))?;
    let envelope = sosfiltfilt(&low, &rectified)?;
    Ok(envelope
        .into_iter()
        .step_by(step.round() as usize)
        .collect())
}

/// Task error, Sec. 2.4: `sqrt(mean((wrist - target)^2))`.
pub fn task_error(wrist: &[f64], target: &[f64]) -> Result<f64, SignalError> {
    same_length("wrist", wrist, "target", target)?;
    check_finite("wrist", wrist)?;
    check_finite("target", target)?;
    let sum: f64 = wrist
        .iter()
        .zip(target)
        .map(|(w, t)| (w - t) * (w - t))
        .sum();
    Ok((sum / wrist.len() as f64).sqrt())
}

/// Metabolic cost, Sec. 2.5: `sum(m_ECR^2 + m_FCR^2)` of the normalised activations.
pub fn metabolic_cost(m_ecr: &[f64], m_fcr: &[f64]) -> Result<f64, SignalError> {
    same_length("m_ecr", m_ecr, "m_fcr", m_fcr)?;
    check_finite("m_ecr", m_ecr)?;
    check_finite("m_fcr", m_fcr)?;
    Ok(m_ecr.iter().zip(m_fcr).map(|(e, f)| e * e + f * f).sum())
}

/// The median frequency of one repetition's raw EMG at `fs`, Sec. 2.7: the study's band (zero
/// lag), the Welch PSD of 1 s segments overlapping by 0.5 s, the median in 20-500 Hz (to
/// Nyquist when that is lower).
pub fn median_frequency_of(raw: &[f64], fs: f64) -> Result<f64, SignalError> {
    let band = sosfiltfilt(&study_band(fs)?, raw)?;
    let nperseg = fs.round() as usize;
    let psd = welch(&band, fs, nperseg, Some(nperseg / 2))?;
    median_frequency(
        &psd.frequencies,
        &psd.density,
        Some((STUDY_HIGH_PASS_HZ, 500.0_f64.min(fs / 2.0))),
    )
}

/// The least-squares slope of `y` over its index 1, 2, ... (the median frequency over the
/// repetitions). At least two values.
pub fn regression_slope(y: &[f64]) -> Result<f64, SignalError> {
    check_finite("y", y)?;
    if y.len() < 2 {
        return Err(SignalError::TooShort {
            name: "y",
            len: y.len(),
            requirement: "a slope needs 2 values".into(),
        });
    }
    let n = y.len() as f64;
    let x_mean = (n + 1.0) / 2.0;
    let y_mean = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let dx = (i + 1) as f64 - x_mean;
        sxy += dx * (v - y_mean);
        sxx += dx * dx;
    }
    Ok(sxy / sxx)
}

/// The study's envelope chain online: raw EMG at `fs` in, a 100 Hz envelope sample out every
/// `fs / 100`-th sample. Allocation-free after [`OnlineStudyEnvelope::new`], O(1) per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineStudyEnvelope {
    band: super::SosFilter,
    low: super::SosFilter,
    decimate: u32,
    phase: u32,
}

impl OnlineStudyEnvelope {
    /// The chain at `fs`, a multiple of 100 Hz (1 kHz: the study's), starting at rest.
    pub fn new(fs: f64) -> Result<Self, SignalError> {
        check_positive("fs", fs)?;
        let step = fs / STUDY_ENVELOPE_RATE_HZ;
        if (step - step.round()).abs() > 1e-9 || !(1.0..=1e4).contains(&step) {
            return Err(SignalError::InvalidValue {
                name: "fs",
                value: fs,
                requirement: "a multiple of 100 Hz, at most 1 MHz",
            });
        }
        Ok(Self {
            band: super::SosFilter::new(&study_band(fs)?),
            low: super::SosFilter::new(&butter(2, Band::LowPass(STUDY_ENVELOPE_HZ), Some(fs))?),
            decimate: step.round() as u32,
            phase: 0,
        })
    }

    /// One raw sample: `Ok(Some(envelope))` on every `fs / 100`-th sample, `Ok(None)` between.
    /// A non-finite sample is refused (an error), the state unchanged: it neither enters the
    /// filters nor counts towards the next output.
    #[inline]
    pub fn step(&mut self, raw: f64) -> Result<Option<f64>, SignalError> {
        let band = self.band.step(raw)?;
        let envelope = self.low.step(band.abs())?;
        self.phase += 1;
        if self.phase == self.decimate {
            self.phase = 0;
            Ok(Some(envelope))
        } else {
            Ok(None)
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.band.reset();
        self.low.reset();
        self.phase = 0;
    }
}

fn same_length(
    name_a: &'static str,
    a: &[f64],
    name_b: &'static str,
    b: &[f64],
) -> Result<(), SignalError> {
    if a.len() != b.len() {
        return Err(SignalError::LengthMismatch {
            name_a,
            len_a: a.len(),
            name_b,
            len_b: b.len(),
        });
    }
    if a.is_empty() {
        return Err(SignalError::TooShort {
            name: name_a,
            len: 0,
            requirement: "at least one sample".into(),
        });
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_band_at_1_khz_is_the_20_hz_high_pass_and_a_band_pass_where_500_hz_is_below_nyquist() {
        let hp = study_band(1000.0).unwrap();
        // Zero lag doubles the attenuation: -6 dB at the edge, ~1 up to Nyquist.
        assert!((hp.gain_at(20.0, 1000.0).powi(2) - 0.5).abs() < 1e-9);
        assert!((hp.gain_at(499.0, 1000.0) - 1.0).abs() < 1e-3);
        let bp = study_band(2000.0).unwrap();
        assert!((bp.gain_at(500.0, 2000.0).powi(2) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn the_online_chain_is_the_causal_chain_decimated_and_refuses_non_finite_samples() {
        let x: Vec<f64> = (0..3000)
            .map(|k| (k as f64 * 0.37).sin() * (1.0 + (k as f64 * 0.003).sin()))
            .collect();
        let band = super::super::sosfilt(&study_band(1000.0).unwrap(), &x).unwrap();
        let rect: Vec<f64> = band.iter().map(|v| v.abs()).collect();
        let low = butter(2, Band::LowPass(STUDY_ENVELOPE_HZ), Some(1000.0)).unwrap();
        let want = super::super::sosfilt(&low, &rect).unwrap();
        let mut online = OnlineStudyEnvelope::new(1000.0).unwrap();
        let mut got = Vec::new();
        for (k, v) in x.iter().enumerate() {
            if k == 1500 {
                assert!(online.step(f64::NAN).is_err());
                assert!(online.step(f64::INFINITY).is_err());
            }
            if let Some(e) = online.step(*v).unwrap() {
                got.push((k, e));
            }
        }
        assert_eq!(got.len(), 300);
        for (k, e) in got {
            assert_eq!(k % 10, 9);
            assert!((e - want[k]).abs() < 1e-12, "{k}: {e} vs {}", want[k]);
        }
        assert!(OnlineStudyEnvelope::new(1050.0).is_err());
        assert!(OnlineStudyEnvelope::new(f64::NAN).is_err());
    }

    #[test]
    fn measures_of_known_signals() {
        assert!(
            (task_error(&[1.0, 2.0, 3.0], &[1.0, 1.0, 1.0]).unwrap() - (5.0_f64 / 3.0).sqrt())
                .abs()
                < 1e-15
        );
        assert_eq!(
            metabolic_cost(&[0.1, 0.2], &[0.3, 0.0]).unwrap(),
            0.1 * 0.1 + 0.2 * 0.2 + 0.3 * 0.3
        );
        assert!((regression_slope(&[60.0, 62.0, 64.0, 66.0]).unwrap() - 2.0).abs() < 1e-12);
        assert!(regression_slope(&[1.0]).is_err());
        assert!(task_error(&[1.0], &[1.0, 2.0]).is_err());
        assert!(metabolic_cost(&[], &[]).is_err());
        assert!(
            envelope_100hz(&[0.0; 3000], 1050.0).is_err(),
            "not a multiple of 100 Hz"
        );
        // A sine at 120 Hz has its median frequency there.
        let x: Vec<f64> = (0..5000)
            .map(|k| (2.0 * std::f64::consts::PI * 120.0 * k as f64 / 1000.0).sin())
            .collect();
        assert!((median_frequency_of(&x, 1000.0).unwrap() - 120.0).abs() < 1.0);
        let env = envelope_100hz(&x, 1000.0).unwrap();
        assert_eq!(env.len(), 500);
        // Away from the ends, the envelope is the rectified signal's mean (2 / pi for a unit sine,
        // here of its samples: 25 of them to three periods).
        let mean = x[2000..3000].iter().map(|v| v.abs()).sum::<f64>() / 1000.0;
        // (The sampled pattern repeats at 40 Hz, which the 5 Hz low-pass leaves at about 1e-4.)
        assert!((env[250] - mean).abs() < 1e-3, "{} vs {mean}", env[250]);
    }
}
