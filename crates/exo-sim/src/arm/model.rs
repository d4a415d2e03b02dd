//! The human arm with the exoskeleton beside it, as URDF text compiled by exo-core.
//!
//! Ali & Tokhi (`upper-limb-extended-fuzzy.md`) Sec. 2.1 model a humanoid arm "in terms of
//! measurements of mass, height and length" (their Table 1, after Glowinski et al.) with an
//! aluminium exoskeleton worn on its lateral side (Fig. 1), and Sec. 2.2 its four joints. Table
//! 1's numbers did not survive in our copy of the paper, so the human here is de Leva's:
//!
//! # Human segments: de Leva (1996), Table 4, male
//!
//! P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech.
//! 29(9): 1223-1230, 1996 (the table exo-core's knee scaling uses,
//! [`exo_core::scaling::DeLevaSegment`], which has no arm segments yet). Lengths are de Leva's
//! mean lengths over his mean stature of 1741 mm, so they scale with the subject's height; masses
//! are fractions of body mass; centres of mass are from the proximal end point; radii of
//! gyration are fractions of the segment length:
//!
//! | segment | end points | length (mm of 1741) | mass % | CoM % | r_sag | r_trans | r_long |
//! |---|---|---|---|---|---|---|---|
//! | upper arm | shoulder - elbow joint centre | 281.7 | 2.71 | 57.72 | 28.5 | 26.9 | 15.8 |
//! | forearm | elbow - wrist joint centre | 268.9 | 1.62 | 45.74 | 27.6 | 26.5 | 12.1 |
//! | hand | wrist joint centre - 3rd metacarpale | 86.2 | 0.61 | 79.00 | 62.8 | 51.3 | 40.1 |
//!
//! The DH lengths of [`exo_core::dh::upper_limb_table`] are `UA` = upper arm and `LA` = forearm
//! (frame 4 is the wrist). The wrist is not a joint of the paper's arm, so the hand is welded to
//! the forearm, straight along it. `r_sag` is taken about the sagittal (antero-posterior) axis
//! and `r_trans` about the transverse (medio-lateral) axis, the flexion axis.
//!
//! # Exoskeleton links: aluminium, from their dimensions
//!
//! The paper gives no exoskeleton masses; its links are aluminium (Sec. 2.1, "relatively light
//! weight"). [`ExoLinks`] derives them from a density (2700 kg/m^3, 6061 alloy) and solid
//! cuboid dimensions chosen here: two lateral bars of 40 mm x 10 mm section running the length of
//! the upper arm and of the forearm, 60 mm lateral of the bone axis (worn on the lateral side),
//! and two 80 x 40 x 10 mm shoulder brackets, one carried by the abduction joint and one by the
//! rotation joint, beside the shoulder. For a 1.75 m subject that is 0.31 + 0.29 kg of bars and
//! 2 x 0.086 kg of brackets. Motors and cuffs are not modelled: the paper's SimMechanics model is
//! the aluminium structure.
//!
//! # Frames and the URDF
//!
//! The base is the shoulder frame `O_0` of [`exo_core::dh`]: `x_0` distal along the hanging arm,
//! `z_0` anterior, `y_0` medial (a right arm), so gravity is `+9.81 x_0` for an upright wearer.
//! URDF joint `i` rotates about `z` of DH frame `i-1`: its origin is the DH row `i-1` at zero
//! angle, `Rz(theta_offset) Tz(d) Tx(a) Rx(alpha)`, so the compiled model and
//! [`exo_core::dh::DhChain`] describe the same arm (tests check the wrist frame against
//! [`DhChain::end_frame`]). Every body is given at q = 0 in base coordinates (all of them are
//! axis-aligned there) and moved into the frame of the link that carries it. Joints are
//! `continuous`: the simulation does not model the range-of-motion end stops.

use core::fmt::Write as _;

use nalgebra::{Isometry3, Translation3, Vector3};

use exo_core::dh::{DhChain, upper_limb_table};
use exo_core::model::LegModel;
use exo_core::scaling::{HEIGHT_RANGE_M, MASS_RANGE_KG, SubjectBody};

use super::ArmError;

