//! Each malformed URDF is refused with an error that names the element at fault.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_core::model::{LegModel, ModelError};

fn err(urdf: &str) -> ModelError {
    LegModel::from_urdf_str(urdf).unwrap_err()
}

/// The template with one substring replaced, so each test changes exactly one thing.
fn template_with(from: &str, to: &str) -> String {
    let text = common::template_urdf();
    assert!(text.contains(from), "fixture no longer contains {from:?}");
    text.replacen(from, to, 1)
}

#[test]
fn the_template_compiles() {
    let model = common::template_model();
    assert_eq!(model.nq(), 5);
    assert_eq!(model.frames().len(), 11);
}

#[test]
fn malformed_xml() {
    let e = err("<robot name='x'><link name='a'></robot>");
    assert!(matches!(e, ModelError::Parse(_)), "{e}");
    assert!(e.to_string().starts_with("malformed URDF"), "{e}");
}

#[test]
fn missing_file_names_the_path() {
    let e = LegModel::from_urdf_file("/nonexistent/leg.urdf").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/leg.urdf"), "{e}");
}

#[test]
fn missing_parent_link() {
    let e = err(&template_with(r#"<parent link="calf"/><child link="knee_device"/>"#,
        r#"<parent link="shin"/><child link="knee_device"/>"#));
    assert_eq!(e.to_string(), "joint 'device_mount' names parent link 'shin', which does not exist");
}

#[test]
fn missing_child_link() {
    let e = err(&template_with(r#"<child link="foot_front"/>"#, r#"<child link="toes"/>"#));
    assert_eq!(e.to_string(), "joint 'mtp' names child link 'toes', which does not exist");
}

#[test]
fn several_roots() {
    let e = err(&template_with(r#"<link name="thigh"/>"#, r#"<link name="thigh"/><link name="pelvis"/>"#));
    assert_eq!(
        e.to_string(),
        r#"URDF has several root links ["thigh", "pelvis"]; a leg model needs exactly one (the thigh)"#
    );
}

#[test]
fn a_cycle_without_a_root() {
    let urdf = r#"<robot name="loop">
      <link name="a"/><link name="b"/>
      <joint name="ab" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>
    </robot>"#;
    let e = err(urdf);
    assert!(matches!(e, ModelError::Cycle { .. }), "{e}");
    assert!(e.to_string().starts_with("joints form a cycle through links"), "{e}");
}

#[test]
fn a_cycle_beside_the_tree() {
    // The thigh is still the root, but two extra links hang on each other.
    let extra = r#"<link name="p"/><link name="r"/>
      <joint name="pr" type="fixed"><parent link="p"/><child link="r"/></joint>
      <joint name="rp" type="fixed"><parent link="r"/><child link="p"/></joint></robot>"#;
    let e = err(&template_with("</robot>", extra));
    assert_eq!(e.to_string(), r#"joints form a cycle through links ["p", "r"]"#);
}

#[test]
fn a_link_with_two_parents() {
    let extra = r#"<joint name="second_parent" type="fixed"><parent link="thigh"/><child link="calf"/></joint></robot>"#;
    let e = err(&template_with("</robot>", extra));
    assert_eq!(e.to_string(), r#"link 'calf' is the child of several joints: ["knee_coronal", "second_parent"]"#);
}

#[test]
fn zero_mass_with_an_inertia() {
    let e = err(&template_with(r#"<mass value="3.2475"/>"#, r#"<mass value="0"/>"#));
    assert_eq!(e.to_string(), "link 'calf' has mass 0 kg with a non-zero inertia; a body needs a positive mass");
}

#[test]
fn negative_mass() {
    let e = err(&template_with(r#"<mass value="0.72"/>"#, r#"<mass value="-0.72"/>"#));
    assert_eq!(e.to_string(), "link 'foot_rear' has mass -0.72 kg with a non-zero inertia; a body needs a positive mass");
}

#[test]
fn non_finite_numbers() {
    let e = err(&template_with(r#"<origin xyz="0 0 -0.4366" rpy="0 0 0"/>"#, r#"<origin xyz="0 0 nan" rpy="0 0 0"/>"#));
    assert_eq!(e.to_string(), "joint 'ankle_flexion': origin xyz is not finite (NaN)");
    let e = err(&template_with(r#"izz="0.0066""#, r#"izz="inf""#));
    assert_eq!(e.to_string(), "link 'calf': inertia izz is not finite (inf)");
    let e = err(&template_with(r#"<mass value="1.1"/>"#, r#"<mass value="NaN"/>"#));
    assert_eq!(e.to_string(), "link 'knee_device': mass is not finite (NaN)");
    let e = err(&template_with(r#"<axis xyz="1 0 0"/>"#, r#"<axis xyz="1 nan 0"/>"#));
    assert_eq!(e.to_string(), "joint 'knee_coronal': axis xyz is not finite (NaN)");
}

#[test]
fn unsupported_joint_types() {
    for kind in ["floating", "planar", "spherical"] {
        let e = err(&template_with(r#"name="mtp" type="revolute""#, &format!(r#"name="mtp" type="{kind}""#)));
        assert_eq!(
            e.to_string(),
            format!("joint 'mtp' has type '{kind}', which is not supported (use revolute, continuous, prismatic or fixed)")
        );
    }
}

#[test]
fn zero_axis() {
    let e = err(&template_with(r#"<axis xyz="1 0 0"/>"#, r#"<axis xyz="0 0 0"/>"#));
    assert_eq!(e.to_string(), "joint 'knee_coronal' has a zero-length axis");
}

#[test]
fn unknown_frame_and_joint_names() {
    let model = common::template_model();
    let e = model.frame_id("ft_middle").unwrap_err();
    assert!(e.to_string().starts_with("unknown frame 'ft_middle'; the model's frames are [\"thigh\""), "{e}");
    let e = model.joint_index("hip").unwrap_err();
    assert_eq!(
        e.to_string(),
        r#"unknown joint 'hip'; the model's joints are ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"]"#
    );
}

#[test]
fn duplicate_names() {
    let e = err(&template_with(r#"<link name="ft_front"/>"#, r#"<link name="ft_front"/><link name="calf"/>"#));
    assert_eq!(e.to_string(), "duplicate link name 'calf'");
}

#[test]
fn no_moving_joint() {
    let e = err(r#"<robot name="x"><link name="a"/><link name="b"/><joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#);
    assert_eq!(e.to_string(), "URDF has no revolute, continuous or prismatic joint");
}

#[test]
fn a_1e308_kg_link_is_refused() {
    let e = err(&template_with(r#"<mass value="3.2475"/>"#, r#"<mass value="1e308"/>"#));
    assert!(matches!(e, ModelError::MassTooLarge { .. }), "{e:?}");
    assert_eq!(e.to_string(), "link 'calf' has mass 1e308 kg, more than the limit of 1e6 kg");
}

#[test]
fn a_merged_body_that_overflows_is_refused() {
    // Each link is finite and valid, but welding the device to the calf overflows the sum.
    let huge = r#"ixx="1.7e308" iyy="1.7e308" izz="1.7e308""#;
    let text = template_with(r#"ixx="0.0404" iyy="0.0404" izz="0.0066""#, huge)
        .replacen(r#"ixx="0.0035" iyy="0.0038" izz="0.001""#, huge, 1);
    let e = err(&text);
    assert_eq!(e.to_string(), "link 'calf': merged inertia is not finite (inf)");
}

#[test]
fn a_negative_inertia_is_refused() {
    let e = err(&template_with(r#"ixx="0.0404" iyy="0.0404" izz="0.0066""#, r#"ixx="-0.0404" iyy="0.0404" izz="0.0066""#));
    assert!(matches!(e, ModelError::InvalidInertia { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "link 'calf' has an inertia that is not positive definite (ixx -0.0404, iyy 0.0404, izz 0.0066, ixy 0, ixz 0, iyz 0)"
    );
    // Positive diagonal, but the off-diagonal terms make it indefinite.
    let e = err(&template_with(r#"ixx="0.0404" iyy="0.0404" izz="0.0066" ixy="0""#, r#"ixx="0.0404" iyy="0.0404" izz="0.0066" ixy="0.05""#));
    assert!(e.to_string().starts_with("link 'calf' has an inertia that is not positive definite"), "{e}");
}

#[test]
fn an_inertia_violating_the_triangle_inequality_is_refused() {
    let e = err(&template_with(r#"ixx="0.0009" iyy="0.0032" izz="0.003""#, r#"ixx="0.0009" iyy="0.0032" izz="0.0005""#));
    assert_eq!(
        e.to_string(),
        "link 'foot_rear' has an inertia that is violating the triangle inequality of its principal moments \
         (ixx 0.0009, iyy 0.0032, izz 0.0005, ixy 0, ixz 0, iyz 0)"
    );
    // A thin disk sits on the boundary (I1 + I2 = I3) and is a rigid body.
    LegModel::from_urdf_str(&template_with(r#"ixx="0.0009" iyy="0.0032" izz="0.003""#, r#"ixx="0.0016" iyy="0.0016" izz="0.0032""#))
        .unwrap();
}

#[test]
fn a_nan_joint_limit_is_refused() {
    let e = err(&template_with(r#"<limit lower="-0.6" upper="0.9""#, r#"<limit lower="NaN" upper="0.9""#));
    assert_eq!(e.to_string(), "joint 'mtp': limit lower is not finite (NaN)");
    let e = err(&template_with(r#"<limit lower="-0.6" upper="0.9""#, r#"<limit lower="-0.6" upper="inf""#));
    assert_eq!(e.to_string(), "joint 'mtp': limit upper is not finite (inf)");
    let e = err(&template_with(r#"<limit lower="-0.6" upper="0.9""#, r#"<limit lower="0.9" upper="-0.6""#));
    assert_eq!(e.to_string(), "joint 'mtp' has lower limit 0.9 above its upper limit -0.6");
}

#[test]
fn absent_limits_stay_absent() {
    let text = template_with(r#"<limit lower="-0.6" upper="0.9" effort="50" velocity="10"/>"#, r#"<limit effort="50" velocity="10"/>"#);
    let model = LegModel::from_urdf_str(&text).unwrap();
    let mtp = model.joint_index("mtp").unwrap();
    assert_eq!(model.joints()[mtp].limits, None);
}
