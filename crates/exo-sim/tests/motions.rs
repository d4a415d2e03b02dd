//! Every motion of the paper runs, for every preset subject, and its ground reactions are in
//! quasi-static equilibrium: the oracle is an independent moment balance about the knee in the
//! world frame (segment weights and ground forces from forward kinematics), not eq 3's code.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_core::imu::STANDARD_GRAVITY;
use exo_core::kinematics::KinematicsData;
use exo_sim::{MotionKind, MotionPlan, Preset, Simulator};
use nalgebra::{UnitQuaternion, Vector3};

const ALL: [MotionKind; 8] = [
    MotionKind::M1StandToSquat,
    MotionKind::M2LiftSide,
    MotionKind::M3LiftFront,
    MotionKind::M4Stairs,
    MotionKind::StaticSquat,
    MotionKind::PeriodicSquat,
    MotionKind::StairStepping,
    MotionKind::Stand,
];

/// Knee extension moment from a world-frame moment balance of everything below the knee.
fn knee_moment_by_hand(sim: &Simulator) -> f64 {
    let model = sim.model();
    let truth = sim.truth();
    let mut data = KinematicsData::new(model);
    model.forward_kinematics(&mut data, &truth.body.q).unwrap();
    let base_in_world: UnitQuaternion<f64> = truth.body.link_orientations[0];
    let to_world = |p: Vector3<f64>| base_in_world * p;
    let knee = model.joint_index("knee_sagittal").unwrap();
    let knee_at = to_world(data.joint_placement(knee).translation.vector);
    let mut moment = Vector3::zeros();
    for (i, joint) in model.joints().iter().enumerate() {
        if !model.supports(knee, i) {
            continue;
        }
        let com = to_world(data.joint_placement(i).transform_point(&joint.body.com.into()).coords);
        moment += (com - knee_at).cross(&Vector3::new(0.0, 0.0, -joint.body.mass * STANDARD_GRAVITY));
    }
    for (frame, w) in [("ft_front", truth.body.wrench_front), ("ft_rear", truth.body.wrench_rear)] {
        let id = model.frame_id(frame).unwrap();
        let placement = model.frame_placement(&data, id);
        let rot = base_in_world * placement.rotation;
        let at = to_world(placement.translation.vector);
        let f = rot * w.fixed_rows::<3>(0).into_owned();
        let tau = rot * w.fixed_rows::<3>(3).into_owned();
        moment += (at - knee_at).cross(&f) + tau;
    }
    // The joint holds the shank against the external moment M: tau_joint = -M . axis. The
    // template's knee axis is -y (positive q extends), so the extension moment is M . (-axis).
    let axis = model.joints()[knee].axis.into_inner();
    assert!(axis.y < -0.9);
    let axis_world = base_in_world * (data.joint_placement(knee).rotation * axis);
    -moment.dot(&axis_world)
}

#[test]
fn every_motion_runs_for_every_subject() {
    // S1 through every motion to its end; S2 and S3 through the first 12 s of each (debug
    // builds run these tests too).
    for preset in [Preset::S1, Preset::S2, Preset::S3] {
        for (k, motion) in ALL.into_iter().enumerate() {
            let mut sim = common::sim(preset, motion, 10 + k as u64);
            let full = preset == Preset::S1;
            let end = if sim.plan().is_held() { 30.0 } else if full { sim.plan().duration() + 0.5 } else { 12.0 };
            let (mut max_tau, mut max_a, mut steps) = (f64::MIN, 0.0_f64, 0);
            while sim.truth().time < end {
                let t = *sim.step().unwrap();
                assert!(t.activation.is_finite() && (0.0..=1.0).contains(&t.activation));
                assert!(t.emg_uv.is_finite() && t.knee.tau_kf.is_finite());
                max_tau = max_tau.max(t.knee.tau_kf);
                max_a = max_a.max(t.activation);
                steps += 1;
            }
            assert!(steps > 5000, "{preset:?} {motion:?}");
            if !full && !sim.plan().is_held() {
                continue;
            }
            if motion != MotionKind::Stand {
                assert!(max_tau > 30.0, "{preset:?} {motion:?}: max knee torque {max_tau}");
                assert!(max_a > 0.1, "{preset:?} {motion:?}: max activation {max_a}");
            }
            if motion == MotionKind::StaticSquat {
                assert!(!sim.finished());
                sim.request_stop();
                sim.run_until(end + 5.0).unwrap();
                assert!(sim.finished() && sim.truth().posture.knee_flexion < 0.1);
            } else {
                assert!(sim.finished(), "{preset:?} {motion:?}");
            }
        }
    }
}

#[test]
fn training_motions_repeat_ten_times() {
    // Squats and lifts: count crossings of 60 degrees of knee flexion. Stairs: count the
    // moments the leg takes the whole weight with the knee bent (stepping down), once per step.
    for motion in MotionKind::TRAINING {
        let mut plan = MotionPlan::new(motion, 4);
        let (mut on, mut reps, mut t) = (false, 0, 0.0);
        while t < plan.duration() {
            t += 1e-3;
            let p = plan.sample(t).posture;
            let now = if motion == MotionKind::M4Stairs {
                p.support > 0.95 && p.knee_flexion > 15f64.to_radians()
            } else {
                p.knee_flexion > 60f64.to_radians()
            };
            if now && !on {
                reps += 1;
            }
            on = now;
        }
        assert_eq!(reps, 10, "{motion:?}");
    }
}

