//! The exoskeleton's controllers of Ali & Tokhi in the loop with the simulated arm: each trial
//! of the Fig. 11 raise-and-hold under Table 9's conditions, with the paper's measures (eqs
//! 8-10). What is checked is what the simulation itself says, with its tolerances: the
//! exoskeleton in condition 3 brings the weakened human's tracking back (both laws track better
//! than the weakened human alone), its torque stays within Table 8's range, and a trial is
//! deterministic. The paper's own orderings (condition 3 best of the three; PID about 50 %
//! worse than the fuzzy controller) are printed beside ours, not asserted: that comparison is
//! the experiment's report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use exo_sim::arm::control::{ExtendedFuzzyGains, PidGains};
use exo_sim::arm::experiment::{ExoLaw, Trial, run_trial};
use exo_sim::arm::{ArmSettings, Condition, FIG_11_DURATION, FLEXION, TABLE_8};

fn trial(condition: Condition, law: ExoLaw) -> Trial {
    run_trial(condition, law, ArmSettings::default(), FIG_11_DURATION, 10.0, 10).unwrap()
}

#[test]
fn in_condition_3_either_law_tracks_better_than_the_weakened_human_alone() {
    let full = trial(Condition::FullStrength, ExoLaw::None);
    let weak = trial(Condition::Weakened, ExoLaw::None);
    let pid = trial(Condition::WeakenedAssisted, ExoLaw::Pid(PidGains::FLEXION));
    let fuzzy = trial(Condition::WeakenedAssisted, ExoLaw::ExtendedFuzzy(ExtendedFuzzyGains::FLEXION));
    for (name, t) in [("1 (100 %)", &full), ("2 (70 %)", &weak), ("3 PID", &pid), ("3 extended fuzzy", &fuzzy)] {
        eprintln!(
            "condition {name}: RMSE {:.3} deg, MAE {:.3} deg, hold: human {:.2} N m, exoskeleton {:.2} N m",
            t.rmse_deg, t.mae_deg, t.hold_human_torque, t.hold_exo_torque
        );
    }
    assert!(weak.rmse_deg > full.rmse_deg, "the weakened human tracks worse");
    for (name, assisted) in [("PID", &pid), ("extended fuzzy", &fuzzy)] {
        assert!(assisted.rmse_deg < weak.rmse_deg, "{name}: {} vs {}", assisted.rmse_deg, weak.rmse_deg);
        assert!(assisted.mae_deg < weak.mae_deg, "{name}");
        // The exoskeleton carries part of the hold: the human needs less than unassisted.
        assert!(assisted.hold_exo_torque > 0.5, "{name}: {}", assisted.hold_exo_torque);
        assert!(assisted.hold_human_torque < weak.hold_human_torque, "{name}");
        let limits = TABLE_8[FLEXION];
        assert!(assisted.exo_torque.iter().all(|t| (-limits.lower..=limits.upper).contains(t)), "{name}");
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
