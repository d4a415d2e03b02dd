//! The knee torque the foundation's pipeline computes from the simulated sensors (IMUs through
//! `exo_core::imu`, FT sensors and load cell through `KneeTorquePipeline`) matches the
//! simulator's own.
//!
//! Tolerances:
//! - with ideal IMUs and noise-free FT sensors (range and resolution only), every sample must be
//!   within the quantization bound `sum_c sum_i |J_c[knee, i]| res_i / 2` (res = 0.5 N, 0.02 N m:
//!   each wrench component is off by at most half a step, mapped to the knee by eq 3's
//!   Jacobians at the true q), plus 1e-6 N m for the IMU round trip;
//! - with the realistic sensors (IMU noise 0.03 deg and drift up to 0.3 deg, FT noise), the
//!   knee angle is within 1 deg and the torque within 4 N m of the truth at every sample and
//!   1 N m RMS: the torque's sensitivity to an angle error is about |F| times the shank length
//!   (900 N x 0.45 m = 7 N m per degree), and the relative drift of two IMUs stays below
//!   0.5 deg over a minute.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_core::kinematics::KinematicsData;
use exo_hal::sim::session::{ControlInput, Session, SessionSettings};
use exo_hal::sim::{ImuNoise, MotionKind, Preset, Simulator, WrenchSpec};
use nalgebra::Matrix6xX;

fn quantization_bound(sim: &Simulator, q: &[f64; 5]) -> f64 {
    let model = sim.model();
    let mut data = KinematicsData::new(model);
    model.forward_kinematics(&mut data, q).unwrap();
    let knee = model.joint_index("knee_sagittal").unwrap();
    let res = [0.25, 0.25, 0.25, 0.01, 0.01, 0.01];
    let mut bound = 0.0;
    for frame in ["ft_front", "ft_rear"] {
        let mut j = Matrix6xX::zeros(model.nq());
        model.frame_jacobian(&data, model.frame_id(frame).unwrap(), &mut j).unwrap();
        for (i, r) in res.iter().enumerate() {
            bound += j[(i, knee)].abs() * r;
        }
    }
    bound
}

/// Runs `motion` with the recording's 200 Hz sensing and returns (max |dtau|, rms dtau,
/// max |dtheta| deg, max bound excess).
fn compare(preset: Preset, motion: MotionKind, ideal: bool, worn: bool, until: f64) -> (f64, f64, f64, f64) {
    let mut c = common::config(preset, motion, 7);
    if ideal {
        c.imu_noise = ImuNoise::NONE;
        c.wrench = WrenchSpec::IT_SHOE_NOISELESS;
        c.load_cell.noise = 0.0;
    }
    c.device_worn = worn;
    let sim = Simulator::new(c).unwrap();
    let settings = SessionSettings { control_divisor: 5, ..SessionSettings::default() };
    let mut session = Session::new(sim, settings).unwrap();
    let mut law = |i: &ControlInput| if worn { 5.0 + 0.3 * i.knee.tau_kf.max(0.0) } else { 0.0 };
    let (mut max_err, mut sum2, mut n, mut max_angle, mut excess) = (0.0_f64, 0.0, 0, 0.0_f64, f64::MIN);
    let end = if session.sim().plan().is_held() { until.min(20.0) } else { until };
    while !session.sim().finished() && session.sim().truth().time < end {
        // The truth before the step is what the control tick of this step senses.
        let before = *session.sim().truth();
        session.step(&mut law).unwrap();
        let Some(tick) = session.last_tick().copied() else { continue };
        if (tick.time - before.time).abs() > 1e-9 || !before.sensors_sampled {
            continue;
        }
        let k = tick.knee.expect("no faults are scheduled");
        // Eq 3 truth; with the device worn the load cell is compared through tau_hat below.
        let err = k.tau_kf - before.body.knee.tau_kf;
        max_err = max_err.max(err.abs());
        sum2 += err * err;
        n += 1;
        max_angle = max_angle.max((k.flexion - before.body.knee.flexion).abs().to_degrees());
        if ideal {
            excess = excess.max(err.abs() - quantization_bound(session.sim(), &before.body.q) - 1e-6);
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
            let (max_err, rms, max_angle, excess) = compare(preset, motion, true, false, until);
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
            let (max_err, rms, max_angle, _) = compare(preset, motion, false, false, until);
            assert!(max_err < 4.0, "{preset:?} {motion:?}: max error {max_err} N m");
            assert!(rms < 1.0, "{preset:?} {motion:?}: rms error {rms} N m");
            assert!(max_angle < 1.0, "{preset:?} {motion:?}: angle error {max_angle} deg");
        }
    }
}

#[test]
fn worn_device_torque_matches_and_the_internal_torque_accounts_for_the_cable() {
    let (max_err, rms, _, excess) = compare(Preset::S1, MotionKind::PeriodicSquat, true, true, 30.0);
    assert!(excess <= 0.0 && max_err < 0.3 && rms < 0.1, "{max_err} {rms} {excess}");
    // tau_hat = tau_kf - F_lc L_a (eq 4) with the measured tension: compare with the truth.
    let mut c = common::config(Preset::S1, MotionKind::StaticSquat, 5);
    c.device_worn = true;
    let mut session = Session::new(Simulator::new(c).unwrap(), SessionSettings::default()).unwrap();
    let mut law = exo_hal::sim::session::constant_fraction(0.15, 5.0, 180.0, 10.0);
    let mut checked = 0;
    while session.sim().truth().time < 15.0 {
        let before = *session.sim().truth();
        session.step(&mut law).unwrap();
        let tick = *session.last_tick().unwrap();
        if (tick.time - before.time).abs() > 1e-9 || before.time < 6.0 {
            continue;
        }
        let k = tick.knee.unwrap();
        // The device torque from the load cell: its noise (0.3 N RMS) times L_a (0.065 m) is
        // 0.02 N m RMS; 0.1 N m is five of those. eq 4 then subtracts it from eq 3's torque.
        assert!((k.tau_d - before.knee.tau_d).abs() < 0.1, "{} vs {}", k.tau_d, before.knee.tau_d);
        assert!((k.tau_hat - (k.tau_kf - k.tau_d)).abs() < 1e-12);
        assert!(before.knee.tau_d > 0.1 * before.knee.tau_kf, "{:?}", before.knee);
        checked += 1;
    }
    assert!(checked > 500);
}
