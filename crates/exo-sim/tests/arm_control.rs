//! The exoskeleton's controllers of Ali & Tokhi in the loop with the simulated arm: each trial
//! of the Fig. 11 raise-and-hold under Table 9's conditions, with the paper's measures (eqs
//! 8-10). What is checked is what the simulation itself says, with its tolerances: the
//! ordering the paper reports for both laws (condition 2 tracks worst; condition 3, the assisted
//! one, as well as condition 1 here, better than it in the paper), the
//! exoskeleton's torque within Table 8's range, its share of the hold in condition 3, and a
//! deterministic trial. The paper's comparison of the two laws (PID about 50 % worse, the fuzzy
//! controller's torque about 29 % higher) is printed, not asserted: that is the report's.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use exo_sim::arm::control::{ExtendedFuzzyGains, PidGains};
use exo_sim::arm::experiment::{ExoLaw, Trial, run_trial};
use exo_sim::arm::{ArmSettings, Condition, FIG_11_DURATION, FLEXION, TABLE_8};

fn trial(condition: Condition, law: ExoLaw) -> Trial {
    run_trial(condition, law, ArmSettings::default(), FIG_11_DURATION, 10.0, 10).unwrap()
}

#[test]
fn condition_2_tracks_worst_and_the_assistance_restores_full_strength_with_either_law() {
    let alone = trial(Condition::Weakened, ExoLaw::None);
    eprintln!(
        "the weakened human alone: RMSE {:.3} deg, MAE (max) {:.3} deg, hold {:.2} N m",
        alone.rmse_deg, alone.mae_deg, alone.hold_human_torque
    );
    let limits = TABLE_8[FLEXION];
    for law in [ExoLaw::Pid(PidGains::FLEXION), ExoLaw::ExtendedFuzzy(ExtendedFuzzyGains::FLEXION)] {
        let [c1, c2, c3] = Condition::ALL.map(|c| trial(c, law));
        for (k, t) in [&c1, &c2, &c3].into_iter().enumerate() {
            eprintln!(
                "{} condition {}: RMSE {:.3} deg, MAE (max) {:.3} deg, hold: human {:.2} N m, exoskeleton {:.2} N m",
                law.name(),
                k + 1,
                t.rmse_deg,
                t.mae_deg,
                t.hold_human_torque,
                t.hold_exo_torque
            );
            assert!(t.exo_torque.iter().all(|x| (-limits.lower..=limits.upper).contains(x)), "{}", law.name());
        }
        // The paper's ordering (Sec. 3, Table 12) from this model's own trials: condition 2
        // tracks worst. Here the assistive torque gives back exactly the share the weakened
        // human lost, so condition 3 is condition 1 again (within 1 %), where the paper has it
        // a little better than condition 1: the report says why.
        assert!(c2.rmse_deg > c1.rmse_deg && c2.rmse_deg > c3.rmse_deg, "{}: {c1:?} {c2:?} {c3:?}", law.name());
        assert!(c2.mae_deg > c1.mae_deg && c2.mae_deg > c3.mae_deg, "{}", law.name());
        assert!((c3.rmse_deg - c1.rmse_deg).abs() <= 0.01 * c1.rmse_deg, "{}", law.name());
        // Sec. 2.5's flow: the exoskeleton's own torque is the assistive block, none in
        // conditions 1-2 and Table 9's 30 % of the hold in condition 3.
        assert!(c3.hold_human_torque < c2.hold_human_torque, "{}", law.name());
        assert!(c1.exo_torque.iter().chain(&c2.exo_torque).all(|t| *t == 0.0), "{}", law.name());
        let share = c3.hold_exo_torque / (c3.hold_exo_torque + c3.hold_human_torque);
        assert!((share - 0.3).abs() < 0.01, "{}: the exoskeleton's share of the hold {share}", law.name());
        assert!(c2.rmse_deg < alone.rmse_deg, "{}: the exoskeleton's law helps even unassisted", law.name());
    }
}

