//! Subject scaling of the template leg URDF from height and body mass, after de Leva (1996).
//!
//! Sec. II-A of the MFAC paper (`mfac-knee-exoskeleton.md`): "In the standard URDF model, the
//! lengths of human segments and the locations of the centres of mass are defined based on
//! [de Leva]. When deployed for computation and control, the model is scaled using the measured
//! height and weight of the users." The segment parameters are those of P. de Leva,
//! "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9):
//! 1223-1230, 1996, male table ([`DeLevaSegment`]).
//!
//! # The scaling law
//!
//! De Leva gives every segment length as a fixed fraction of stature, every centre of mass as a
//! fixed fraction of its segment's length, every radius of gyration as a fixed fraction of that
//! length, and every segment mass as a fixed fraction of body mass. The template URDF is such a
//! subject (by default 1.75 m / 75 kg, [`ScalingConfig::template_subject`]), so a subject of
//! height `H` and mass `M` follows from it with `lambda = H / H_template`:
//!
//! - **every position** (joint origins, inertial origins, visual and collision origins) is
//!   multiplied by `lambda`: all de Leva lengths are proportional to stature, so each segment
//!   has the same length ratio, and a part mounted on a segment (knee device, shoe parts,
//!   force/torque frames) moves with it;
//! - **human masses** are de Leva's fraction of `M`; a segment modelled by several links (the
//!   foot as `foot_rear` + `foot_front`) is split in the template's mass ratio;
//! - **human inertias** keep their radii of gyration relative to the segment length:
//!   `I = I_template * (m / m_template) * lambda^2`, i.e. `m (r L)^2` with the template's `r`;
//! - **non-human parts** (links listed in [`ScalingConfig::fixed_mass_links`]) keep their mass
//!   and inertia tensor, only their positions scale; their visual/collision geometry keeps its
//!   size, that of every other link scales with `lambda`.
//!
//! Scaling the template's centres of mass by `lambda`, rather than placing them at de Leva's
//! fraction of a scaled length, is the same law where the template follows de Leva (the calf:
//! 0.1947 m = 44.59 % of 0.4366 m) and is the only one that also applies where de Leva's segment
//! end points are not links of the model (the foot's heel and toe tip). It also makes scaling to
//! the template's own height and mass reproduce the template's geometry exactly.
//!
//! Every link that carries mass must be either mapped to a de Leva segment or listed as a
//! fixed-mass part, so a mass that nobody has decided how to scale is an error, not a guess. The
//! template is compiled with [`LegModel`] first (its errors name the element), and so is the
//! result. Pure: no file I/O; [`scale_urdf`] is text in, text out.

use std::fmt;

use crate::model::{LegModel, ModelError};

/// Accepted subject heights, m.
pub const HEIGHT_RANGE_M: (f64, f64) = (1.0, 2.5);

/// Accepted subject body masses, kg.
pub const MASS_RANGE_KG: (f64, f64) = (20.0, 250.0);

/// What went wrong scaling a URDF, naming the field or element and the value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScalingError {
    /// A height or mass outside its accepted range (or not finite).
    #[error("{who} {field} = {value} is outside [{min}, {max}] {unit}")]
    OutOfRange {
        /// `subject` or `template subject`.
        who: &'static str,
        /// `height_m` or `mass_kg`.
        field: &'static str,
        /// The value.
        value: f64,
        /// Lowest accepted value.
        min: f64,
        /// Highest accepted value.
        max: f64,
        /// `m` or `kg`.
        unit: &'static str,
    },
    /// The template text is not a URDF.
    #[error("malformed template URDF: {0}")]
    Parse(String),
    /// The template does not compile into a leg model.
    #[error("template URDF: {0}")]
    Template(ModelError),
    /// The scaled robot does not compile (would be a bug of the scaling).
    #[error("scaled URDF does not compile: {0}")]
    Scaled(ModelError),
    /// The scaled robot could not be written as URDF text.
    #[error("cannot write the scaled URDF: {0}")]
    Write(String),
    /// The configuration names a link that the template does not have.
    #[error("{role} names link '{link}', which is not in the template; its links are {available:?}")]
    UnknownLink {
        /// Where it was named (e.g. `segment shank`, `fixed_mass_links`).
        role: String,
        /// The link.
        link: String,
        /// The template's links.
        available: Vec<String>,
    },
    /// A link appears twice in the configuration.
    #[error("link '{link}' is listed twice in the scaling configuration (in {first} and in {second})")]
    LinkListedTwice {
        /// The link.
        link: String,
        /// Its first listing.
        first: String,
        /// Its second listing.
        second: String,
    },
    /// A de Leva segment is mapped twice.
    #[error("de Leva segment {segment} is mapped twice; list all its links in one entry")]
    SegmentListedTwice {
        /// The segment.
        segment: DeLevaSegment,
    },
    /// A segment's links carry no mass in the template, so there is no ratio to split by.
    #[error("de Leva segment {segment} is mapped to links {links:?}, which have no mass in the template")]
    SegmentWithoutMass {
        /// The segment.
        segment: DeLevaSegment,
        /// Its links.
        links: Vec<String>,
    },
    /// A link with mass that the configuration does not say how to scale.
    #[error("link '{link}' has mass {mass} kg but is neither mapped to a de Leva segment nor listed in fixed_mass_links")]
    UnassignedMass {
        /// The link.
        link: String,
        /// Its template mass, kg.
        mass: f64,
    },
}

