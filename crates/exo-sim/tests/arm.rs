//! The arm and exoskeleton of Ali & Tokhi as a simulated system: the generated model against the
//! DH chain and a hand-computed gravity torque, determinism, energy, the human's tracking of the
//! Fig. 11 trajectory under Table 9's conditions, Table 8's limits, and allocation-free stepping.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::f64::consts::FRAC_PI_2;

use exo_core::dynamics::DynamicsData;
use exo_core::kinematics::KinematicsData;
use exo_sim::arm::{
    ArmError, ArmSettings, ArmSim, ArmState, Condition, DT, DeLevaArmSegment, FIG_11_DURATION, FLEXION,
    HumanController, HumanInput, HumanSettings, StepStatus, TABLE_8,
};
use nalgebra::Vector3;

#[global_allocator]
static ALLOCATOR: exo_testkit::CountingAllocator = exo_testkit::CountingAllocator;

const STEPS_20S: usize = (FIG_11_DURATION / DT) as usize;

/// Runs `steps` with no exoskeleton torque, returning every state.
fn run(settings: ArmSettings, steps: usize) -> Vec<ArmState> {
    let mut sim = ArmSim::new(settings).unwrap();
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let s = *sim.step([0.0; 4]);
        assert_eq!(s.status, StepStatus::Advanced);
        out.push(s);
    }
    out
}

/// RMSE (eq 8) and maximum absolute error of the shoulder flexion, deg.
fn flexion_errors(states: &[ArmState]) -> (f64, f64) {
    let sq: f64 = states.iter().map(|s| s.flexion_error().powi(2)).sum();
    let max = states.iter().map(|s| s.flexion_error().abs()).fold(0.0, f64::max);
    ((sq / states.len() as f64).sqrt().to_degrees(), max.to_degrees())
}

/// No human, no damping.
fn passive(q: [f64; 4], damping: [f64; 4]) -> ArmSettings {
    let human = HumanSettings { strength: [0.0; 4], ..HumanSettings::default() };
    ArmSettings { human, damping, initial_q: q, ..ArmSettings::default() }
}

#[test]
fn the_urdf_is_the_dh_chain() {
    let sim = ArmSim::new(ArmSettings::default()).unwrap();
    let (model, chain) = (sim.model(), sim.arm().chain());
    let names: Vec<&str> = model.joint_names().collect();
    assert_eq!(names, exo_sim::arm::JOINT_NAMES);
    let wrist = model.frame_id("wrist").unwrap();
    let mut data = KinematicsData::new(model);
    for k in 0..50 {
        let t = k as f64 * 0.37;
        let q = [1.1 * t.sin(), 0.9 * (1.3 * t).cos(), 1.5 * (0.7 * t).sin(), 1.2 + (2.1 * t).sin()];
        model.forward_kinematics(&mut data, &q).unwrap();
        let urdf = model.frame_placement(&data, wrist);
        let dh = chain.end_frame(&q).unwrap();
        assert!((urdf.translation.vector - dh.translation.vector).norm() < 1e-12, "q = {q:?}");
        assert!(urdf.rotation.angle_to(&dh.rotation) < 1e-9, "q = {q:?}");
    }
    // The hanging arm: the wrist straight down x_0.
    model.forward_kinematics(&mut data, &[0.0; 4]).unwrap();
    let p = model.frame_placement(&data, wrist).translation.vector;
    let reach = sim.arm().upper_arm() + sim.arm().forearm();
    assert!((p - Vector3::new(reach, 0.0, 0.0)).norm() < 1e-12, "{p}");
}

