//! The DH chains (`dh`) and the arm's closed-form IK (`arm_ik`): FK of every frame against the
//! Pinocchio fixture `fixtures/arm_dh.json` (made by `fixtures/gen_arm_dh.py`), IK round trips
//! on reachable targets, one test per unreachable or singular case, and a counting allocator
//! over FK and IK.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, PI};

use exo_core::arm_ik::{ArmIk, ArmIkError, REACH_TOLERANCE, THETA2_LIMITS_PAPER, Theta3Branch};
use exo_core::dh::{DhChain, DhError, DhJoint};
use nalgebra::{Isometry3, Point3, Quaternion, UnitQuaternion, Vector3};
use proptest::prelude::*;
use serde::Deserialize;

#[global_allocator]
static ALLOCATOR: exo_testkit::CountingAllocator = exo_testkit::CountingAllocator;

#[derive(Debug, Deserialize)]
struct Fixture {
    pinocchio: String,
    chains: Vec<FixtureChain>,
}

#[derive(Debug, Deserialize)]
struct FixtureChain {
    name: String,
    upper_arm: Option<f64>,
    lower_arm: Option<f64>,
    table: Vec<[f64; 4]>,
    cases: Vec<FixtureCase>,
}

#[derive(Debug, Deserialize)]
struct FixtureCase {
    q: Vec<f64>,
    /// `T_0^{i+1}` as `[x, y, z, qx, qy, qz, qw]`.
    frames: Vec<[f64; 7]>,
}

fn fixture() -> Fixture {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/arm_dh.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn pose(xyzquat: &[f64; 7]) -> Isometry3<f64> {
    let [x, y, z, qx, qy, qz, qw] = *xyzquat;
    Isometry3::from_parts(
        Vector3::new(x, y, z).into(),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

/// Largest element-wise difference of two placements, translation (m) and rotation matrix.
fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let dt = (a.translation.vector - b.translation.vector).amax();
    let dr = (a.rotation.to_rotation_matrix().matrix() - b.rotation.to_rotation_matrix().matrix()).amax();
    dt.max(dr)
}

/// FK of every frame of every case against Pinocchio; returns the worst error.
fn compare_with_pinocchio<const N: usize>(chain: &DhChain<N>, fixture: &FixtureChain) -> f64 {
    let mut frames = [Isometry3::identity(); N];
    let mut worst = 0.0_f64;
    for (k, case) in fixture.cases.iter().enumerate() {
        assert_eq!((case.q.len(), case.frames.len()), (N, N), "{} case {k}", fixture.name);
        chain.forward(&case.q, &mut frames).unwrap();
        for (i, (got, want)) in frames.iter().zip(&case.frames).enumerate() {
            let err = pose_error(got, &pose(want));
            worst = worst.max(err);
            assert!(err < 1e-9, "{} case {k} frame {}: {got} vs pinocchio {}", fixture.name, i + 1, pose(want));
        }
        let end = chain.end_frame(&case.q).unwrap();
        assert!(pose_error(&end, &frames[N - 1]) < 1e-15, "{} case {k}: end_frame differs from forward", fixture.name);
    }
    worst
}

fn table<const N: usize>(rows: &[[f64; 4]]) -> [DhJoint; N] {
    let rows: [[f64; 4]; N] = rows.try_into().unwrap();
    rows.map(|[theta_offset, d, a, alpha]| DhJoint { theta_offset, d, a, alpha })
}

#[test]
fn fk_of_every_frame_matches_pinocchio_to_1e_9() {
    let fixture = fixture();
    let names: Vec<&str> = fixture.chains.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["de_leva_male", "equal_segments", "long_upper_arm", "general_6dof"]);
    let mut worst = 0.0_f64;
    let mut cases = 0;
    for chain in &fixture.chains {
        cases += chain.cases.len();
        match (chain.upper_arm, chain.lower_arm) {
            (Some(ua), Some(la)) => {
                // The constructor's table is the one the generator built in Pinocchio.
                let dh = DhChain::upper_limb(ua, la).unwrap();
                for (got, want) in dh.joints().iter().zip(&chain.table) {
                    let got = [got.theta_offset, got.d, got.a, got.alpha];
                    assert!(
                        got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-12),
                        "{}: {got:?} vs {want:?}",
                        chain.name
                    );
                }
                assert_eq!(chain.cases.len(), 100);
                worst = worst.max(compare_with_pinocchio(&dh, chain));
            }
            _ => {
                let dh = DhChain::<6>::new(table(&chain.table)).unwrap();
                assert_eq!(chain.cases.len(), 60);
                worst = worst.max(compare_with_pinocchio(&dh, chain));
            }
        }
    }
    eprintln!("worst |exo - pinocchio {}| over {cases} cases, every frame: {worst:.3e}", fixture.pinocchio);
}

