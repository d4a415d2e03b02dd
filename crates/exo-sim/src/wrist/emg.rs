//! Raw surface EMG of the wrist muscles at 1 kHz, with a spectrum that compresses with fatigue.
//!
//! A sample is white noise shaped by a 2nd-order Butterworth band-pass, scaled to unit RMS and
//! by the muscle's activation and gain, plus the amplifier's noise floor (exo's knee EMG,
//! [`crate::sensors::EmgSynth`], does the same with a fixed band).
//!
//! The band is the participant's fresh band scaled by the fibres' relative conduction velocity
//! `k`: the surface EMG power spectrum of a muscle scales with conduction velocity,
//! `P(f) = (1/v^2) G(f d / v)` (Lindström & Magnusson, Proc. IEEE 65, 1977), so a slower
//! conduction compresses it towards low frequencies and its median frequency falls in
//! proportion. Conduction velocity falls as a muscle fatigues (Merletti, Knaflitz & De Luca,
//! J. Appl. Physiol. 69, 1990, report falls of the order of 10-30 % at the end of sustained
//! contractions); here `k = 1 - 0.25 V` with `V` eq 8's fatigue ([`COMPRESSION_AT_FULL_FATIGUE`],
//! ours within that range). Recruitment of faster motor units as a fatigued muscle is driven
//! harder, which the study's Discussion invokes for its rising median frequency, is not modelled.

use exo_core::signal::{Band, SosFilter, butter};

use crate::rng::Rng;

use super::{DT, WristError};

/// Relative fall of conduction velocity (and of every frequency of the spectrum) at `V = 1`.
pub const COMPRESSION_AT_FULL_FATIGUE: f64 = 0.25;

/// The band is redesigned when the compression moved by more than this, relative.
const REDESIGN_STEP: f64 = 0.002;

/// One muscle's raw EMG.
#[derive(Debug, Clone)]
pub struct WristEmg {
    fresh_band: (f64, f64),
    gain: f64,
    noise: f64,
    k: f64,
    filter: SosFilter,
    normalization: f64,
    rng: Rng,
}

impl WristEmg {
    /// Gain (uV RMS at full activation), noise floor (uV RMS), the fresh band (Hz), a seed.
    pub fn new(gain_uv: f64, noise_uv: f64, fresh_band: (f64, f64), seed: u64) -> Result<Self, WristError> {
        let (filter, normalization) = design(fresh_band, 1.0)?;
        Ok(Self { fresh_band, gain: gain_uv, noise: noise_uv, k: 1.0, filter, normalization, rng: Rng::new(seed) })
    }

    /// The conduction-velocity factor in force.
    pub fn compression(&self) -> f64 {
        self.k
    }

    /// One sample (uV) at activation `a` and fatigue `v` (both in [0, 1]).
    pub fn sample(&mut self, a: f64, v: f64) -> Result<f64, WristError> {
        let k = 1.0 - COMPRESSION_AT_FULL_FATIGUE * v.clamp(0.0, 1.0);
        if (k - self.k).abs() > REDESIGN_STEP * self.k {
            let state = self.filter.state().to_vec();
            let (filter, normalization) = design(self.fresh_band, k)?;
            self.filter = filter;
            // The same carrier goes on: the old state in the new sections (both are 2nd order).
            self.filter.set_state(&state)?;
            self.normalization = normalization;
            self.k = k;
        }
        let carrier = self.filter.step(self.rng.normal())? * self.normalization;
        Ok(self.gain * a.clamp(0.0, 1.0) * carrier + self.noise * self.rng.normal())
    }
}

/// The band scaled by `k`, and the inverse of its output RMS for unit white noise (the sum of
/// its squared impulse response).
fn design(band: (f64, f64), k: f64) -> Result<(SosFilter, f64), WristError> {
    let sos = butter(2, Band::BandPass(band.0 * k, band.1 * k), Some(1.0 / DT))?;
    let mut probe = SosFilter::new(&sos);
    let mut energy = 0.0;
    for n in 0..4000 {
        let y = probe.step(if n == 0 { 1.0 } else { 0.0 })?;
        energy += y * y;
    }
    Ok((SosFilter::new(&sos), 1.0 / energy.sqrt()))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use exo_core::signal::stiffness::median_frequency_of;

    #[test]
    fn the_median_frequency_falls_with_fatigue_and_the_rms_follows_activation() {
        let mut emg = WristEmg::new(400.0, 0.0, (35.0, 180.0), 3).unwrap();
        let record =
            |emg: &mut WristEmg, a: f64, v: f64| (0..8000).map(|_| emg.sample(a, v).unwrap()).collect::<Vec<f64>>();
        let fresh = record(&mut emg, 0.2, 0.0);
        let tired = record(&mut emg, 0.2, 0.8);
        let rms = (fresh.iter().map(|x| x * x).sum::<f64>() / fresh.len() as f64).sqrt();
        assert!((rms - 80.0).abs() < 4.0, "{rms}");
        let (f0, f1) = (median_frequency_of(&fresh, 1000.0).unwrap(), median_frequency_of(&tired, 1000.0).unwrap());
        // The spectrum scales by k = 0.8: the median frequency with it (the 20 Hz high-pass of
        // the study's band moves it a little).
        assert!((f1 / f0 - 0.8).abs() < 0.05, "{f0} -> {f1}");
        assert!(f0 > 60.0 && f0 < 130.0, "{f0}");
    }
}