/// A body segment of de Leva (1996), Table 4, male values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DeLevaSegment {
    /// Thigh, hip joint centre to knee joint centre.
    Thigh,
    /// Shank, knee joint centre to lateral malleolus (de Leva's alternative end point, which
    /// the template uses).
    Shank,
    /// Foot, heel to tip of the longest toe.
    Foot,
}

impl DeLevaSegment {
    /// Segment mass as a fraction of body mass.
    pub fn mass_fraction(self) -> f64 {
        match self {
            Self::Thigh => 0.1416,
            Self::Shank => 0.0433,
            Self::Foot => 0.0137,
        }
    }

    /// Centre of mass from the proximal end point, as a fraction of segment length.
    pub fn com_fraction(self) -> f64 {
        match self {
            Self::Thigh => 0.4095,
            Self::Shank => 0.4459,
            Self::Foot => 0.4415,
        }
    }

    /// Radii of gyration `[sagittal, transverse, longitudinal]` as fractions of segment length.
    pub fn radii_of_gyration(self) -> [f64; 3] {
        match self {
            Self::Thigh => [0.329, 0.329, 0.149],
            Self::Shank => [0.255, 0.249, 0.103],
            Self::Foot => [0.257, 0.245, 0.124],
        }
    }

    /// De Leva's end points (proximal, distal).
    pub fn end_points(self) -> (&'static str, &'static str) {
        match self {
            Self::Thigh => ("hip joint centre", "knee joint centre"),
            Self::Shank => ("knee joint centre", "lateral malleolus"),
            Self::Foot => ("heel", "tip of the longest toe"),
        }
    }
}

impl fmt::Display for DeLevaSegment {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Thigh => "thigh",
            Self::Shank => "shank",
            Self::Foot => "foot",
        })
    }
}

/// A subject's stature and body mass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubjectBody {
    /// Height (stature), m.
    pub height_m: f64,
    /// Body mass, kg.
    pub mass_kg: f64,
}

impl SubjectBody {
    /// The template subject of `tests/fixtures/lower_limb.urdf`: 1.75 m, 75 kg.
    pub const TEMPLATE: Self = Self { height_m: 1.75, mass_kg: 75.0 };

    /// A subject of `height_m` metres and `mass_kg` kilograms (checked when used).
    pub const fn new(height_m: f64, mass_kg: f64) -> Self {
        Self { height_m, mass_kg }
    }

    /// Checks the ranges [`HEIGHT_RANGE_M`] and [`MASS_RANGE_KG`]; `who` names the subject in
    /// the error.
    fn check(&self, who: &'static str) -> Result<(), ScalingError> {
        let fields =
            [("height_m", self.height_m, HEIGHT_RANGE_M, "m"), ("mass_kg", self.mass_kg, MASS_RANGE_KG, "kg")];
        for (field, value, (min, max), unit) in fields {
            if !(value.is_finite() && min <= value && value <= max) {
                return Err(ScalingError::OutOfRange { who, field, value, min, max, unit });
            }
        }
        Ok(())
    }
}