/// Equal as angles (mod 2 pi).
fn angle_gap(a: f64, b: f64) -> f64 {
    ((a - b + PI).rem_euclid(2.0 * PI) - PI).abs()
}

#[test]
fn ik_recovers_the_pinocchio_configurations() {
    let fixture = fixture();
    let (mut solved, mut recovered) = (0, 0);
    for chain in fixture.chains.iter().filter(|c| c.upper_arm.is_some()) {
        let ik = ArmIk::new(chain.upper_arm.unwrap(), chain.lower_arm.unwrap()).unwrap();
        for (k, case) in chain.cases.iter().enumerate() {
            let q2 = case.q[1];
            if q2.abs() > FRAC_PI_3 {
                continue;
            }
            // The wrist as Pinocchio placed it, not as our FK does.
            let wrist = pose(&case.frames[3]).translation.vector;
            let target = Point3::from(wrist);
            let q = ik.solve_nearest(&target, q2, case.q[2]).unwrap();
            let reached = ik.chain().end_frame(&q).unwrap().translation.vector;
            assert!((reached - wrist).amax() < 1e-9, "{} case {k}: {q:?} reaches {reached}, not {wrist}", chain.name);
            solved += 1;
            // theta_4 in [0, pi]: a configuration with a positive elbow angle comes back as it was.
            if (0.01..PI - 0.01).contains(&case.q[3]) {
                for (i, (g, w)) in q.iter().zip(&case.q).enumerate() {
                    assert!(angle_gap(*g, *w) < 1e-9, "{} case {k} joint {}: {q:?} vs {:?}", chain.name, i + 1, case.q);
                }
                recovered += 1;
            }
        }
    }
    // About a third of the random q have |q2| <= 60 deg, half of those a positive elbow angle.
    assert!(solved > 60 && recovered > 30, "only {solved} solved, {recovered} recovered");
}

