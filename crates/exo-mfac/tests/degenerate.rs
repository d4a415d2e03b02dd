//! One test per degenerate case of MFAC: each yields a visible status and a force within
//! the limits (pretension, maximum assistance or the nearest allowed band, reached at the rate
//! limit), and the nominal behaviour the paper describes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{mfac, settings, tick};
use exo_mfac::{
    AssistanceInput, AssistanceLaw, AssistanceStatus, ConstantFraction, Mfac, NoAssistance, SolvePath,
};

const FLAT: [f64; 10] = [70.0; 10];

fn assert_ramp(forces: &[f64], from: f64, to: f64) {
    let mut f = from;
    for (i, &got) in forces.iter().enumerate() {
        f = if to > f { (f + 10.0).min(to) } else { (f - 10.0).max(to) };
        assert!((got - f).abs() < 1e-12, "step {i}: {got} vs {f} (forces {forces:?})");
    }
}

#[test]
fn standing_with_too_little_torque_is_low_torque_pretension() {
    // 0.3 * 1 N*m / 0.07 m = 4.3 N < 5 N: no p <= p_max reaches the pretension.
    let mut m = mfac(10);
    let hist = [1.0; 10];
    let out = m.solve(&tick(&hist, 0.4, 0.5, 37.0));
    assert_eq!(out.status, AssistanceStatus::LowTorque);
    assert_eq!(out.f_ref, 27.0);
    assert_ramp(m.forces(), 37.0, 5.0);
    // Resting (recovery mode) with a small positive internal torque: the model is evaluable.
    let input = AssistanceInput { tau_hat: 0.5, ..tick(&hist, 0.4, 0.05, 37.0) };
    let out = m.solve(&input);
    assert_eq!(out.status, AssistanceStatus::LowTorque);
    assert!(out.cost.is_some() && m.v_pred()[9] < 0.4, "recovery predicted: {:?}", m.v_pred());
}

#[test]
fn subnormal_knee_torque_is_low_torque_with_finite_outputs() {
    // Found by the safety property with more cases: a history that predicts a torque of ~1e-307
    // N*m makes F / g overflow; p is then 0, as for a torque <= 0.
    let s = settings(3).taylor_order(exo_mfac::TaylorOrder::First).history_len(Some(4)).build().unwrap();
    let mut m = Mfac::new(s).unwrap();
    let hist = [-7.63086207873403e-309, 0.0, 0.0, 0.0];
    let input = AssistanceInput { tau_hat: 0.0, theta_rad: 0.0, ..tick(&hist, 0.0, 0.0, 175.0) };
    let out = m.solve(&input);
    assert_eq!(out.status, AssistanceStatus::LowTorque);
    assert_ramp(m.forces(), 175.0, 5.0);
    assert!(m.p().iter().chain(m.v_pred()).all(|x| x.is_finite()), "{:?} {:?}", m.p(), m.v_pred());
}

#[test]
fn negative_knee_torque_is_low_torque_pretension() {
    let mut m = mfac(10);
    let hist = [-20.0; 10];
    let out = m.solve(&tick(&hist, 0.4, 0.05, 12.0));
    assert_eq!(out.status, AssistanceStatus::LowTorque);
    assert_ramp(m.forces(), 12.0, 5.0);
    assert!(m.p().iter().all(|&p| p == 0.0), "no assistance level for negative torque: {:?}", m.p());
}

#[test]
fn torque_falling_below_pretension_within_the_horizon_is_low_torque() {
    // Rising from a squat: 30 N*m falling 400 N*m/s crosses the pretension band mid-horizon.
    let mut m = mfac(10);
    let hist: Vec<f64> = (0..10).map(|k| 30.0 + 4.0 * (9 - k) as f64).collect();
    let out = m.solve(&tick(&hist, 0.2, 0.3, 20.0));
    assert_eq!(out.status, AssistanceStatus::LowTorque, "predicted {:?}", m.torque_pred());
    assert_ramp(m.forces(), 20.0, 5.0);
}

#[test]
fn unsolved_qp_is_qp_failed_pretension() {
    // One interior-point iteration cannot solve the QP (both Clarabel attempts stop early).
    // The active-set path is off so that the tick reaches Clarabel.
    let mut m = Mfac::new(settings(10).qp_max_iter(1).active_set(false).build().unwrap()).unwrap();
    let out = m.solve(&tick(&FLAT, 0.6, 0.4, 45.0));
    assert_eq!(out.status, AssistanceStatus::QpFailed, "{out:?}");
    assert_eq!(out.iterations, 1);
    assert_ramp(m.forces(), 45.0, 5.0);
}

