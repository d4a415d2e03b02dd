//! The measured activation of the MFAC paper's Figs. 7-9: the simulated recording's raw EMG
//! through the processing of Sec. IV-A (the same [`exo_sim::record::training_envelope`] that
//! `exo-train`'s data go through: 20-450 Hz band-pass, rectification, zero-phase 2nd-order
//! 1 Hz low-pass), normalised by eq 7 with the subject's MVC and rest levels.

use exo_core::signal::MvcNormalization;
use exo_sim::SubjectSpec;
use exo_sim::record::{MvcTrials, emg_normalization, training_envelope};

use crate::ExperimentError;

/// The EMG sample rate of the simulator, Hz.
const EMG_RATE_HZ: f64 = 1000.0;

/// A subject's EMG normalisation (eq 7, [`exo_sim::record::emg_normalization`]: the rest
/// baseline taken off in power, divided by the MVC, in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmgReference {
    norm: MvcNormalization,
}

impl EmgReference {
    /// The reference of `subject`'s EMG from the MVC and rest trials a lab records before the
    /// session ([`MvcTrials`], the same that `exo sim record` writes for `exo-train`).
    pub fn of(subject: &SubjectSpec, seed: u64) -> Result<Self, ExperimentError> {
        let signal = |e: exo_core::signal::SignalError| ExperimentError::Signal(e.to_string());
        let trials = MvcTrials::of(subject, seed).map_err(signal)?;
        let norm = emg_normalization(trials.mvc().map_err(signal)?, trials.rest)
            .map_err(|e| ExperimentError::Signal(format!("EMG reference: {e}")))?;
        Ok(Self { norm })
    }

    /// The MVC level of the envelope, uV.
    pub fn mvc(&self) -> f64 {
        self.norm.mvc()
    }

    /// The rest baseline of the envelope, uV.
    pub fn rest(&self) -> f64 {
        self.norm.rest()
    }

    /// The normalised envelope of the raw EMG `emg_uv` (stamped `time_ns`, 1 kHz) at times `t`
    /// (s): eq 7 on the envelope, clamped to [0, 1], linearly interpolated.
    pub fn activation_at(&self, emg_uv: &[f64], time_ns: &[u64], t: &[f64]) -> Result<Vec<f64>, ExperimentError> {
        let signal = |e: exo_core::signal::SignalError| ExperimentError::Signal(e.to_string());
        if emg_uv.len() < 2 {
            return Ok(vec![0.0; t.len()]);
        }
        let env = training_envelope(emg_uv, EMG_RATE_HZ).map_err(signal)?;
        let t_src: Vec<f64> = time_ns.iter().map(|&ns| ns as f64 * 1e-9).collect();
        let (lo, hi) = (t_src[0], t_src[t_src.len() - 1]);
        let t_dst: Vec<f64> = t.iter().map(|&x| x.clamp(lo, hi)).collect();
        let at = exo_core::signal::resample_to(&t_src, &env, &t_dst).map_err(signal)?;
        self.norm.normalize(&at).map_err(signal)
    }
}
