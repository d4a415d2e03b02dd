//! The raw EMG the simulator synthesises is recovered by the signal chain of Fig. 5 (band-pass
//! 20-450 Hz, rectification, 2nd-order 1 Hz zero-phase low-pass, MVC normalization of eq 7,
//! all from `exo_core::signal`) with a correlation above 0.9 to the true activation.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_core::signal::normalize_mvc;
use exo_sim::record::training_envelope;
use exo_sim::rng::Rng;
use exo_sim::sensors::EmgSynth;
use exo_sim::{MotionKind, Preset, Physiology};

fn mvc_of(p: &Physiology) -> f64 {
    // An MVC trial: 3 s at full activation.
    let mut synth = EmgSynth::new(p.emg_rms_at_mvc_uv, p.emg_baseline_uv, 1000.0, Rng::new(99)).unwrap();
    let raw: Vec<f64> = (0..5000).map(|k| synth.sample(if (1000..4000).contains(&k) { 1.0 } else { 0.0 })).collect();
    training_envelope(&raw, 1000.0).unwrap().into_iter().fold(0.0, f64::max)
}

#[test]
fn the_signal_chain_recovers_the_activation() {
    // Every subject and motion, the first 30 s (several repetitions; debug builds run this).
    for preset in [Preset::S1, Preset::S2, Preset::S3] {
        for motion in MotionKind::TRAINING {
            let mut sim = common::sim(preset, motion, 21);
            let (mut raw, mut truth) = (Vec::new(), Vec::new());
            while !sim.finished() && sim.truth().time < 30.0 {
                let t = sim.step().unwrap();
                raw.push(t.emg_uv);
                truth.push(t.activation);
            }
            let mvc = mvc_of(&sim.config().subject.physiology);
            let recovered = normalize_mvc(&training_envelope(&raw, 1000.0).unwrap(), mvc, 0.0, true).unwrap();
            let r = common::correlation(&recovered, &truth);
            let mean_err = recovered.iter().zip(&truth).map(|(a, b)| (a - b).abs()).sum::<f64>() / truth.len() as f64;
            println!("{preset:?} {motion:?}: r = {r:.3}, mean |M - M_true| = {mean_err:.3}");
            assert!(r > 0.9, "{preset:?} {motion:?}: r = {r}");
            // Scale: normalized by its own MVC the EMG gives the activation itself.
            assert!(mean_err < 0.04, "{preset:?} {motion:?}: {mean_err}");
        }
    }
}
