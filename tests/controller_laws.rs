//! The simulated static squat of S1 under each assistance law, through the whole controller
//! (sensing, GPR, fatigue, law, supervisor, force loop, simulated actuator). The oracle is the simulator's truth (the cable tension it simulates) and the
//! laws' definitions (F = f_min; F = 0.15 tau_kf / L_a); MFAC against constant follows the
//! trend of Fig. 7 of the paper (less assistance early, more once fatigued).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use controller_support::{Tick, config_text, controller, run_until, t};
use exo_core::knee::MomentArm;
use exo_record::SupervisorCode;

fn run(law: &str, seconds: f64) -> Vec<Tick> {
    let text = match law {
        "constant" => config_text(&[("kind = \"mfac\"", "kind = \"constant\"")], "[law.constant]\nfraction = 0.15\n"),
        other => config_text(&[("kind = \"mfac\"", &format!("kind = \"{other}\""))], ""),
    };
    let mut ctl = controller(&text);
    run_until(&mut ctl, seconds)
}

fn assisting(ticks: &[Tick]) -> impl Iterator<Item = &Tick> {
    ticks.iter().filter(|k| k.r.supervisor == SupervisorCode::Assisting as u8)
}

#[test]
fn every_law_calibrates_then_assists_without_faults_and_within_limits() {
    for law in ["none", "constant", "mfac"] {
        let ticks = run(law, 6.0);
        let first = ticks.iter().position(|k| k.r.supervisor == SupervisorCode::Assisting as u8).unwrap();
        assert!((0.85..=0.95).contains(&t(&ticks[first].r)), "{law}: calibration ends at {}", t(&ticks[first].r));
        for k in &ticks {
            assert_eq!(k.r.faults, 0, "{law}: fault at {} s: {:?}", t(&k.r), k.r);
            assert!((5.0..=180.0).contains(&k.r.force_ref));
        }
        for w in ticks.windows(2) {
            assert!((w[1].r.force_ref - w[0].r.force_ref).abs() <= 10.0 + 1e-9, "{law}: rate limit");
        }
        // The sensed knee torque of the held squat is substantial and the GPR estimate is a
        // proper activation.
        let held: Vec<&Tick> = assisting(&ticks).filter(|k| t(&k.r) > 4.0).collect();
        assert!(held.iter().all(|k| k.r.tau_kf > 20.0), "{law}: tau_kf {}", held[0].r.tau_kf);
        assert!(held.iter().all(|k| (0.0..=1.0).contains(&k.r.activation) && k.r.activation_std > 0.0));
        assert!(held.last().unwrap().r.fatigue > 0.0, "{law}: V grows in the held squat");
    }
}

#[test]
fn no_assistance_holds_the_pretension_and_constant_compensates_15_percent() {
    let none = run("none", 5.0);
    for k in assisting(&none) {
        assert_eq!(k.r.force_ref, 5.0);
    }
    let last = none.last().unwrap().r;
    assert!((last.force_measured - 5.0).abs() < 3.0, "the force loop holds ~5 N: {}", last.force_measured);

    let constant = run("constant", 6.0);
    let la = MomentArm::default();
    let held: Vec<&Tick> = assisting(&constant).filter(|k| t(&k.r) > 4.5).collect();
    for k in &held {
        let target = (0.15 * k.r.tau_kf / la.at_rad(k.r.knee_flexion).unwrap()).clamp(5.0, 180.0);
        assert!((k.r.force_ref - target).abs() < 10.0 + 1e-9, "F_ref {} vs 0.15 tau/L_a {}", k.r.force_ref, target);
    }
    // The cable follows the reference (the simulated tension through the load cell).
    let mean_err = held.iter().map(|k| (k.r.force_measured - k.r.force_ref).abs()).sum::<f64>() / held.len() as f64;
    assert!(mean_err < 5.0, "mean tracking error {mean_err} N");
    let p = held.iter().map(|k| k.r.tau_d / k.r.tau_kf).sum::<f64>() / held.len() as f64;
    assert!((p - 0.15).abs() < 0.03, "device share of the knee torque {p}");
}

/// When the estimated V first reaches `v`, s.
fn time_to(ticks: &[Tick], v: f64) -> Option<f64> {
    ticks.iter().find(|k| k.r.fatigue >= v).map(|k| t(&k.r))
}

#[test]
fn mfac_follows_fig_7_less_assistance_early_rising_to_f_max_and_a_later_v_of_0_8_than_15_percent() {
    // The static squat held to V = 0.8 under each law (the paper: 66.95 s, 73.6 s, 76.15 s).
    let seconds = 110.0;
    let (none, constant, mfac) = (run("none", 80.0), run("constant", seconds), run("mfac", seconds));
    let mean = |ticks: &[Tick], from: f64, to: f64| {
        let v: Vec<f64> = ticks.iter().filter(|k| (from..to).contains(&t(&k.r))).map(|k| k.r.force_ref).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (c_early, m_early) = (mean(&constant, 4.0, 8.0), mean(&mfac, 4.0, 8.0));
    assert!(m_early < 0.5 * c_early, "early: MFAC {m_early} N vs constant {c_early} N");
    // The tension rises with V and saturates at F_max before V = 0.8.
    let (t_none, t_const, t_mfac) = (time_to(&none, 0.8).unwrap(), time_to(&constant, 0.8).unwrap(), time_to(&mfac, 0.8).unwrap());
    let at_f_max = mfac.iter().find(|k| k.r.force_ref >= 180.0 - 1e-9).map(|k| t(&k.r)).unwrap();
    assert!(at_f_max < t_mfac, "F_max at {at_f_max} s, before V = 0.8 at {t_mfac} s");
    let m_late = mean(&mfac, t_mfac - 5.0, t_mfac);
    assert!(m_late > mean(&constant, t_const - 5.0, t_const), "late: MFAC {m_late} N above the constant law");
    assert!(t_none < t_const && t_const < t_mfac, "time to V = 0.8: none {t_none} s, 15 % {t_const} s, MFAC {t_mfac} s");
    // The fatigue estimate follows the simulated subject's true fatigue.
    assert!((60.0..80.0).contains(&t_none), "unassisted V = 0.8 at {t_none} s (S1's true 67.2 s)");
}