/// De Leva's mean male stature, to which his segment lengths belong, m.
pub const DE_LEVA_STATURE_M: f64 = 1.741;

/// Density of aluminium 6061, kg/m^3.
pub const ALUMINIUM_DENSITY: f64 = 2700.0;

/// The URDF joint names, in the paper's order `theta_1 .. theta_4`.
pub const JOINT_NAMES: [&str; 4] = ["shoulder_abduction", "shoulder_rotation", "shoulder_flexion", "elbow_flexion"];

/// One segment of de Leva's Table 4 (male).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeLevaArmSegment {
    /// Mean segment length, m, for de Leva's stature [`DE_LEVA_STATURE_M`].
    pub length_m: f64,
    /// Segment mass as a fraction of body mass.
    pub mass_fraction: f64,
    /// Centre of mass from the proximal end point, as a fraction of segment length.
    pub com_fraction: f64,
    /// Radii of gyration `[sagittal, transverse, longitudinal]` as fractions of segment length.
    pub radii_of_gyration: [f64; 3],
}

impl DeLevaArmSegment {
    /// Upper arm, shoulder joint centre to elbow joint centre.
    pub const UPPER_ARM: Self = Self {
        length_m: 0.2817,
        mass_fraction: 0.0271,
        com_fraction: 0.5772,
        radii_of_gyration: [0.285, 0.269, 0.158],
    };
    /// Forearm, elbow joint centre to wrist joint centre.
    pub const FOREARM: Self = Self {
        length_m: 0.2689,
        mass_fraction: 0.0162,
        com_fraction: 0.4574,
        radii_of_gyration: [0.276, 0.265, 0.121],
    };
    /// Hand, wrist joint centre to the third metacarpale.
    pub const HAND: Self = Self {
        length_m: 0.0862,
        mass_fraction: 0.0061,
        com_fraction: 0.7900,
        radii_of_gyration: [0.628, 0.513, 0.401],
    };

    /// The segment of a subject: length scaled by stature, mass by body mass.
    fn of(&self, body: &SubjectBody) -> Segment {
        Segment { length: self.length_m * body.height_m / DE_LEVA_STATURE_M, mass: self.mass_fraction * body.mass_kg }
    }
}

#[derive(Debug, Clone, Copy)]
struct Segment {
    length: f64,
    mass: f64,
}

/// Dimensions of the aluminium exoskeleton links (solid cuboids), m, and their material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExoLinks {
    /// Material density, kg/m^3. Default [`ALUMINIUM_DENSITY`].
    pub density: f64,
    /// Bar width in the sagittal plane, m. Default 0.040.
    pub bar_width: f64,
    /// Bar thickness, medio-lateral, m. Default 0.010.
    pub bar_thickness: f64,
    /// Distance of the bars' centre lines lateral of the bone axis, m. Default 0.060.
    pub lateral_offset: f64,
    /// Shoulder bracket size `[along the arm, antero-posterior, medio-lateral]`, m. Default
    /// 0.080 x 0.040 x 0.010.
    pub bracket: [f64; 3],
}

impl Default for ExoLinks {
    fn default() -> Self {
        Self {
            density: ALUMINIUM_DENSITY,
            bar_width: 0.040,
            bar_thickness: 0.010,
            lateral_offset: 0.060,
            bracket: [0.080, 0.040, 0.010],
        }
    }
}

impl ExoLinks {
    fn validate(&self) -> Result<(), ArmError> {
        let fields = [
            ("exo.density", self.density, 20_000.0),
            ("exo.bar_width", self.bar_width, 0.2),
            ("exo.bar_thickness", self.bar_thickness, 0.2),
            ("exo.lateral_offset", self.lateral_offset, 0.3),
            ("exo.bracket[0]", self.bracket[0], 0.3),
            ("exo.bracket[1]", self.bracket[1], 0.3),
            ("exo.bracket[2]", self.bracket[2], 0.3),
        ];
        for (name, value, max) in fields {
            if !(value > 0.0 && value <= max) {
                return Err(ArmError::InvalidSetting { name, value, expected: "positive and of wearable size" });
            }
        }
        Ok(())
    }
}

