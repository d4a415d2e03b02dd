//! Subject scaling (de Leva 1996): the template reproduces itself, subject S1
//! (1.89 m, 90 kg) against de Leva's tables and against a hand computation of G(0), the output
//! round-trips through `LegModel`, scaling composes, and every bad input is an error.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_core::kinematics::KinematicsData;
use exo_core::model::LegModel;
use exo_core::scaling::{
    DeLevaSegment, HumanSegment, ScalingConfig, SubjectBody, scale_robot, scale_urdf, scale_urdf_with,
};
use nalgebra::Vector3;
use proptest::prelude::*;

const G: f64 = 9.80665;
const S1: SubjectBody = SubjectBody::new(1.89, 90.0);

fn template() -> urdf_rs::Robot {
    urdf_rs::read_from_string(&common::template_urdf()).unwrap()
}

fn link<'a>(robot: &'a urdf_rs::Robot, name: &str) -> &'a urdf_rs::Link {
    robot.links.iter().find(|l| l.name == name).unwrap()
}

fn joint<'a>(robot: &'a urdf_rs::Robot, name: &str) -> &'a urdf_rs::Joint {
    robot.joints.iter().find(|j| j.name == name).unwrap()
}

fn inertia6(l: &urdf_rs::Link) -> [f64; 6] {
    let i = &l.inertial.inertia;
    [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz]
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b { 0.0 } else { (a - b).abs() / a.abs().max(b.abs()) }
}

const HUMAN: [&str; 3] = ["calf", "foot_rear", "foot_front"];
const HARDWARE: [&str; 5] = ["knee_device", "shoe_rear", "shoe_front", "ft_rear", "ft_front"];

#[test]
fn template_subject_reproduces_the_template() {
    let t = template();
    let s = scale_robot(&t, &SubjectBody::TEMPLATE, &ScalingConfig::default()).unwrap();
    assert_eq!(s.links.len(), t.links.len());
    assert_eq!(s.joints.len(), t.joints.len());
    // Geometry: exact (lambda = 1).
    for (a, b) in s.joints.iter().zip(&t.joints) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.origin.xyz, b.origin.xyz);
        assert_eq!(a.origin.rpy, b.origin.rpy);
        assert_eq!(a.axis.xyz, b.axis.xyz);
        assert_eq!((a.limit.lower, a.limit.upper), (b.limit.lower, b.limit.upper));
    }
    let mut worst_foot = 0.0_f64;
    for (a, b) in s.links.iter().zip(&t.links) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.inertial.origin.xyz, b.inertial.origin.xyz, "{}", a.name);
        let mass_err = rel(a.inertial.mass.value, b.inertial.mass.value);
        let inertia_err = inertia6(a).iter().zip(inertia6(b)).map(|(x, y)| rel(*x, y)).fold(0.0, f64::max);
        match a.name.as_str() {
            // 3.2475 kg is exactly 4.33 % of 75 kg.
            "calf" => assert!(mass_err < 1e-15 && inertia_err < 1e-15, "{mass_err} {inertia_err}"),
            // The template rounds de Leva's 1.37 % of 75 kg = 1.0275 kg to 0.72 + 0.31 = 1.03 kg.
            "foot_rear" | "foot_front" => {
                worst_foot = worst_foot.max(mass_err).max(inertia_err);
                assert!((rel(a.inertial.mass.value, b.inertial.mass.value) - (1.0 - 1.0275 / 1.03)).abs() < 1e-12);
            }
            _ => assert!(mass_err == 0.0 && inertia_err == 0.0, "{}", a.name),
        }
    }
    eprintln!("template at 1.75 m / 75 kg: geometry exact, calf exact, feet within {:.3} %", 100.0 * worst_foot);
    assert!(worst_foot < 0.0025);
}