/// Spans of exactly constant posture: (start, length, posture).
fn holds(motion: MotionKind) -> Vec<(f64, f64, exo_sim::Posture)> {
    let mut plan = MotionPlan::new(motion, 2);
    let mut out = Vec::new();
    let mut current: Option<(f64, exo_sim::Posture)> = None;
    let mut k = 0_u32;
    while f64::from(k) * DT_S <= plan.duration() {
        k += 1;
        let time = f64::from(k) * DT_S;
        let posture = plan.sample(time).posture;
        match current {
            Some((_, p)) if p == posture => {}
            Some((start, p)) => {
                out.push((start, time - DT_S - start, p));
                current = Some((time, posture));
            }
            None => current = Some((time, posture)),
        }
    }
    if let Some((start, p)) = current {
        out.push((start, plan.duration() - start, p));
    }
    out
}

const DT_S: f64 = 1e-3;

#[test]
fn periodic_experiments_have_eight_cycles_with_their_holds() {
    for (motion, hold, rest) in [(MotionKind::PeriodicSquat, 3.0, 3.0), (MotionKind::StairStepping, 3.0, 2.0)] {
        let spans = holds(motion);
        let loaded: Vec<f64> =
            spans.iter().filter(|(_, len, p)| *len > 0.5 && p.knee_flexion > 0.5 && p.support > 0.4).map(|s| s.1).collect();
        let standing: Vec<f64> =
            spans.iter().filter(|(t, len, p)| *t > 3.0 && *len > 1.0 && p.knee_flexion < 0.2).map(|s| s.1).collect();
        assert_eq!(loaded.len(), 8, "{motion:?}: {loaded:?}");
        assert!(loaded.iter().all(|h| (h - hold).abs() < 0.002), "{motion:?}: {loaded:?}");
        assert!(standing.len() >= 7 && standing.iter().all(|r| (r - rest).abs() < 0.002), "{motion:?}: {standing:?}");
    }
}

#[test]
fn ground_reactions_are_in_quasi_static_equilibrium() {
    for motion in [MotionKind::M1StandToSquat, MotionKind::M2LiftSide, MotionKind::M3LiftFront, MotionKind::M4Stairs] {
        let mut config = common::config(Preset::S1, motion, 3);
        config.device_worn = motion == MotionKind::M3LiftFront;
        let worn = config.device_worn;
        let mut sim = Simulator::new(config).unwrap();
        let body_mass = 90.0 + if worn { 1.1 } else { 0.0 };
        let (mut checked, mut sample) = (0, 0);
        // The first 25 s (several repetitions), every other sensor sample.
        while sim.truth().time < 25.0 {
            let t = *sim.step().unwrap();
            if !t.sensors_sampled {
                continue;
            }
            sample += 1;
            if sample % 2 == 1 {
                continue;
            }
            let p = t.posture;
            // The two sensors together carry the share of body and load, vertically.
            let base = t.body.link_orientations[0];
            let model = sim.model();
            let mut data = KinematicsData::new(model);
            model.forward_kinematics(&mut data, &t.body.q).unwrap();
            let mut force = Vector3::zeros();
            for (frame, w) in [("ft_front", t.body.wrench_front), ("ft_rear", t.body.wrench_rear)] {
                let rot = base * model.frame_placement(&data, model.frame_id(frame).unwrap()).rotation;
                force += rot * w.fixed_rows::<3>(0).into_owned();
            }
            let weight = p.support * (body_mass + p.load_kg) * STANDARD_GRAVITY;
            assert!((force - Vector3::new(0.0, 0.0, weight)).norm() < 1e-9 * (1.0 + weight), "{force:?} vs {weight}");
            // Eq 3's knee torque equals the moment balance by hand (extension positive: the
            // muscles hold the shank against the external moment about +y, flexion).
            let by_hand = knee_moment_by_hand(&sim);
            assert!(
                (t.body.knee.tau_kf - by_hand).abs() < 1e-9 * (1.0 + by_hand.abs()),
                "{motion:?} t {}: eq 3 {} vs balance {by_hand}",
                t.time,
                t.body.knee.tau_kf
            );
            checked += 1;
        }
        assert!(checked > 2000, "{checked}");
    }
}

#[test]
fn the_device_mass_is_on_the_leg_only_when_worn() {
    let mut c = common::config(Preset::S3, MotionKind::Stand, 1);
    let without = Simulator::new(c.clone()).unwrap().model().moving_mass();
    c.device_worn = true;
    let with = Simulator::new(c).unwrap().model().moving_mass();
    assert!((with - without - 1.1).abs() < 1e-12, "{with} - {without}");
}