#[test]
fn a_trial_is_deterministic_and_bad_durations_are_refused() {
    let law = ExoLaw::ExtendedFuzzy(ExtendedFuzzyGains::FLEXION);
    let a = run_trial(Condition::WeakenedAssisted, law, ArmSettings::default(), 3.0, 2.0, 1).unwrap();
    let b = run_trial(Condition::WeakenedAssisted, law, ArmSettings::default(), 3.0, 2.0, 1).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.time.len(), 3000);
    for bad in [0.0, -1.0, f64::NAN, 1e9] {
        assert!(run_trial(Condition::WeakenedAssisted, law, ArmSettings::default(), bad, 2.0, 1).is_err(), "{bad}");
    }
}

#[test]
fn in_the_fatigue_condition_the_assisted_human_tires_slower_and_the_exoskeleton_takes_the_growing_deficit() {
    use exo_sim::arm::FlexionTrajectory;
    use exo_sim::arm::experiment::{FatigueCondition, run_fatigue_trial};
    let trajectory = FlexionTrajectory { repetitions: 4, ..FlexionTrajectory::default() };
    let settings = ArmSettings { trajectory, ..ArmSettings::default() };
    let fatigue = FatigueCondition::shoulder().unwrap();
    let run = |law, assist| run_fatigue_trial(law, assist, settings, fatigue, 100).unwrap();
    let alone = run(ExoLaw::None, false);
    let deficit = run(ExoLaw::None, true);
    assert_eq!(alone.cycles.len(), 4);
    assert_eq!(alone.trial.time.len(), 4 * 40 * 10, "4 cycles of 40 s at 10 Hz");
    for (k, (a, d)) in alone.cycles.iter().zip(&deficit.cycles).enumerate() {
        eprintln!("cycle {}: alone {a:?}\n         deficit {d:?}", k + 1);
    }
    for w in alone.cycles.windows(2) {
        // Unassisted: fatigue accumulates over the cycles, strength falls, tracking worsens.
        assert!(w[1].v_end_of_hold > w[0].v_end_of_hold && w[1].strength_end_of_hold < w[0].strength_end_of_hold);
        assert!(w[1].rmse_deg > w[0].rmse_deg);
    }
    for (w, (a, d)) in deficit.cycles.windows(2).zip(alone.cycles.iter().zip(&deficit.cycles).skip(1)) {
        // Assisting the deficit: the exoskeleton's share grows with fatigue, the human holds
        // less and tires less, and the tracking stays that of the fresh human.
        assert!(w[1].hold_exo_torque > w[0].hold_exo_torque && w[1].hold_human_torque < w[0].hold_human_torque);
        assert!(d.v_end_of_hold < a.v_end_of_hold && d.rmse_deg < a.rmse_deg);
        assert!((w[1].rmse_deg - w[0].rmse_deg).abs() < 1e-3 * w[0].rmse_deg);
    }
    assert!((0.9..1.0).contains(&alone.cycles[3].strength_end_of_hold), "{:?}", alone.cycles[3]);
    // With a law too: its command goes through the tiring shoulder (Sec. 2.5), the assistive
    // block takes the growing deficit, and the tracking is the law's every cycle.
    for law in [ExoLaw::Pid(PidGains::FLEXION), ExoLaw::ExtendedFuzzy(ExtendedFuzzyGains::FLEXION)] {
        let t = run(law, true);
        eprintln!("{}: first {:?}\n   last {:?}", law.name(), t.cycles[0], t.cycles[3]);
        for (w, a) in t.cycles.windows(2).zip(alone.cycles.iter().skip(1)) {
            assert!(w[1].hold_exo_torque > w[0].hold_exo_torque, "{}", law.name());
            assert!(w[1].v_end_of_hold > w[0].v_end_of_hold && w[1].v_end_of_hold < a.v_end_of_hold, "{}", law.name());
            // (PID's first cycle starts its integral from zero.)
            assert!((w[1].rmse_deg - w[0].rmse_deg).abs() < 0.1 * w[0].rmse_deg, "{}", law.name());
            assert!(w[1].rmse_deg < a.rmse_deg, "{}", law.name());
        }
    }
    let bad = FatigueCondition { strength_loss: 1.0, ..fatigue };
    assert!(run_fatigue_trial(ExoLaw::None, true, settings, bad, 1).unwrap_err().to_string().contains("strength_loss"));
}