#[test]
fn template_follows_de_leva_where_it_claims_to() {
    // The oracle for the scaled values below: the template's calf is de Leva's shank.
    let t = template();
    let shank = -joint(&t, "ankle_flexion").origin.xyz[2];
    let calf = link(&t, "calf");
    let seg = DeLevaSegment::Shank;
    assert!((calf.inertial.mass.value - seg.mass_fraction() * 75.0).abs() < 1e-12);
    assert!((-calf.inertial.origin.xyz[2] - seg.com_fraction() * shank).abs() < 5e-5);
    let [r_sag, _, r_long] = seg.radii_of_gyration();
    let m = calf.inertial.mass.value;
    // The template rounds to 1e-4 kg m^2: 0.0404 vs m (0.255 L)^2 = 0.04025, 0.0066 vs 0.00657.
    assert!(rel(calf.inertial.inertia.ixx, m * (r_sag * shank).powi(2)) < 0.005);
    assert!(rel(calf.inertial.inertia.izz, m * (r_long * shank).powi(2)) < 0.006);
    let foot_mass = link(&t, "foot_rear").inertial.mass.value + link(&t, "foot_front").inertial.mass.value;
    assert!(rel(foot_mass, DeLevaSegment::Foot.mass_fraction() * 75.0) < 0.003);
}

#[test]
fn subject_s1_against_de_leva() {
    let t = template();
    let s = scale_robot(&t, &S1, &ScalingConfig::default()).unwrap();
    let lambda = 1.89 / 1.75;
    let shank = 0.4366 * lambda;
    assert!((-joint(&s, "ankle_flexion").origin.xyz[2] - shank).abs() < 1e-15);
    assert!((-joint(&s, "knee_sagittal").origin.xyz[2] - 0.42 * lambda).abs() < 1e-15);

    let calf = link(&s, "calf");
    assert!((calf.inertial.mass.value - 0.0433 * 90.0).abs() < 1e-12);
    // Centre of mass: the template's offset scaled, and de Leva's 44.59 % of the scaled shank to
    // the template's rounding (0.1947 m for 0.19468 m).
    assert!((calf.inertial.origin.xyz[2] + 0.1947 * lambda).abs() < 1e-15);
    assert!(rel(-calf.inertial.origin.xyz[2], 0.4459 * shank) < 2e-4);
    // Inertia: m (r L)^2 with de Leva's radii, to the template's rounding (see above).
    let m = calf.inertial.mass.value;
    assert!(rel(calf.inertial.inertia.ixx, m * (0.255 * shank).powi(2)) < 0.005);
    assert!(rel(calf.inertial.inertia.izz, m * (0.103 * shank).powi(2)) < 0.006);
    // Exactly the template's radii of gyration: I / (m L^2) unchanged.
    let tc = link(&t, "calf");
    let ratio = |l: &urdf_rs::Link, len: f64| l.inertial.inertia.ixx / (l.inertial.mass.value * len * len);
    assert!(rel(ratio(calf, shank), ratio(tc, 0.4366)) < 1e-14);

    let (rear, front) = (link(&s, "foot_rear").inertial.mass.value, link(&s, "foot_front").inertial.mass.value);
    assert!((rear + front - 0.0137 * 90.0).abs() < 1e-12);
    assert!((rear / front - 0.72 / 0.31).abs() < 1e-12);
    assert!((link(&s, "foot_rear").inertial.origin.xyz[0] - 0.03 * lambda).abs() < 1e-15);
    assert!((joint(&s, "mtp").origin.xyz[0] - 0.155 * lambda).abs() < 1e-15);

    for name in HARDWARE {
        let (a, b) = (link(&s, name), link(&t, name));
        assert_eq!(a.inertial.mass.value, b.inertial.mass.value, "{name}");
        assert_eq!(inertia6(a), inertia6(b), "{name}");
    }
    assert_eq!(link(&s, "knee_device").inertial.mass.value, 1.1);
    // Mount offsets move with the segment; rotations stay.
    let mount = joint(&s, "device_mount");
    assert!((mount.origin.xyz[0] - 0.07 * lambda).abs() < 1e-15);
    assert_eq!(mount.origin.rpy, joint(&t, "device_mount").origin.rpy);
    for name in HUMAN {
        assert!(link(&s, name).inertial.mass.value > link(&t, name).inertial.mass.value);
    }
}

