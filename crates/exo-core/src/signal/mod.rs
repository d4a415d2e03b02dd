//! Signal processing for EMG, without I/O.
//!
//! The EMG chain of the MFAC paper (`mfac-knee-exoskeleton.md`, Fig. 5 and Sec. III-A):
//! Butterworth band-pass 20-450 Hz, full-wave rectification, 2nd-order 1 Hz low-pass applied
//! forward and backward (zero phase), normalization by MVC (eq 7), resampling 1000 Hz -> 200 Hz
//! and 250 equally spaced points per motion pattern (Sec. III-B). Plus the Welch PSD and its
//! median frequency (eq 1 of section 2.7 of `emg-stiffness-command-strategies.md`), and that
//! study's own chain and measures ([`stiffness`]: its band at 1 kHz, 100 Hz envelope, task error,
//! metabolic cost, median frequency and its slope over repetitions).
//!
//! The design and filtering functions follow SciPy (`butter(..., output='sos')`, `sosfilt`,
//! `sosfilt_zi`, `sosfiltfilt`, `welch`) and agree with it to 1e-9 (checked in
//! `tests/python/test_signal.py`).
//!
//! Online vs batch: [`SosFilter`] and [`EnvelopeFilter`] allocate in `new` only; their `step`
//! is allocation-free and rejects non-finite samples without touching the state. Batch
//! functions validate their inputs (finite, lengths, ranges) and return a new `Vec`.

mod butter;
mod emg;
mod error;
mod sos;
mod spectral;
pub mod stiffness;

pub use butter::{Band, MAX_ORDER, butter};
pub use emg::{
    EnvelopeFilter, MvcNormalization, Phase, RestSubtraction, envelope, equally_spaced,
    equally_spaced_indices, normalize_mvc, rectify, resample_to,
};
pub use error::SignalError;
pub use sos::{Sos, SosFilter, sosfilt, sosfilt_zi, sosfiltfilt};
pub use spectral::{Psd, hann_periodic, median_frequency, welch};

#[cfg(test)]
mod tests;