#[test]
fn masses_and_the_holding_torque_follow_de_leva_and_the_bars() {
    let sim = ArmSim::new(ArmSettings::default()).unwrap();
    let arm = sim.arm();
    let body = ArmSettings::default().body;
    let fractions = DeLevaArmSegment::UPPER_ARM.mass_fraction
        + DeLevaArmSegment::FOREARM.mass_fraction
        + DeLevaArmSegment::HAND.mass_fraction;
    assert!((arm.human_mass() - fractions * body.mass_kg).abs() < 1e-12);
    assert!((sim.model().moving_mass() - arm.human_mass() - arm.exo_mass()).abs() < 1e-12);
    let lambda = body.height_m / 1.741;
    let (ua, la, hand) = (0.2817 * lambda, 0.2689 * lambda, 0.0862 * lambda);
    assert!((arm.upper_arm() - ua).abs() < 1e-15 && (arm.forearm() - la).abs() < 1e-15);
    // Aluminium bars of 40 x 10 mm.
    let bar = |l: f64| 2700.0 * l * 0.04 * 0.01;
    // The straight arm held horizontal (90 deg of flexion): each mass times its distance from
    // the shoulder; the shoulder brackets do not move with flexion.
    let m = |f: f64| f * body.mass_kg;
    let lever = m(0.0271) * 0.5772 * ua
        + bar(ua) * 0.5 * ua
        + m(0.0162) * (ua + 0.4574 * la)
        + m(0.0061) * (ua + la + 0.79 * hand)
        + bar(la) * (ua + 0.5 * la);
    let mut data = DynamicsData::new(sim.model());
    let mut tau = [0.0; 4];
    let g = Vector3::new(9.81, 0.0, 0.0);
    sim.model().inverse_dynamics(&mut data, &[0.0, 0.0, FRAC_PI_2, 0.0], &[0.0; 4], &[0.0; 4], &g, &mut tau).unwrap();
    println!("holding torque at 90 deg flexion: {tau:?} N m; expected flexion {} N m", 9.81 * lever);
    // Positive: the torque that holds the raised arm is a flexion torque.
    assert!((tau[FLEXION] - 9.81 * lever).abs() < 1e-9, "{} vs {}", tau[FLEXION], 9.81 * lever);
    // The elbow holds the forearm, hand and forearm bar.
    let elbow = m(0.0162) * 0.4574 * la + m(0.0061) * (la + 0.79 * hand) + bar(la) * 0.5 * la;
    assert!((tau[3] - 9.81 * elbow).abs() < 1e-9, "{} vs {}", tau[3], 9.81 * elbow);
}

#[test]
fn same_settings_give_bit_identical_runs() {
    let settings = ArmSettings { initial_q: [0.1, -0.2, 0.3, 0.4], ..ArmSettings::for_condition(Condition::Weakened) };
    let mut a = ArmSim::new(settings).unwrap();
    let mut b = ArmSim::new(settings).unwrap();
    for k in 0..STEPS_20S {
        let exo = [0.0, 0.0, 3.0 * (k as f64 * 1e-3).sin(), 0.0];
        let (sa, sb) = (*a.step(exo), *b.step(exo));
        let bits = |s: &ArmState| {
            let mut v = vec![s.time.to_bits()];
            for x in [s.q, s.v, s.q_desired, s.human_torque] {
                v.extend(x.map(f64::to_bits));
            }
            v
        };
        assert_eq!(bits(&sa), bits(&sb), "step {k}");
    }
    assert_eq!(a.state().time, FIG_11_DURATION);
}