/// G(0) of the scaled model by hand: with gravity (0, 0, -g) in the thigh frame at q = 0 every
/// joint sits at x = 0 (mtp at 0.155 lambda), so a sagittal joint with axis -y holds
/// `g * sum m x` and one with axis +y holds `-g * sum m (x - x_joint)`; coronal joints hold 0.
#[test]
fn gravity_torque_at_zero_matches_hand_computation() {
    let text = scale_urdf(&common::template_urdf(), &S1).unwrap();
    let model = LegModel::from_urdf_str(&text).unwrap();
    let mut data = KinematicsData::new(&model);
    let mut tau = vec![0.0; model.nq()];
    model.forward_kinematics(&mut data, &[0.0; 5]).unwrap();
    model.gravity_torque(&mut data, &Vector3::new(0.0, 0.0, -G), &mut tau).unwrap();

    let l = 1.89 / 1.75;
    let (m_foot_rear, m_foot_front) = (0.0137 * 90.0 * 0.72 / 1.03, 0.0137 * 90.0 * 0.31 / 1.03);
    let (m_device, m_shoe_front) = (1.1, 0.15);
    // x of each centre of mass in the thigh frame (calf and rear shoe are on the knee's line).
    let x_device = (0.07 - 0.04 * 0.1f64.sin()) * l;
    let x_foot_rear = 0.03 * l;
    let x_foot_front = (0.155 + 0.025) * l;
    let x_shoe_front = (0.155 + 0.03) * l;
    let x_mtp = 0.155 * l;
    let below_ankle = m_foot_rear * x_foot_rear + m_foot_front * x_foot_front + m_shoe_front * x_shoe_front;
    let want = [
        G * (m_device * x_device + below_ankle),
        0.0,
        -G * below_ankle,
        0.0,
        -G * (m_foot_front * (x_foot_front - x_mtp) + m_shoe_front * (x_shoe_front - x_mtp)),
    ];
    eprintln!("G(0) of S1: {tau:?}\nby hand:    {want:?}");
    for (i, (a, b)) in tau.iter().zip(want).enumerate() {
        assert!((a - b).abs() < 1e-12, "joint {i}: {a} vs {b}");
    }
}

