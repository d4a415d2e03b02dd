//! The hidden physiology: a literature-shaped quadriceps moment arm, a nonlinear map from knee
//! torque and angle to activation that differs between subjects, and true fatigue by eq 8
//! (oracle: eq 8's closed form, eq 9, under the constant activation of a held squat).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_sim::{ActivationMap, MotionKind, Physiology, Preset, Simulator};

fn map(p: Preset) -> ActivationMap {
    ActivationMap::new(Physiology::preset(p), p.body().height_m / 1.75)
}

#[test]
fn moment_arm_peaks_between_20_and_60_degrees() {
    for p in [Preset::S1, Preset::S2, Preset::S3] {
        let m = map(p);
        let (peak_deg, peak) = (0..=120)
            .map(|d| (d as f64, m.moment_arm((d as f64).to_radians())))
            .fold((0.0, 0.0), |best, x| if x.1 > best.1 { x } else { best });
        assert!((20.0..=60.0).contains(&peak_deg), "{p:?}: {peak_deg}");
        assert!((0.035..0.06).contains(&peak), "{p:?}: {peak}");
        assert!(m.moment_arm(0.0) < peak && m.moment_arm(120f64.to_radians()) < peak);
    }
}

#[test]
fn activation_is_nonlinear_and_subject_specific() {
    let theta = 80f64.to_radians();
    for p in [Preset::S1, Preset::S2, Preset::S3] {
        let m = map(p);
        let a0 = m.activation(0.0, theta, 0.0, 0.0);
        let a1 = m.activation(40.0, theta, 0.0, 0.0) - a0;
        let a2 = m.activation(80.0, theta, 0.0, 0.0) - a0;
        // Convex: doubling the torque more than doubles the activation above baseline.
        assert!(a2 > 2.05 * a1, "{p:?}: {a1} {a2}");
        // The same torque needs different activation at different angles.
        assert!((m.activation(60.0, 20f64.to_radians(), 0.0, 0.0) - m.activation(60.0, theta, 0.0, 0.0)).abs() > 0.03);
        // Concentric (extending, negative flexion rate) costs more than eccentric.
        assert!(m.activation(60.0, theta, -1.0, 0.0) > m.activation(60.0, theta, 1.0, 0.0));
    }
    let at = |p| map(p).activation(70.0, 70f64.to_radians(), 0.0, 0.0);
    let (s1, s2, s3) = (at(Preset::S1), at(Preset::S2), at(Preset::S3));
    assert!((s1 - s2).abs() > 0.03 && (s2 - s3).abs() > 0.03 && (s1 - s3).abs() > 0.02, "{s1} {s2} {s3}");
    // The paper's model: fatigue does not change the activation a torque needs, by default.
    let m = map(Preset::S1);
    assert_eq!(m.activation(60.0, theta, 0.0, 0.0), m.activation(60.0, theta, 0.0, 0.9));
    let mut tiring = Physiology::preset(Preset::S1);
    tiring.fatigue_capacity_loss = 0.3;
    let m = ActivationMap::new(tiring, 1.08);
    assert!(m.activation(60.0, theta, 0.0, 0.9) > m.activation(60.0, theta, 0.0, 0.0));
}

#[test]
fn true_fatigue_follows_eq_8() {
    let mut c = common::config(Preset::S2, MotionKind::StaticSquat, 1);
    c.subject.physiology.activation_fluctuation_cv = 0.0;
    let mut sim = Simulator::new(c).unwrap();
    sim.run_until(6.0).unwrap();
    let (v0, a) = (sim.truth().fatigue, sim.truth().activation);
    assert!(a > 0.1, "{a}");
    sim.run_until(36.0).unwrap();
    // Held squat, constant activation: V(t) = 1 - (1 - V0) exp(-a t / C_F) (eqs 8-9).
    let c_f = Physiology::preset(Preset::S2).c_f;
    let expected = 1.0 - (1.0 - v0) * (-a * 30.0 / c_f).exp();
    assert!((sim.truth().fatigue - expected).abs() < 1e-6, "{} vs {expected}", sim.truth().fatigue);
    // Standing up: recovery, V decays with R / C_F (activation below M_th).
    sim.request_stop();
    // Past the end of the motion the subject keeps standing: step on by hand.
    let step_to = |t: f64, sim: &mut Simulator| {
        while sim.truth().time < t - 1e-9 {
            sim.step().unwrap();
        }
    };
    step_to(40.0, &mut sim);
    let v1 = sim.truth().fatigue;
    assert!(sim.truth().activation < Physiology::preset(Preset::S2).m_th);
    step_to(50.0, &mut sim);
    let r = Physiology::preset(Preset::S2).recovery_rate;
    let expected = v1 * (-r * 10.0 / c_f).exp();
    assert!((sim.truth().fatigue - expected).abs() < 1e-6, "{} vs {expected}", sim.truth().fatigue);
}