/// The links that make up one de Leva segment.
#[derive(Debug, Clone, PartialEq)]
pub struct HumanSegment {
    /// The segment.
    pub segment: DeLevaSegment,
    /// URDF links sharing its mass (in the template's ratio).
    pub links: Vec<String>,
}

/// How a template maps onto de Leva's segments.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalingConfig {
    /// Height and mass of the subject the template was built for. Default
    /// [`SubjectBody::TEMPLATE`].
    pub template_subject: SubjectBody,
    /// Human links by de Leva segment. Default: `calf` -> shank; `foot_rear`, `foot_front` ->
    /// foot.
    pub segments: Vec<HumanSegment>,
    /// Non-human links that keep their mass and inertia. Default: `knee_device`, `shoe_rear`,
    /// `shoe_front`, `ft_rear`, `ft_front`.
    pub fixed_mass_links: Vec<String>,
}

impl Default for ScalingConfig {
    fn default() -> Self {
        let names = |v: &[&str]| v.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
        Self {
            template_subject: SubjectBody::TEMPLATE,
            segments: vec![
                HumanSegment { segment: DeLevaSegment::Shank, links: names(&["calf"]) },
                HumanSegment { segment: DeLevaSegment::Foot, links: names(&["foot_rear", "foot_front"]) },
            ],
            fixed_mass_links: names(&["knee_device", "shoe_rear", "shoe_front", "ft_rear", "ft_front"]),
        }
    }
}

/// How one link's mass scales.
#[derive(Clone, Copy)]
enum MassRule {
    /// Human: new mass in kg.
    Human(f64),
    /// Hardware: unchanged.
    Fixed,
}

fn scale3(v: &mut urdf_rs::Vec3, factor: f64) {
    for x in v.0.iter_mut() {
        *x *= factor;
    }
}

fn scale_geometry(g: &mut urdf_rs::Geometry, factor: f64) {
    match g {
        urdf_rs::Geometry::Box { size } => scale3(size, factor),
        urdf_rs::Geometry::Cylinder { radius, length } | urdf_rs::Geometry::Capsule { radius, length } => {
            *radius *= factor;
            *length *= factor;
        }
        urdf_rs::Geometry::Sphere { radius } => *radius *= factor,
        urdf_rs::Geometry::Mesh { scale, .. } => {
            let mut s = scale.unwrap_or(urdf_rs::Vec3([1.0; 3]));
            scale3(&mut s, factor);
            *scale = Some(s);
        }
    }
}

/// The mass rule of every link, after checking the configuration against the template.
fn mass_rules(
    template: &urdf_rs::Robot,
    subject: &SubjectBody,
    config: &ScalingConfig,
) -> Result<Vec<Option<MassRule>>, ScalingError> {
    let index = |link: &str, role: &dyn Fn() -> String| {
        template.links.iter().position(|l| l.name == link).ok_or_else(|| ScalingError::UnknownLink {
            role: role(),
            link: link.to_owned(),
            available: template.links.iter().map(|l| l.name.clone()).collect(),
        })
    };
    let mut rules: Vec<Option<MassRule>> = vec![None; template.links.len()];
    let mut listed: Vec<Option<String>> = vec![None; template.links.len()];
    let mut claim = |i: usize, by: String| match &listed[i] {
        Some(first) => Err(ScalingError::LinkListedTwice {
            link: template.links[i].name.clone(),
            first: first.clone(),
            second: by,
        }),
        None => {
            listed[i] = Some(by);
            Ok(())
        }
    };
    for (k, seg) in config.segments.iter().enumerate() {
        if config.segments[..k].iter().any(|s| s.segment == seg.segment) {
            return Err(ScalingError::SegmentListedTwice { segment: seg.segment });
        }
        let role = format!("segment {}", seg.segment);
        let mut members = Vec::with_capacity(seg.links.len());
        for link in &seg.links {
            let i = index(link, &|| role.clone())?;
            claim(i, role.clone())?;
            members.push(i);
        }
        let template_mass: f64 = members.iter().map(|&i| template.links[i].inertial.mass.value).sum();
        // The template compiled, so masses are finite and non-negative.
        if template_mass <= 0.0 {
            return Err(ScalingError::SegmentWithoutMass { segment: seg.segment, links: seg.links.clone() });
        }
        let mass = seg.segment.mass_fraction() * subject.mass_kg;
        for &i in &members {
            rules[i] = Some(MassRule::Human(mass * template.links[i].inertial.mass.value / template_mass));
        }
    }
    for link in &config.fixed_mass_links {
        let i = index(link, &|| "fixed_mass_links".to_owned())?;
        claim(i, "fixed_mass_links".to_owned())?;
        rules[i] = Some(MassRule::Fixed);
    }
    for (link, rule) in template.links.iter().zip(&rules) {
        let mass = link.inertial.mass.value;
        if rule.is_none() && mass != 0.0 {
            return Err(ScalingError::UnassignedMass { link: link.name.clone(), mass });
        }
    }
    Ok(rules)
}