#[test]
fn urdf_text_round_trips_through_the_leg_model() {
    let text = scale_urdf(&common::template_urdf(), &S1).unwrap();
    assert!(text.starts_with("<?xml version=\"1.0\"?>\n<!-- Scaled by exo from a template for 1.75 m / 75 kg to a subject of 1.89 m / 90 kg"), "{}", &text[..200]);
    let model = LegModel::from_urdf_str(&text).unwrap();
    let names: Vec<&str> = model.joint_names().collect();
    assert_eq!(names, ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"]);
    let direct = LegModel::from_urdf(&scale_robot(&template(), &S1, &ScalingConfig::default()).unwrap()).unwrap();
    assert_eq!(model.moving_mass(), direct.moving_mass());
    let want = 0.0433 * 90.0 + 0.0137 * 90.0 + 1.1 + 0.35 + 0.15;
    assert!((model.moving_mass() - want).abs() < 1e-12, "{}", model.moving_mass());
    for (a, b) in model.joints().iter().zip(direct.joints()) {
        assert_eq!(a.placement, b.placement);
        assert_eq!(a.body, b.body);
    }
    for name in ["ft_front", "ft_rear"] {
        model.frame_id(name).unwrap();
    }
}

proptest! {
    /// Scaling composes: template -> A, then A (as template) -> B equals template -> B.
    #[test]
    fn scaling_composes(ha in 1.0..2.5f64, ma in 20.0..250.0f64, hb in 1.0..2.5f64, mb in 20.0..250.0f64) {
        let t = template();
        let (a, b) = (SubjectBody::new(ha, ma), SubjectBody::new(hb, mb));
        let direct = scale_robot(&t, &b, &ScalingConfig::default()).unwrap();
        let via_a = scale_robot(&t, &a, &ScalingConfig::default()).unwrap();
        let config_a = ScalingConfig { template_subject: a, ..ScalingConfig::default() };
        let twice = scale_robot(&via_a, &b, &config_a).unwrap();
        for (x, y) in twice.links.iter().zip(&direct.links) {
            prop_assert!(rel(x.inertial.mass.value, y.inertial.mass.value) < 1e-13);
            for (p, q) in inertia6(x).iter().zip(inertia6(y)) {
                prop_assert!(rel(*p, q) < 1e-13);
            }
            for k in 0..3 {
                prop_assert!((x.inertial.origin.xyz[k] - y.inertial.origin.xyz[k]).abs() < 1e-15);
            }
        }
        for (x, y) in twice.joints.iter().zip(&direct.joints) {
            for k in 0..3 {
                prop_assert!((x.origin.xyz[k] - y.origin.xyz[k]).abs() < 1e-15);
            }
        }
        // Human masses are de Leva fractions of body mass whatever the height.
        let calf = link(&direct, "calf").inertial.mass.value;
        prop_assert!((calf - 0.0433 * mb).abs() < 1e-12);
    }
}

#[test]
fn bad_heights_and_masses_are_named() {
    let text = common::template_urdf();
    let cases = [
        (SubjectBody::new(0.5, 75.0), "subject height_m = 0.5 is outside [1, 2.5] m"),
        (SubjectBody::new(2.6, 75.0), "subject height_m = 2.6 is outside [1, 2.5] m"),
        (SubjectBody::new(f64::NAN, 75.0), "subject height_m = NaN is outside [1, 2.5] m"),
        (SubjectBody::new(-1.8, 75.0), "subject height_m = -1.8 is outside [1, 2.5] m"),
        (SubjectBody::new(1.8, 19.0), "subject mass_kg = 19 is outside [20, 250] kg"),
        (SubjectBody::new(1.8, 300.0), "subject mass_kg = 300 is outside [20, 250] kg"),
        (SubjectBody::new(1.8, f64::INFINITY), "subject mass_kg = inf is outside [20, 250] kg"),
    ];
    for (subject, want) in cases {
        let msg = scale_urdf(&text, &subject).unwrap_err().to_string();
        assert_eq!(msg, want);
    }
    let config = ScalingConfig { template_subject: SubjectBody::new(1.75, 0.0), ..ScalingConfig::default() };
    let msg = scale_urdf_with(&text, &S1, &config).unwrap_err().to_string();
    assert_eq!(msg, "template subject mass_kg = 0 is outside [20, 250] kg");
}

fn config_err(config: &ScalingConfig) -> String {
    let msg = scale_robot(&template(), &S1, config).unwrap_err().to_string();
    eprintln!("{msg}");
    msg
}

#[test]
fn bad_configurations_are_named() {
    let mut c = ScalingConfig::default();
    c.segments[0].links = vec!["shin".into()];
    let msg = config_err(&c);
    assert!(msg.starts_with("segment shank names link 'shin', which is not in the template; its links are [\"thigh\""), "{msg}");

    let mut c = ScalingConfig::default();
    c.fixed_mass_links.push("calf".into());
    assert_eq!(config_err(&c), "link 'calf' is listed twice in the scaling configuration (in segment shank and in fixed_mass_links)");

    let mut c = ScalingConfig::default();
    c.segments.push(HumanSegment { segment: DeLevaSegment::Shank, links: vec!["thigh".into()] });
    assert_eq!(config_err(&c), "de Leva segment shank is mapped twice; list all its links in one entry");

    let mut c = ScalingConfig::default();
    c.segments.push(HumanSegment { segment: DeLevaSegment::Thigh, links: vec!["thigh".into()] });
    assert_eq!(config_err(&c), "de Leva segment thigh is mapped to links [\"thigh\"], which have no mass in the template");

    let mut c = ScalingConfig::default();
    c.fixed_mass_links.retain(|l| l != "knee_device");
    assert_eq!(
        config_err(&c),
        "link 'knee_device' has mass 1.1 kg but is neither mapped to a de Leva segment nor listed in fixed_mass_links"
    );
}

#[test]
fn bad_templates_are_named() {
    let msg = scale_urdf("<robot name=\"x\"><link name=\"a\"", &S1).unwrap_err().to_string();
    assert!(msg.starts_with("malformed template URDF: "), "{msg}");
    let looped = common::template_urdf().replace(
        "<parent link=\"thigh\"/><child link=\"knee_coronal_link\"/>",
        "<parent link=\"calf\"/><child link=\"knee_coronal_link\"/>",
    );
    let msg = scale_urdf(&looped, &S1).unwrap_err().to_string();
    assert!(msg.starts_with("template URDF: "), "{msg}");
    let negative = common::template_urdf().replace("<mass value=\"1.1\"/>", "<mass value=\"-1.1\"/>");
    let msg = scale_urdf(&negative, &S1).unwrap_err().to_string();
    assert_eq!(msg, "template URDF: link 'knee_device' has mass -1.1 kg with a non-zero inertia; a body needs a positive mass");
}