/// A rigid body at q = 0 in base coordinates: principal axes along the base axes.
#[derive(Debug, Clone, Copy)]
struct Body {
    name: &'static str,
    /// Index of the joint that carries it (0-based).
    link: usize,
    mass: f64,
    com: Vector3<f64>,
    /// Principal moments about `[x_0, y_0, z_0]` through the centre of mass.
    moments: [f64; 3],
}

/// A de Leva segment along `x_0` from `start` (m from the shoulder): its long axis is `x_0`, the
/// medio-lateral axis `y_0` and the antero-posterior axis `z_0`.
fn segment_body(name: &'static str, link: usize, spec: &DeLevaArmSegment, seg: Segment, start: f64) -> Body {
    let [r_sag, r_trans, r_long] = spec.radii_of_gyration.map(|r| r * seg.length);
    Body {
        name,
        link,
        mass: seg.mass,
        com: Vector3::new(start + spec.com_fraction * seg.length, 0.0, 0.0),
        moments: [seg.mass * r_long * r_long, seg.mass * r_trans * r_trans, seg.mass * r_sag * r_sag],
    }
}

/// A solid cuboid of sides `[x, y, z]` (base axes) centred at `com`.
fn cuboid(name: &'static str, link: usize, density: f64, [x, y, z]: [f64; 3], com: Vector3<f64>) -> Body {
    let mass = density * x * y * z;
    let k = mass / 12.0;
    Body { name, link, mass, com, moments: [k * (y * y + z * z), k * (x * x + z * z), k * (x * x + y * y)] }
}

/// The arm and exoskeleton: lengths, masses, the generated URDF and its compiled model.
#[derive(Debug, Clone)]
pub struct ArmModel {
    model: LegModel,
    urdf: String,
    chain: DhChain<4>,
    upper_arm: f64,
    forearm: f64,
    human_mass: f64,
    exo_mass: f64,
}

impl ArmModel {
    /// Builds the arm of `body` (de Leva) with the exoskeleton `exo` and compiles it.
    pub fn new(body: &SubjectBody, exo: &ExoLinks) -> Result<Self, ArmError> {
        for (name, value, (min, max)) in
            [("body.height_m", body.height_m, HEIGHT_RANGE_M), ("body.mass_kg", body.mass_kg, MASS_RANGE_KG)]
        {
            if !(value >= min && value <= max) {
                return Err(ArmError::InvalidSetting { name, value, expected: "inside exo-core's subject ranges" });
            }
        }
        exo.validate()?;
        let ua = DeLevaArmSegment::UPPER_ARM.of(body);
        let fa = DeLevaArmSegment::FOREARM.of(body);
        let hand = DeLevaArmSegment::HAND.of(body);
        let chain = DhChain::upper_limb(ua.length, fa.length)?;
        // Lateral is -y_0 for a right arm.
        let lat = -exo.lateral_offset;
        let [bx, by, bz] = exo.bracket;
        let bodies = [
            // The abduction bracket sits above the shoulder centre, the rotation bracket beside
            // the top of the humerus; both lateral, like the bars.
            cuboid("exo_abduction_bracket", 0, exo.density, [bx, bz, by], Vector3::new(-0.5 * bx, lat, 0.0)),
            cuboid("exo_rotation_bracket", 1, exo.density, [bx, bz, by], Vector3::new(0.5 * bx, lat, 0.0)),
            segment_body("upper_arm", 2, &DeLevaArmSegment::UPPER_ARM, ua, 0.0),
            cuboid(
                "exo_upper_bar",
                2,
                exo.density,
                [ua.length, exo.bar_thickness, exo.bar_width],
                Vector3::new(0.5 * ua.length, lat, 0.0),
            ),
            segment_body("forearm", 3, &DeLevaArmSegment::FOREARM, fa, ua.length),
            segment_body("hand", 3, &DeLevaArmSegment::HAND, hand, ua.length + fa.length),
            cuboid(
                "exo_forearm_bar",
                3,
                exo.density,
                [fa.length, exo.bar_thickness, exo.bar_width],
                Vector3::new(ua.length + 0.5 * fa.length, lat, 0.0),
            ),
        ];
        let human_mass = ua.mass + fa.mass + hand.mass;
        let exo_mass = bodies.iter().map(|b| b.mass).sum::<f64>() - human_mass;
        let urdf = write_urdf(&chain, &bodies)?;
        let model = LegModel::from_urdf_str(&urdf)?;
        Ok(Self { model, urdf, chain, upper_arm: ua.length, forearm: fa.length, human_mass, exo_mass })
    }