#[test]
fn fatigue_at_or_above_v_m_is_fatigue_limit_with_maximum_assistance() {
    let mut m = Mfac::new(settings(10).v_m(0.9).build().unwrap()).unwrap();
    let out = m.solve(&tick(&FLAT, 0.93, 0.4, 30.0));
    assert_eq!(out.status, AssistanceStatus::FatigueLimit);
    assert_eq!(out.cost, None, "k = 1/(V_m - V) is not defined");
    // Max assistance: min(180, 0.3 * 70 / L_a(60 deg)) = 0.3 * 70 / 0.07586 = 276.8 -> 180 N.
    assert_ramp(m.forces(), 30.0, 180.0);
    // V = 1 with V_m = 1 (the paper's setting).
    let mut m = mfac(10);
    let out = m.solve(&tick(&FLAT, 1.0, 0.4, 100.0));
    assert_eq!(out.status, AssistanceStatus::FatigueLimit);
    assert_eq!(out.f_ref, 110.0);
}

#[test]
fn fatigue_reaching_v_m_within_the_horizon_is_fatigue_limit() {
    // V_c just below V_m: without assistance V would cross V_m within the horizon.
    let mut m = Mfac::new(settings(10).v_m(0.9).c_f(0.5).build().unwrap()).unwrap();
    let out = m.solve(&tick(&FLAT, 0.8999, 0.9, 30.0));
    assert_eq!(out.status, AssistanceStatus::FatigueLimit);
    assert_eq!(out.f_ref, 40.0);
}

#[test]
fn non_finite_inputs_are_invalid_input_pretension() {
    let mut m = mfac(10);
    let base = tick(&FLAT, 0.5, 0.4, 50.0);
    let nan_hist = {
        let mut h = FLAT;
        h[4] = f64::NAN;
        h
    };
    let cases: Vec<(AssistanceInput<'_>, &str)> = vec![
        (AssistanceInput { v: f64::NAN, ..base }, "v"),
        (AssistanceInput { v: f64::INFINITY, ..base }, "v"),
        (AssistanceInput { e: f64::NAN, ..base }, "e"),
        (AssistanceInput { tau_hat: f64::NEG_INFINITY, ..base }, "tau_hat"),
        (AssistanceInput { theta_rad: f64::NAN, ..base }, "theta_rad"),
        (AssistanceInput { tau_history: &nan_hist, ..base }, "tau_history"),
    ];
    for (input, field) in cases {
        let out = m.solve(&input);
        assert_eq!(out.status, AssistanceStatus::InvalidInput { field });
        assert_eq!(out.status.to_string(), format!("invalid_input ({field})"));
        assert_ramp(m.forces(), 50.0, 5.0);
        assert!(m.forces().iter().chain(m.p()).chain(m.v_pred()).all(|x| x.is_finite()));
    }
    // A huge history overflows the derivative (inf - inf): also invalid, not NaN out.
    let huge: Vec<f64> = (0..10).map(|k| if k % 2 == 0 { 1e308 } else { -1e308 }).collect();
    let out = m.solve(&AssistanceInput { tau_history: &huge, ..base });
    assert_eq!(out.status, AssistanceStatus::InvalidInput { field: "tau_history" });
}

#[test]
fn out_of_range_inputs_are_invalid_input() {
    let mut m = mfac(10);
    let base = tick(&FLAT, 0.5, 0.4, 50.0);
    for (input, field) in [
        (AssistanceInput { v: -0.01, ..base }, "v"),
        (AssistanceInput { v: 1.5, ..base }, "v"),
        (AssistanceInput { e: 1.01, ..base }, "e"),
        (AssistanceInput { e: -0.5, ..base }, "e"),
    ] {
        assert_eq!(m.solve(&input).status, AssistanceStatus::InvalidInput { field });
        assert_eq!(m.forces()[0], 40.0);
    }
}

#[test]
fn non_finite_f_prev_restarts_from_pretension() {
    let mut m = mfac(10);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let out = m.solve(&tick(&FLAT, 0.5, 0.4, bad));
        assert_eq!(out.status, AssistanceStatus::InvalidInput { field: "f_prev" });
        assert_eq!(m.f_prev_used(), 5.0);
        assert!(m.forces().iter().all(|&f| f == 5.0));
    }
}

#[test]
fn f_prev_outside_the_limits_is_clamped_first() {
    let mut m = mfac(10);
    let out = m.solve(&tick(&FLAT, 0.5, 0.4, 400.0));
    assert_eq!(m.f_prev_used(), 180.0);
    assert!(out.f_ref >= 170.0 && out.f_ref <= 180.0, "{out:?}");
    let out = m.solve(&tick(&FLAT, 0.5, 0.4, -3.0));
    assert_eq!(m.f_prev_used(), 5.0);
    assert!(out.f_ref >= 5.0 && out.f_ref <= 15.0, "{out:?}");
}