/// Scales a parsed template to `subject` (see the module doc for the law).
pub fn scale_robot(
    template: &urdf_rs::Robot,
    subject: &SubjectBody,
    config: &ScalingConfig,
) -> Result<urdf_rs::Robot, ScalingError> {
    subject.check("subject")?;
    config.template_subject.check("template subject")?;
    LegModel::from_urdf(template).map_err(ScalingError::Template)?;
    let rules = mass_rules(template, subject, config)?;
    let lambda = subject.height_m / config.template_subject.height_m;

    let mut robot = template.clone();
    for joint in &mut robot.joints {
        scale3(&mut joint.origin.xyz, lambda);
    }
    for (link, rule) in robot.links.iter_mut().zip(&rules) {
        scale3(&mut link.inertial.origin.xyz, lambda);
        let hardware = matches!(rule, Some(MassRule::Fixed));
        if let Some(MassRule::Human(mass)) = *rule {
            let old = link.inertial.mass.value;
            // Same radii of gyration relative to the segment length: I ~ m L^2.
            let factor = if old > 0.0 { mass / old * lambda * lambda } else { 0.0 };
            let i = &mut link.inertial.inertia;
            for v in [&mut i.ixx, &mut i.ixy, &mut i.ixz, &mut i.iyy, &mut i.iyz, &mut i.izz] {
                *v *= factor;
            }
            link.inertial.mass.value = mass;
        }
        for v in &mut link.visual {
            scale3(&mut v.origin.xyz, lambda);
            if !hardware {
                scale_geometry(&mut v.geometry, lambda);
            }
        }
        for c in &mut link.collision {
            scale3(&mut c.origin.xyz, lambda);
            if !hardware {
                scale_geometry(&mut c.geometry, lambda);
            }
        }
    }
    LegModel::from_urdf(&robot).map_err(ScalingError::Scaled)?;
    Ok(robot)
}

/// Scales template URDF text to `subject` with the default configuration (the template of
/// `tests/fixtures/lower_limb.urdf`, a 1.75 m / 75 kg subject) and returns URDF text. This is
/// what `exo model scale --template T.urdf --height H --mass M -o out.urdf` calls.
pub fn scale_urdf(template_urdf: &str, subject: &SubjectBody) -> Result<String, ScalingError> {
    scale_urdf_with(template_urdf, subject, &ScalingConfig::default())
}

/// [`scale_urdf`] with an explicit configuration.
pub fn scale_urdf_with(
    template_urdf: &str,
    subject: &SubjectBody,
    config: &ScalingConfig,
) -> Result<String, ScalingError> {
    // The bounds of any URDF read (size, nesting depth) before the XML parser sees it.
    crate::model::check_urdf_text(template_urdf).map_err(|e| ScalingError::Parse(e.to_string()))?;
    let template = urdf_rs::read_from_string(template_urdf).map_err(|e| ScalingError::Parse(e.to_string()))?;
    let robot = scale_robot(&template, subject, config)?;
    let body = urdf_rs::write_to_string(&robot).map_err(|e| ScalingError::Write(e.to_string()))?;
    let t = &config.template_subject;
    Ok(format!(
        "<?xml version=\"1.0\"?>\n<!-- Scaled by exo from a template for {} m / {} kg to a subject of {} m / {} kg: \
         positions x {:.6}, human segment masses after de Leva (1996). -->\n{body}\n",
        t.height_m,
        t.mass_kg,
        subject.height_m,
        subject.mass_kg,
        subject.height_m / t.height_m,
    ))
}