    /// The compiled model (joints in [`JOINT_NAMES`] order).
    pub fn model(&self) -> &LegModel {
        &self.model
    }

    /// The generated URDF text.
    pub fn urdf(&self) -> &str {
        &self.urdf
    }

    /// The DH chain of the same arm ([`DhChain::upper_limb`]).
    pub fn chain(&self) -> &DhChain<4> {
        &self.chain
    }

    /// Upper-arm length `UA`, m.
    pub fn upper_arm(&self) -> f64 {
        self.upper_arm
    }

    /// Forearm length `LA` (elbow to wrist), m.
    pub fn forearm(&self) -> f64 {
        self.forearm
    }

    /// Mass of the upper arm, forearm and hand, kg.
    pub fn human_mass(&self) -> f64 {
        self.human_mass
    }

    /// Mass of the exoskeleton's links, kg.
    pub fn exo_mass(&self) -> f64 {
        self.exo_mass
    }
}

/// `xyz` and `rpy` attributes of an isometry (URDF's rpy is nalgebra's roll-pitch-yaw).
fn origin(x: &Isometry3<f64>) -> String {
    let t = x.translation.vector;
    let (r, p, y) = x.rotation.euler_angles();
    format!(r#"<origin xyz="{} {} {}" rpy="{r} {p} {y}"/>"#, t.x, t.y, t.z)
}

fn write_urdf(chain: &DhChain<4>, bodies: &[Body]) -> Result<String, ArmError> {
    let table = upper_limb_table(chain.joints()[2].a, chain.joints()[3].a);
    let zero = chain.forward_array(&[0.0; 4])?;
    // Placement of link i (the child of joint i) at q = 0: DH frame i - 1.
    let link_at_zero = |i: usize| if i == 0 { Isometry3::identity() } else { zero[i - 1] };
    let mut s = String::from("<?xml version=\"1.0\"?>\n<robot name=\"exo_arm\">\n  <link name=\"shoulder\"/>\n");
    let mut parent = "shoulder".to_owned();
    for (i, name) in JOINT_NAMES.iter().enumerate() {
        let link = format!("link_{}", i + 1);
        let placement = if i == 0 { Isometry3::identity() } else { table[i - 1].transform(0.0) };
        // Writing to a String cannot fail.
        let _ = writeln!(
            s,
            "  <link name=\"{link}\"/>\n  <joint name=\"{name}\" type=\"continuous\">\n    <parent link=\"{parent}\"/>\n    \
             <child link=\"{link}\"/>\n    {}\n    <axis xyz=\"0 0 1\"/>\n  </joint>",
            origin(&placement)
        );
        for b in bodies.iter().filter(|b| b.link == i) {
            let at = link_at_zero(i).inverse() * Translation3::from(b.com);
            let [ixx, iyy, izz] = b.moments;
            let _ = writeln!(
                s,
                "  <link name=\"{n}\">\n    <inertial>\n      {o}\n      <mass value=\"{m}\"/>\n      \
                 <inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/>\n    </inertial>\n  \
                 </link>\n  <joint name=\"{n}_mount\" type=\"fixed\">\n    <parent link=\"{link}\"/>\n    \
                 <child link=\"{n}\"/>\n    <origin xyz=\"0 0 0\" rpy=\"0 0 0\"/>\n  </joint>",
                n = b.name,
                o = origin(&at),
                m = b.mass,
            );
        }
        parent = link;
    }
    let _ = writeln!(
        s,
        "  <link name=\"wrist\"/>\n  <joint name=\"wrist_mount\" type=\"fixed\">\n    <parent link=\"{parent}\"/>\n    \
         <child link=\"wrist\"/>\n    {}\n  </joint>\n</robot>",
        origin(&table[3].transform(0.0))
    );
    Ok(s)
}
