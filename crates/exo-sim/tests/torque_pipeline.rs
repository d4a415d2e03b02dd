//! The knee torque the foundation's pipeline computes from the simulated sensors (IMUs through
//! `exo_core::imu`, FT sensors through `KneeTorquePipeline`, as the recordings process them:
//! [`exo_sim::record::OfflineSensing`]) matches the simulator's own, device not worn. (With the
//! device worn, the controller's own tick is compared with the truth in the workspace's
//! `tests/sim_closed_loop.rs`.)
//!
//! Tolerances:
//! - with ideal IMUs and noise-free FT sensors (range and resolution only), every sample must be
//!   within the quantization bound `sum_c sum_i |J_c[knee, i]| res_i / 2` (res = 0.5 N, 0.02 N m:
//!   each wrench component is off by at most half a step, mapped to the knee by eq 3's
//!   Jacobians at the true q), plus 1e-6 N m for the IMU round trip;
//! - with the realistic sensors (IMU noise 0.03 deg and drift up to 0.3 deg, FT noise), the
//!   knee angle is within 1 deg and the torque within 6 N m of the truth at every sample and
//!   2 N m RMS: the torque's sensitivity to an angle error is about |F| times the shank length
//!   (900 N x 0.45 m = 7 N m per degree standing, up to 1.3 body weights on a stair, S1's
//!   1150 N x 0.45 m = 8.5 N m per degree), and the relative drift of two IMUs, each drifting
//!   up to 0.3 deg, is at most 0.6 deg (5.1 N m at a stair's peak; 0.3 deg held over a motion
//!   is 2 N m RMS). Which drift a run gets is its seed's: at seed 7, S1's M2 has an RMS of
//!   1.24 N m and S1's M4 a largest error of 4.66 N m.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_sim::record::{KNEE_DIVISOR, OfflineSensing};
use exo_sim::{DT, ImuNoise, MotionKind, Preset, Simulator, WrenchSpec};

/// Runs `motion` with the recording's 200 Hz sensing and returns (max |dtau|, rms dtau,
/// max |dtheta| deg, max bound excess).
fn compare(preset: Preset, motion: MotionKind, ideal: bool, until: f64) -> (f64, f64, f64, f64) {
    let mut c = common::config(preset, motion, 7);
    if ideal {
        c.imu_noise = ImuNoise::NONE;
        c.wrench = WrenchSpec::IT_SHOE_NOISELESS;
    }
    let mut sim = Simulator::new(c).unwrap();
    let mut sensing = OfflineSensing::calibrated(&mut sim).unwrap();
    let (mut max_err, mut sum2, mut n, mut max_angle, mut excess) = (0.0_f64, 0.0, 0, 0.0_f64, f64::MIN);
    let end = if sim.plan().is_held() { until.min(20.0) } else { until };
    while !sim.finished() && sim.truth().time < end {
        // The truth before the step is what is sensed on the samples it published.
        let before = *sim.truth();
        let due = ((before.time / DT).round() as u64).is_multiple_of(u64::from(KNEE_DIVISOR));
        let sensed = if due { sensing.sense() } else { None };
        sim.step().unwrap();
        let Some(k) = sensed.filter(|_| before.sensors_sampled) else { continue };
        let err = k.tau_kf - before.body.knee.tau_kf;
        max_err = max_err.max(err.abs());
        sum2 += err * err;
        n += 1;
        max_angle = max_angle.max((k.flexion - before.body.knee.flexion).abs().to_degrees());
        if ideal {
            excess = excess.max(err.abs() - sim.config().wrench.quantization_bound(sim.model(), &before.body.q, "knee_sagittal").unwrap() - 1e-6);
        }
    }
    assert!(n > 500, "{n} samples");
    (max_err, (sum2 / n as f64).sqrt(), max_angle, excess)
}

/// Every subject and training motion, the first 20 s of each (several repetitions; debug
/// builds run these), or to the end for S1 (`full`: the IMU drift grows over the run).
fn cases(full: bool) -> Vec<(Preset, MotionKind, f64)> {
    let mut out = Vec::new();
    for preset in [Preset::S1, Preset::S2, Preset::S3] {
        for motion in MotionKind::TRAINING {
            out.push((preset, motion, if full && preset == Preset::S1 { f64::INFINITY } else { 20.0 }));
        }
    }
    out
}

#[test]
fn ideal_sensors_match_within_ft_resolution() {
    for (preset, motion, until) in cases(false) {
        {
            let (max_err, rms, max_angle, excess) = compare(preset, motion, true, until);
            assert!(excess <= 0.0, "{preset:?} {motion:?}: error exceeds the quantization bound by {excess}");
            assert!(max_angle < 1e-6, "{preset:?} {motion:?}: angle error {max_angle} deg");
            assert!(max_err < 0.3 && rms < 0.1, "{preset:?} {motion:?}: {max_err} {rms}");
        }
    }
}

#[test]
fn realistic_sensors_match_within_their_noise() {
    for (preset, motion, until) in cases(true) {
        {
            let (max_err, rms, max_angle, _) = compare(preset, motion, false, until);
            assert!(max_err < 6.0, "{preset:?} {motion:?}: max error {max_err} N m");
            assert!(rms < 2.0, "{preset:?} {motion:?}: rms error {rms} N m");
            assert!(max_angle < 1.0, "{preset:?} {motion:?}: angle error {max_angle} deg");
        }
    }
}