#[test]
fn without_torques_or_damping_energy_is_conserved() {
    let mut sim = ArmSim::new(passive([0.3, -0.4, 1.0, 0.8], [0.0; 4])).unwrap();
    let e0 = sim.mechanical_energy().unwrap();
    let mut worst: f64 = 0.0;
    let mut moved: f64 = 0.0;
    for _ in 0..1000 {
        let s = *sim.step([0.0; 4]);
        assert_eq!(s.human_torque, [0.0; 4]);
        moved = moved.max(s.v.iter().map(|v| v.abs()).fold(0.0, f64::max));
        worst = worst.max((sim.mechanical_energy().unwrap() - e0).abs());
    }
    println!("energy {e0:.6} J, worst drift over 1 s {worst:.3e} J, peak rate {moved:.2} rad/s");
    // The arm swings (several rad/s) and RK4 at 1 kHz keeps the energy to well under a uJ.
    assert!(moved > 1.0, "{moved}");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn with_damping_energy_decreases() {
    let mut sim = ArmSim::new(passive([0.3, -0.4, 1.0, 0.8], [0.5, 0.5, 0.5, 0.3])).unwrap();
    let e0 = sim.mechanical_energy().unwrap();
    let mut previous = e0;
    for k in 0..1000 {
        sim.step([0.0; 4]);
        let e = sim.mechanical_energy().unwrap();
        // Dissipation only: never up by more than the integrator's own error.
        assert!(e <= previous + 1e-9, "step {k}: {e} after {previous}");
        previous = e;
    }
    println!("damped: energy {e0:.4} J -> {previous:.4} J over 1 s");
    assert!(e0 - previous > 0.01, "{e0} -> {previous}");
}

#[test]
fn the_human_tracks_fig_11_and_a_weaker_one_tracks_worse() {
    let started = std::time::Instant::now();
    let full = run(ArmSettings::for_condition(Condition::FullStrength), STEPS_20S);
    println!("20 simulated seconds in {:.1} ms of wall time", started.elapsed().as_secs_f64() * 1e3);
    let weak = run(ArmSettings::for_condition(Condition::Weakened), STEPS_20S);
    let (rmse_full, max_full) = flexion_errors(&full);
    let (rmse_weak, max_weak) = flexion_errors(&weak);
    let end = |s: &[ArmState]| s.last().unwrap().flexion_error().to_degrees();
    println!("100 %: RMSE {rmse_full:.4} deg, MAE {max_full:.4} deg, error at 20 s {:.4} deg", end(&full));
    println!(" 70 %: RMSE {rmse_weak:.4} deg, MAE {max_weak:.4} deg, error at 20 s {:.4} deg", end(&weak));
    assert!(rmse_full < 1.5 && max_full < 2.5, "{rmse_full} {max_full}");
    // The arm reaches and holds the 90 deg hold, sagging under gravity (negative error).
    let last = full.last().unwrap();
    assert!((last.q[FLEXION].to_degrees() - 90.0).abs() < 2.0, "{}", last.q[FLEXION].to_degrees());
    assert!(last.flexion_error() < 0.0 && last.v[FLEXION].abs() < 1e-3);
    // The other joints stay near their hold.
    for s in &full {
        for j in [0, 1, 3] {
            assert!(s.q[j].abs() < 2f64.to_radians(), "joint {j} at t = {}: {}", s.time, s.q[j]);
        }
    }
    // 70 % of the torque for the same error: a larger error.
    assert!(rmse_weak > 1.2 * rmse_full, "{rmse_weak} vs {rmse_full}");
    assert!(max_weak > max_full);
}

#[test]
fn human_torques_stay_within_table_8_and_reach_it() {
    let mut reached = [false; 2];
    for (k, condition) in Condition::ALL.into_iter().enumerate() {
        // Also start 60 deg ahead of the trajectory, so that the flexion saturates.
        for offset in [0.0, 60f64.to_radians()] {
            let mut settings = ArmSettings::for_condition(condition);
            settings.initial_q[FLEXION] = offset;
            let strength = settings.human.strength;
            let states = run(settings, 3000);
            for s in &states {
                for j in 0..4 {
                    let (lo, hi) = (TABLE_8[j].lower * strength[j], TABLE_8[j].upper * strength[j]);
                    let t = s.human_torque[j];
                    assert!(
                        (-lo..=hi).contains(&t),
                        "{condition:?} joint {j} at {}: {t} outside [-{lo}, {hi}]",
                        s.time
                    );
                }
            }
            let min = states.iter().map(|s| s.human_torque[FLEXION]).fold(f64::INFINITY, f64::min);
            if offset > 0.0 && k < 2 {
                // Ahead of the trajectory the human pulls back (extension) at full capacity.
                assert_eq!(min, -TABLE_8[FLEXION].lower * strength[FLEXION], "{condition:?}");
                reached[k] = true;
            }
        }
    }
    assert_eq!(reached, [true; 2]);
}

#[test]
fn the_human_law_saturates_and_scales_with_strength() {
    for strength in [1.0, 0.7] {
        let settings = HumanSettings { strength: [strength; 4], ..HumanSettings::default() };
        let mut human = HumanController::new(settings).unwrap();
        // Far below the target: full positive torque, capped by Table 8 (or by the fuzzy full
        // scale where that is lower).
        let input = HumanInput { q: [0.0; 4], q_desired: [1.0; 4] };
        let tau = human.step(&input, DT).unwrap();
        for j in 0..4 {
            let g = settings.gains[j];
            let full_scale = g.torque_scale * 0.8333;
            let expected = strength * TABLE_8[j].upper.min(full_scale);
            assert!((tau[j] - expected).abs() < 1e-2 * expected, "joint {j}: {} vs {expected}", tau[j]);
        }
        // On target, still: nothing.
        human.reset();
        let still = human.step(&HumanInput { q: [0.2; 4], q_desired: [0.2; 4] }, DT).unwrap();
        // (Zero up to the centroid's rounding.)
        assert!(still.iter().all(|t| t.abs() < 1e-12), "{still:?}");
    }
}

#[test]
fn bad_settings_and_torques_are_refused() {
    let bad = ArmSettings { damping: [0.5, f64::NAN, 0.5, 0.5], ..ArmSettings::default() };
    assert!(matches!(ArmSim::new(bad), Err(ArmError::InvalidSetting { name: "damping[1]", .. })));
    let mut human = HumanSettings::default();
    human.strength[2] = 1.3;
    let bad = ArmSettings { human, ..ArmSettings::default() };
    assert!(matches!(ArmSim::new(bad), Err(ArmError::InvalidSetting { name: "human.strength[2]", .. })));
    let mut sim = ArmSim::new(ArmSettings::default()).unwrap();
    sim.step([0.0; 4]);
    let before = *sim.state();
    let s = *sim.step([0.0, f64::INFINITY, 0.0, 0.0]);
    assert_eq!(s.status, StepStatus::RejectedExoTorque { joint: 1, value: f64::INFINITY });
    assert_eq!((s.time, s.q, s.v), (before.time, before.q, before.v));
    assert_eq!(sim.step([0.0; 4]).status, StepStatus::Advanced);
}

#[test]
fn exoskeleton_torque_moves_the_arm() {
    // The caller's torque enters the plant: a flexion torque on the weakened human makes the
    // hold error smaller.
    let mut plain = ArmSim::new(ArmSettings::for_condition(Condition::Weakened)).unwrap();
    let mut helped = ArmSim::new(ArmSettings::for_condition(Condition::Weakened)).unwrap();
    for _ in 0..15_000 {
        plain.step([0.0; 4]);
        helped.step([0.0, 0.0, 4.0, 0.0]);
    }
    assert!(helped.state().flexion_error().abs() < plain.state().flexion_error().abs());
    assert_eq!(helped.state().exo_torque, [0.0, 0.0, 4.0, 0.0]);
}

#[test]
fn stepping_allocates_nothing() {
    let mut sim = ArmSim::new(ArmSettings::for_condition(Condition::WeakenedAssisted)).unwrap();
    let mut sum = 0.0;
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..STEPS_20S {
            let s = sim.step([0.0, 0.0, 2.0 * (k as f64 * 1e-3).cos(), 0.0]);
            sum += s.q[FLEXION];
            if k % 100 == 0 {
                sum += sim.mechanical_energy().unwrap();
                // The refused path allocates nothing either.
                let _ = sim.step([f64::NAN; 4]);
            }
        }
    });
    assert!(sum.is_finite());
    assert_eq!(allocations, 0, "{allocations} allocations in 20 simulated seconds");
}