/// Lengths that cover de Leva's adults, equal segments and strongly unequal ones.
fn lengths() -> impl Strategy<Value = (f64, f64)> {
    prop_oneof![Just((0.2817, 0.2689)), Just((0.25, 0.25)), (0.15..0.45_f64, 0.15..0.45_f64)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    #[test]
    fn ik_round_trip_on_reachable_targets(
        (ua, la) in lengths(),
        q1 in -PI..PI,
        q2 in THETA2_LIMITS_PAPER.0..=THETA2_LIMITS_PAPER.1,
        q3 in -PI..PI,
        q4 in 0.0..=PI,
    ) {
        let ik = ArmIk::new(ua, la).unwrap();
        let q = [q1, q2, q3, q4];
        let wrist = ik.chain().end_frame(&q).unwrap().translation.vector;
        let target = Point3::from(wrist);
        let radius = wrist.x.hypot(wrist.y);
        let tol = REACH_TOLERANCE * (ua + la);
        // A measure-zero set; if it is hit, it must be named correctly.
        match ik.solutions(&target, q2) {
            Err(ArmIkError::OnAbductionAxis { radius: r }) => prop_assert!(r <= tol && radius <= tol),
            Err(ArmIkError::AtShoulder { distance }) => prop_assert!(distance <= tol),
            Err(e) => prop_assert!(false, "{q:?} -> {wrist}: {e}"),
            Ok(both) => {
                for (sol, branch) in both.iter().zip([Theta3Branch::Lowered, Theta3Branch::Raised]) {
                    let reached = ik.chain().end_frame(sol).unwrap().translation.vector;
                    prop_assert!((reached - wrist).amax() < 1e-9, "{q:?}: {branch:?} {sol:?} reaches {reached}, not {wrist}");
                    prop_assert!(sol.iter().all(|v| v.is_finite() && v.abs() <= PI));
                    prop_assert_eq!(sol[1], q2);
                    prop_assert_eq!(*sol, ik.solve(&target, q2, branch).unwrap());
                }
                // Away from the singular sets, the branch near q3 is q itself.
                if (0.01..PI - 0.01).contains(&q4) && radius > 1e-3 {
                    let sol = ik.solve_nearest(&target, q2, q3).unwrap();
                    for (g, w) in sol.iter().zip(&q) {
                        prop_assert!(angle_gap(*g, *w) < 1e-7, "{q:?} -> {sol:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn reachability_is_decided_by_the_geometry(
        x in -0.6..0.6_f64,
        y in -0.6..0.6_f64,
        z in -0.6..0.6_f64,
        q2 in THETA2_LIMITS_PAPER.0..=THETA2_LIMITS_PAPER.1,
    ) {
        // Reach annulus [0.12, 0.54] m; z reachable with q2 iff |z| <= L cos(q2).
        let (ua, la) = (0.33, 0.21);
        let ik = ArmIk::new(ua, la).unwrap();
        let target = Point3::new(x, y, z);
        let distance = target.coords.norm();
        let z_max = distance * q2.cos();
        // Keep clear of the boundaries, where either answer is right.
        prop_assume!((distance - 0.54).abs() > 1e-6 && (distance - 0.12).abs() > 1e-6 && (z.abs() - z_max).abs() > 1e-6);
        prop_assume!(x.hypot(y) > 1e-6);
        let result = ik.solve(&target, q2, Theta3Branch::Lowered);
        if !(0.12..=0.54).contains(&distance) {
            prop_assert!(matches!(result, Err(ArmIkError::OutOfReach { min, max, .. }) if (min - 0.12).abs() < 1e-15 && max == 0.54), "{result:?}");
        } else if z.abs() > z_max {
            prop_assert!(matches!(result, Err(ArmIkError::Theta2Unreachable { .. })), "{result:?}");
        } else {
            let q = result.unwrap();
            let reached = ik.chain().end_frame(&q).unwrap().translation.vector;
            prop_assert!((reached - target.coords).amax() < 1e-9, "{target} -> {q:?} -> {reached}");
        }
    }
}

fn arm() -> ArmIk {
    ArmIk::new(0.2817, 0.2689).unwrap()
}

#[test]
fn theta2_outside_its_range_is_an_error() {
    let ik = arm();
    let target = Point3::new(0.4, 0.1, 0.1);
    let over = 61_f64.to_radians();
    let err = ik.solve(&target, over, Theta3Branch::Lowered).unwrap_err();
    assert_eq!(err, ArmIkError::Theta2OutOfRange { theta2: over, lower: -FRAC_PI_3, upper: FRAC_PI_3 });
    assert!(err.to_string().starts_with("theta_2 = 1.064"), "{err}");
    assert!(matches!(ik.solutions(&target, -1.2), Err(ArmIkError::Theta2OutOfRange { .. })));
    // The limits themselves are in range.
    assert!(ik.solve(&target, FRAC_PI_3, Theta3Branch::Lowered).is_ok());
    let narrow = ik.with_theta2_limits(-0.1, 0.2).unwrap();
    assert!(matches!(narrow.solve(&target, 0.3, Theta3Branch::Lowered), Err(ArmIkError::Theta2OutOfRange { .. })));
}

#[test]
fn cos_theta2_zero_is_singular() {
    let ik = arm().with_theta2_limits(-PI, PI).unwrap();
    for theta2 in [FRAC_PI_2, -FRAC_PI_2] {
        let err = ik.solve(&Point3::new(0.3, 0.2, 0.0), theta2, Theta3Branch::Lowered).unwrap_err();
        assert_eq!(err, ArmIkError::Theta2Singular { theta2 });
    }
    // Away from it, the wider range solves.
    let q = [0.2, 2.0, 0.7, 1.1];
    let wrist = ik.chain().end_frame(&q).unwrap().translation.vector;
    let sol = ik.solve_nearest(&Point3::from(wrist), 2.0, 0.7).unwrap();
    assert!(sol.iter().zip(&q).all(|(g, w)| angle_gap(*g, *w) < 1e-9), "{sol:?}");
}

#[test]
fn targets_beyond_the_reach_are_errors() {
    let ik = arm();
    let err = ik.solve(&Point3::new(0.6, 0.0, 0.0), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert!(
        matches!(err, ArmIkError::OutOfReach { distance, min, max }
        if distance == 0.6 && (min - 0.0128).abs() < 1e-15 && max == 0.2817 + 0.2689),
        "{err}"
    );
    assert!(
        err.to_string().starts_with("the target is 0.6 m from the shoulder, outside the arm's reach [0.0128"),
        "{err}"
    );
    // Inside the hole of an arm with unequal segments.
    let unequal = ArmIk::new(0.33, 0.21).unwrap();
    let err = unequal.solve(&Point3::new(0.05, 0.05, 0.0), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert!(matches!(err, ArmIkError::OutOfReach { .. }), "{err}");
    // Huge but finite targets are out of reach, not NaN.
    let err = ik.solve(&Point3::new(1e300, 1e300, 0.0), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert!(matches!(err, ArmIkError::OutOfReach { distance, .. } if distance == f64::INFINITY), "{err}");
    // Just outside by less than the tolerance: clamped onto the stretched arm.
    let stretched = 0.2817 + 0.2689;
    let q = ik.solve(&Point3::new(stretched * (1.0 + 1e-12), 0.0, 0.0), 0.0, Theta3Branch::Lowered).unwrap();
    assert!(q.iter().all(|v| v.abs() < 1e-5), "{q:?}");
    let err = ik.solve(&Point3::new(stretched * (1.0 + 1e-6), 0.0, 0.0), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert!(matches!(err, ArmIkError::OutOfReach { .. }), "{err}");
}

#[test]
fn the_folded_and_stretched_arms_solve() {
    for (ua, la) in [(0.33, 0.21), (0.2817, 0.2689)] {
        let ik = ArmIk::new(ua, la).unwrap();
        for q4 in [0.0, PI] {
            let q = [0.4, -0.3, 0.9, q4];
            let wrist = ik.chain().end_frame(&q).unwrap().translation.vector;
            let sol = ik.solve_nearest(&Point3::from(wrist), -0.3, 0.9).unwrap();
            let reached = ik.chain().end_frame(&sol).unwrap().translation.vector;
            assert!((reached - wrist).amax() < 1e-9, "{q:?} -> {sol:?}");
            assert!(angle_gap(sol[3], q4) < 1e-6, "{sol:?}");
        }
    }
}

#[test]
fn the_wrist_at_the_shoulder_is_singular() {
    let ik = ArmIk::new(0.25, 0.25).unwrap();
    let err = ik.solve(&Point3::origin(), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert_eq!(err, ArmIkError::AtShoulder { distance: 0.0 });
    // Within the tolerance of it too.
    let err = ik.solve(&Point3::new(1e-12, 0.0, 0.0), 0.3, Theta3Branch::Raised).unwrap_err();
    assert!(matches!(err, ArmIkError::AtShoulder { .. }), "{err}");
    // With unequal segments the shoulder centre is simply out of reach.
    let err = arm().solve(&Point3::origin(), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert!(matches!(err, ArmIkError::OutOfReach { distance, .. } if distance == 0.0), "{err}");
}

#[test]
fn z_beyond_the_arm_plane_is_unreachable_with_that_theta2() {
    let ik = arm();
    // Straight ahead at 0.5 m: the arm plane turned by theta_2 = 0.5 reaches z <= 0.5 cos 0.5.
    let err = ik.solve(&Point3::new(0.0, 0.01, 0.5), 0.5, Theta3Branch::Lowered).unwrap_err();
    let want_max = 0.01_f64.hypot(0.5) * 0.5_f64.cos();
    assert!(
        matches!(err, ArmIkError::Theta2Unreachable { theta2, z, max }
        if theta2 == 0.5 && z == 0.5 && (max - want_max).abs() < 1e-15),
        "{err}"
    );
    assert!(err.to_string().contains("the target has z = 0.5 m"), "{err}");
    // The same target with theta_2 = 0 solves.
    assert!(ik.solve(&Point3::new(0.0, 0.01, 0.5), 0.0, Theta3Branch::Lowered).is_ok());
}

#[test]
fn a_target_on_the_abduction_axis_is_singular() {
    let ik = arm();
    // The arm pointing straight ahead along z_0: every theta_1 reaches it.
    let err = ik.solve(&Point3::new(0.0, 0.0, 0.5), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert_eq!(err, ArmIkError::OnAbductionAxis { radius: 0.0 });
    assert_eq!(err.to_string(), "the target is on the abduction axis z_0 (0 m from it): theta_1 is undetermined");
}

#[test]
fn bad_inputs_and_settings_are_errors_with_names() {
    let ik = arm();
    let err = ik.solve(&Point3::new(0.3, f64::NAN, 0.0), 0.0, Theta3Branch::Lowered).unwrap_err();
    assert_eq!(err.to_string(), "target[1] is not finite (NaN)");
    let err = ik.solve(&Point3::new(0.3, 0.0, 0.0), f64::INFINITY, Theta3Branch::Lowered).unwrap_err();
    assert_eq!(err.to_string(), "theta2[0] is not finite (inf)");
    let err = ik.solve_nearest(&Point3::new(0.3, 0.0, 0.0), 0.0, f64::NAN).unwrap_err();
    assert!(matches!(err, ArmIkError::NonFinite { what: "theta3_reference", .. }), "{err}");
    let err = ArmIk::new(0.0, 0.27).unwrap_err();
    assert!(matches!(err, ArmIkError::Chain(DhError::SegmentLength { segment: "upper_arm", .. })), "{err}");
    assert_eq!(err.to_string(), "upper_arm length is 0 m; it must be positive and at most 2 m");
    for (lower, upper) in [(1.0, -1.0), (f64::NAN, 1.0), (-4.0, 0.0), (0.0, f64::INFINITY)] {
        let err = ik.with_theta2_limits(lower, upper).unwrap_err();
        assert!(matches!(err, ArmIkError::Theta2Limits { .. }), "{err}");
    }
    assert_eq!(ik.with_theta2_limits(-0.5, 0.5).unwrap().theta2_limits(), (-0.5, 0.5));
}

#[test]
fn fk_and_ik_allocate_nothing() {
    let ik = arm();
    let chain = *ik.chain();
    let mut frames = [Isometry3::identity(); 4];
    let mut sum = 0.0;
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..10_000 {
            let t = k as f64 * 1e-3;
            let q = [0.8 * t.sin(), 0.9 * (0.7 * t).sin(), 1.5 * (1.3 * t).cos(), 1.5 + 1.4 * (0.3 * t).sin()];
            chain.forward(&q, &mut frames).unwrap();
            let wrist = Point3::from(frames[3].translation.vector);
            let sol = ik.solve_nearest(&wrist, q[1], q[2]).unwrap();
            let both = ik.solutions(&wrist, q[1]).unwrap();
            sum += sol[0] + both[1][2] + ik.solve(&wrist, q[1], Theta3Branch::Raised).unwrap()[3];
            // The error paths allocate nothing either.
            assert!(ik.solve(&Point3::new(1.0, 0.0, 0.0), q[1], Theta3Branch::Lowered).is_err());
            assert!(ik.solve(&wrist, f64::NAN, Theta3Branch::Lowered).is_err());
            assert!(chain.forward(&[q[0], f64::NAN, 0.0, 0.0], &mut frames).is_err());
        }
    });
    assert!(sum.is_finite());
    assert_eq!(allocations, 0, "FK and IK allocated {allocations} times in 10,000 evaluations");
}