#[test]
fn empty_or_short_history_is_short_history_pretension() {
    let mut m = mfac(10);
    let out = m.solve(&tick(&[], 0.5, 0.4, 30.0));
    assert_eq!(out.status, AssistanceStatus::ShortHistory { len: 0, needed: 10 });
    assert_ramp(m.forces(), 30.0, 5.0);
    let out = m.solve(&tick(&FLAT[..4], 0.5, 0.4, 30.0));
    assert_eq!(out.status, AssistanceStatus::ShortHistory { len: 4, needed: 10 });
    assert_eq!(out.status.to_string(), "short_history (4 torque samples, 10 needed)");
    // A longer history is fine: the last history_len samples are used.
    let long = [70.0; 25];
    assert!(m.solve(&tick(&long, 0.5, 0.4, 30.0)).status.is_nominal());
}

#[test]
fn force_too_high_to_come_down_in_time_is_unreachable() {
    // 20 N*m at 60 deg allows at most 0.3 * 20 / 0.0759 = 79 N; from 180 N at 10 N per step
    // the band is out of reach for the whole horizon of 5 steps.
    let mut m = mfac(5);
    let hist = [20.0; 5];
    let out = m.solve(&tick(&hist, 0.3, 0.4, 180.0));
    assert_eq!(out.status, AssistanceStatus::Unreachable);
    assert_ramp(m.forces(), 180.0, 79.0);
}

#[test]
fn non_positive_internal_torque_in_fatigue_mode_is_pretension() {
    let mut m = mfac(10);
    let input = AssistanceInput { tau_hat: -1.0, ..tick(&FLAT, 0.5, 0.4, 25.0) };
    let out = m.solve(&input);
    assert_eq!(out.status, AssistanceStatus::NonPositiveInternalTorque);
    assert_ramp(m.forces(), 25.0, 5.0);
    // In recovery mode tau_hat is not used (eq 25 is not needed).
    let input = AssistanceInput { tau_hat: -1.0, ..tick(&FLAT, 0.5, 0.05, 25.0) };
    assert!(m.solve(&input).status.is_nominal());
}

#[test]
fn recovery_mode_is_pretension_reached_at_the_rate_limit() {
    // In recovery k does not depend on p: the optimum is the least force, F_min at the rate limit.
    // By the active-set path (certified, no Clarabel QP) and by Clarabel alone (one QP: in
    // recovery the QP is the exact problem).
    let mut m = mfac(10);
    let mut clarabel = Mfac::new(settings(10).active_set(false).build().unwrap()).unwrap();
    for (m, path) in [(&mut m, SolvePath::ActiveSet), (&mut clarabel, SolvePath::Clarabel)] {
        let out = m.solve(&tick(&FLAT, 0.7, 0.05, 42.0));
        assert!(out.status.is_nominal() && out.path == path, "{out:?}");
        assert_eq!(out.iterations, u32::from(path == SolvePath::Clarabel), "{out:?}");
        for (i, &f) in m.forces().iter().enumerate() {
            let want = (42.0 - 10.0 * (i + 1) as f64).max(5.0);
            assert!((f - want).abs() < 1e-6, "step {i}: {f} vs {want}");
        }
    }
}

#[test]
fn assistance_grows_with_fatigue() {
    // The paper's Fig. 7: low fatigue, little assistance; as V grows, F_ref rises to the limits.
    let mut m = mfac(10);
    let mut last = 0.0;
    let mut forces = Vec::new();
    for &v in &[0.0, 0.3, 0.6, 0.8, 0.9, 0.95] {
        m.reset();
        let out = m.solve(&tick(&FLAT, v, 0.4, 60.0));
        assert!(out.status.is_nominal() && out.certified, "{out:?}");
        let mean = m.forces().iter().sum::<f64>() / 10.0;
        assert!(mean >= last - 1e-9, "V = {v}: mean force {mean} < {last}");
        last = mean;
        forces.push(mean);
    }
    assert!(forces[0] < 20.0 && forces[5] > 100.0, "{forces:?}");
}

#[test]
fn every_law_runs_behind_the_shared_trait() {
    let mut laws: Vec<Box<dyn AssistanceLaw>> =
        vec![Box::new(mfac(10)), Box::new(NoAssistance::default()), Box::new(ConstantFraction::default())];
    let input = tick(&FLAT, 0.9, 0.4, 60.0);
    let refs: Vec<f64> = laws.iter_mut().map(|l| l.step(&input).f_ref).collect();
    // MFAC at high fatigue assists more than pretension; constant 15 % (0.15 * 70 / 0.0759 =
    // 138 N) is reached at the rate limit.
    assert!(refs[0] > 60.0 && refs[1] == 50.0 && refs[2] == 70.0, "{refs:?}");
    for l in &laws {
        assert_eq!((l.limits().f_min(), l.limits().f_max(), l.limits().df_max()), (5.0, 180.0, 10.0));
    }
}
