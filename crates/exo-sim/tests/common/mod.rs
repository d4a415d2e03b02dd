//! Shared fixtures of the exo-sim integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use exo_sim::{MotionKind, Preset, SimConfig, Simulator, SubjectSpec};

/// The template leg of the repository.
pub fn template() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/lower_limb.urdf");
    std::fs::read_to_string(path).unwrap()
}

/// A configuration for one of the paper's subjects.
pub fn config(preset: Preset, motion: MotionKind, seed: u64) -> SimConfig {
    let mut c = SimConfig::new(SubjectSpec::preset(preset), template(), motion);
    c.seed = seed;
    c
}

/// A simulator for one of the paper's subjects.
pub fn sim(preset: Preset, motion: MotionKind, seed: u64) -> Simulator {
    Simulator::new(config(preset, motion, seed)).unwrap()
}

/// Pearson correlation.
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}
