//! URDF -> compiled leg model (Sec. II-A of the MFAC paper, Fig. 2).
//!
//! The paper models the lower limb below the knee as a URDF: calf, rear and front foot, shoe
//! parts and the knee device, with the thigh as the fixed base. This module reads the URDF once
//! at start-up (with `urdf-rs`), validates it, and compiles it into a flat model of our own:
//!
//! - one entry per moving joint (revolute, continuous or prismatic), in depth-first order from
//!   the base (parents before children), each with its placement in the parent joint's frame,
//!   its unit axis and the rigid body it carries;
//! - fixed joints are merged: the child link's inertia is added to the moving body it is welded
//!   to (parallel-axis theorem), and the link survives as a named [`Frame`];
//! - inertial origins honour `rpy`, so inertia tensors are rotated into the joint frame.
//!
//! The kinematics and dynamics on this model ([`crate::kinematics`]) never allocate.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

/// What went wrong while loading or compiling a URDF, naming the element at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// The path given.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The XML is not a URDF that `urdf-rs` can parse.
    #[error("malformed URDF: {0}")]
    Parse(String),
    /// The URDF has no links.
    #[error("URDF has no links")]
    Empty,
    /// Two links or two joints share a name.
    #[error("duplicate {element} name '{name}'")]
    DuplicateName {
        /// `link` or `joint`.
        element: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint names a parent or child link that does not exist.
    #[error("joint '{joint}' names {role} link '{link}', which does not exist")]
    MissingLink {
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// A link is the child of more than one joint.
    #[error("link '{link}' is the child of several joints: {joints:?}")]
    SeveralParents {
        /// The link.
        link: String,
        /// The joints that claim it as child.
        joints: Vec<String>,
    },
    /// More than one link has no parent joint.
    #[error("URDF has several root links {roots:?}; a leg model needs exactly one (the thigh)")]
    SeveralRoots {
        /// The parentless links.
        roots: Vec<String>,
    },
    /// Some links are not reachable from the root: the joints form a cycle.
    #[error("joints form a cycle through links {links:?}")]
    Cycle {
        /// Links on or behind the cycle.
        links: Vec<String>,
    },
    /// A joint type the model does not support.
    #[error("joint '{joint}' has type '{kind}', which is not supported (use revolute, continuous, prismatic or fixed)")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A joint axis of zero length.
    #[error("joint '{joint}' has a zero-length axis")]
    ZeroAxis {
        /// The joint.
        joint: String,
    },
    /// A number that is NaN or infinite.
    #[error("{element} '{name}': {field} is not finite ({value})")]
    NonFinite {
        /// `link` or `joint`.
        element: &'static str,
        /// Its name.
        name: String,
        /// Which number (e.g. `origin xyz`, `inertia ixx`).
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A link with an inertia but a mass that is zero or negative, or any negative mass.
    #[error("link '{link}' has mass {mass} kg with a non-zero inertia; a body needs a positive mass")]
    NonPositiveMass {
        /// The link.
        link: String,
        /// Its mass.
        mass: f64,
    },
    /// A frame name that is not a link of the model.
    #[error("unknown frame '{name}'; the model's frames are {available:?}")]
    UnknownFrame {
        /// The name asked for.
        name: String,
        /// The frames that exist.
        available: Vec<String>,
    },
    /// A joint name that is not a moving joint of the model.
    #[error("unknown joint '{name}'; the model's joints are {available:?}")]
    UnknownJoint {
        /// The name asked for.
        name: String,
        /// The moving joints that exist.
        available: Vec<String>,
    },
    /// A URDF with no moving joint.
    #[error("URDF has no revolute, continuous or prismatic joint")]
    NoJoints,
}

/// The kind of a moving joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, with limits.
    Revolute,
    /// Rotation about the axis, unlimited.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

/// Mass properties of a rigid body, in the frame of the joint that carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, kg m^2.
    pub inertia: Matrix3<f64>,
}

impl Inertia {
    /// A body with no mass.
    pub fn zero() -> Self {
        Self { mass: 0.0, com: Vector3::zeros(), inertia: Matrix3::zeros() }
    }

    /// This inertia seen from a frame in which its own frame sits at `placement`.
    fn transformed(&self, placement: &Isometry3<f64>) -> Self {
        let r = placement.rotation.to_rotation_matrix();
        let r = r.matrix();
        Self {
            mass: self.mass,
            com: placement.transform_point(&self.com.into()).coords,
            inertia: r * self.inertia * r.transpose(),
        }
    }

    /// The sum of two bodies welded together (parallel-axis theorem about the joint centre of mass).
    fn merged(&self, other: &Self) -> Self {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Self::zero();
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |body: &Self| {
            let d = body.com - com;
            body.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * body.mass
        };
        Self { mass, com, inertia: shift(self) + shift(other) }
    }
}

/// One moving joint of the compiled model, with the body it carries.
#[derive(Debug, Clone)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// Revolute, continuous or prismatic.
    pub kind: JointKind,
    /// Index of the parent moving joint, or `None` when the parent is the fixed base.
    pub parent: Option<usize>,
    /// Placement of this joint's frame in its parent joint's frame (or the base) at q = 0.
    pub placement: Isometry3<f64>,
    /// Unit axis in this joint's frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position limits (lower, upper) from the URDF, if it gives them (rad or m).
    pub limits: Option<(f64, f64)>,
    /// Mass properties of everything rigidly attached after this joint, in its frame.
    pub body: Inertia,
    /// URDF link that this joint moves (its child link).
    pub link: String,
}

/// A named frame: a URDF link, attached to a moving joint (or the base) at a fixed placement.
#[derive(Debug, Clone)]
pub struct Frame {
    /// URDF link name.
    pub name: String,
    /// The moving joint whose frame this one is rigidly attached to, or `None` for the base.
    pub joint: Option<usize>,
    /// Placement of this frame in that joint's frame.
    pub placement: Isometry3<f64>,
}

/// Index of a frame in a [`LegModel`], obtained once with [`LegModel::frame_id`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FrameId(pub(crate) usize);

impl FrameId {
    /// The index into [`LegModel::frames`].
    pub fn index(self) -> usize {
        self.0
    }
}

/// A compiled leg model: a fixed base (the thigh) and a tree of moving joints.
#[derive(Debug, Clone)]
pub struct LegModel {
    name: String,
    base_link: String,
    joints: Vec<Joint>,
    frames: Vec<Frame>,
    /// Mass welded to the base; it never moves and so never enters G(q), but is kept for the
    /// record (total mass, scaling).
    base_body: Inertia,
}

impl LegModel {
    /// Reads and compiles a URDF file.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ModelError::Io { path: path.display().to_string(), source })?;
        Self::from_urdf_str(&text)
    }

    /// Parses and compiles URDF text.
    pub fn from_urdf_str(text: &str) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse(e.to_string()))?;
        Self::from_urdf(&robot)
    }

    /// Compiles a parsed URDF.
    pub fn from_urdf(robot: &urdf_rs::Robot) -> Result<Self, ModelError> {
        compile(robot)
    }

    /// The URDF robot name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The fixed base link (the thigh in the leg model).
    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    /// Number of moving joints (the length of q).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }

    /// The moving joints, in the order of q.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Names of the moving joints, in the order of q.
    pub fn joint_names(&self) -> impl ExactSizeIterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// Index in q of the joint with this URDF name.
    pub fn joint_index(&self, name: &str) -> Result<usize, ModelError> {
        self.joints.iter().position(|j| j.name == name).ok_or_else(|| ModelError::UnknownJoint {
            name: name.to_owned(),
            available: self.joints.iter().map(|j| j.name.clone()).collect(),
        })
    }

    /// All named frames (one per URDF link).
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// Looks a frame up by link name, once, so the hot path can use the id.
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames.iter().position(|f| f.name == name).map(FrameId).ok_or_else(|| {
            ModelError::UnknownFrame {
                name: name.to_owned(),
                available: self.frames.iter().map(|f| f.name.clone()).collect(),
            }
        })
    }

    /// The frame with this id.
    pub fn frame(&self, id: FrameId) -> &Frame {
        &self.frames[id.0]
    }

    /// Total mass of the moving bodies, kg (the base's own mass excluded).
    pub fn moving_mass(&self) -> f64 {
        self.joints.iter().map(|j| j.body.mass).sum()
    }

    /// Mass welded to the base, kg.
    pub fn base_mass(&self) -> f64 {
        self.base_body.mass
    }

    /// Whether joint `ancestor` lies on the path from the base to joint `joint` (itself included).
    pub fn supports(&self, ancestor: usize, joint: usize) -> bool {
        let mut cursor = Some(joint);
        while let Some(j) = cursor {
            if j == ancestor {
                return true;
            }
            cursor = self.joints[j].parent;
        }
        false
    }
}

fn finite3(element: &'static str, name: &str, field: &'static str, v: &[f64; 3]) -> Result<(), ModelError> {
    for &value in v {
        if !value.is_finite() {
            return Err(ModelError::NonFinite { element, name: name.to_owned(), field, value });
        }
    }
    Ok(())
}

fn pose(element: &'static str, name: &str, p: &urdf_rs::Pose) -> Result<Isometry3<f64>, ModelError> {
    finite3(element, name, "origin xyz", &p.xyz)?;
    finite3(element, name, "origin rpy", &p.rpy)?;
    // URDF rpy is fixed-axis X-Y-Z: R = Rz(yaw) Ry(pitch) Rx(roll), as nalgebra builds it.
    let rotation = UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Ok(Isometry3::from_parts(Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]), rotation))
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
    let i = &link.inertial;
    let name = link.name.as_str();
    let mass = i.mass.value;
    if !mass.is_finite() {
        return Err(ModelError::NonFinite { element: "link", name: name.to_owned(), field: "mass", value: mass });
    }
    let t = &i.inertia;
    let fields = [("inertia ixx", t.ixx), ("inertia ixy", t.ixy), ("inertia ixz", t.ixz),
        ("inertia iyy", t.iyy), ("inertia iyz", t.iyz), ("inertia izz", t.izz)];
    for (field, value) in fields {
        if !value.is_finite() {
            return Err(ModelError::NonFinite { element: "link", name: name.to_owned(), field, value });
        }
    }
    let tensor = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    let has_inertia = fields.iter().any(|(_, v)| *v != 0.0);
    if mass < 0.0 || (mass == 0.0 && has_inertia) {
        return Err(ModelError::NonPositiveMass { link: name.to_owned(), mass });
    }
    let origin = pose("link", name, &i.origin)?;
    Ok(Inertia { mass, com: Vector3::zeros(), inertia: tensor }.transformed(&origin))
}

/// Where a URDF link ends up: rigidly attached to a moving joint (or the base) at a placement.
#[derive(Clone, Copy)]
struct Attachment {
    joint: Option<usize>,
    placement: Isometry3<f64>,
}

fn compile(robot: &urdf_rs::Robot) -> Result<LegModel, ModelError> {
    if robot.links.is_empty() {
        return Err(ModelError::Empty);
    }
    let mut links: HashMap<&str, &urdf_rs::Link> = HashMap::new();
    for link in &robot.links {
        if links.insert(link.name.as_str(), link).is_some() {
            return Err(ModelError::DuplicateName { element: "link", name: link.name.clone() });
        }
    }
    let mut joint_names = HashSet::new();
    let mut parent_of: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for joint in &robot.joints {
        if !joint_names.insert(joint.name.as_str()) {
            return Err(ModelError::DuplicateName { element: "joint", name: joint.name.clone() });
        }
        for (role, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
            if !links.contains_key(link.as_str()) {
                return Err(ModelError::MissingLink { joint: joint.name.clone(), role, link: link.clone() });
            }
        }
        parent_of.entry(joint.child.link.as_str()).or_default().push(joint);
        children.entry(joint.parent.link.as_str()).or_default().push(joint);
    }
    for link in &robot.links {
        if let Some(js) = parent_of.get(link.name.as_str())
            && js.len() > 1
        {
            return Err(ModelError::SeveralParents {
                link: link.name.clone(),
                joints: js.iter().map(|j| j.name.clone()).collect(),
            });
        }
    }
    let roots: Vec<&urdf_rs::Link> =
        robot.links.iter().filter(|l| !parent_of.contains_key(l.name.as_str())).collect();
    let root = match roots.as_slice() {
        [] => {
            return Err(ModelError::Cycle { links: robot.links.iter().map(|l| l.name.clone()).collect() });
        }
        [root] => *root,
        many => return Err(ModelError::SeveralRoots { roots: many.iter().map(|l| l.name.clone()).collect() }),
    };

    let mut joints: Vec<Joint> = Vec::new();
    let mut frames: Vec<Frame> = Vec::new();
    let mut base_body = link_inertia(root)?;
    frames.push(Frame { name: root.name.clone(), joint: None, placement: Isometry3::identity() });

    // Depth-first from the root, children in document order: the order Pinocchio uses too.
    let mut stack: Vec<(&urdf_rs::Joint, Attachment)> = Vec::new();
    // Reversed, so that the first child in the document is expanded first.
    let kids_of = |link: &str| children.get(link).into_iter().flat_map(|kids| kids.iter().rev().copied());
    let root_at = Attachment { joint: None, placement: Isometry3::identity() };
    stack.extend(kids_of(root.name.as_str()).map(|j| (j, root_at)));
    let mut visited: HashSet<&str> = HashSet::from([root.name.as_str()]);
    while let Some((joint, at)) = stack.pop() {
        let child = links[joint.child.link.as_str()];
        if !visited.insert(child.name.as_str()) {
            return Err(ModelError::Cycle { links: vec![child.name.clone()] });
        }
        let origin = pose("joint", &joint.name, &joint.origin)?;
        let placement = at.placement * origin;
        let body = link_inertia(child)?;
        let kind = match joint.joint_type {
            urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
            urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            urdf_rs::JointType::Fixed => None,
            ref other => {
                return Err(ModelError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        };
        let child_at = match kind {
            None => {
                // Fixed joint: weld the child's mass to whatever `at` is attached to.
                let welded = body.transformed(&placement);
                match at.joint {
                    Some(j) => joints[j].body = joints[j].body.merged(&welded),
                    None => base_body = base_body.merged(&welded),
                }
                Attachment { joint: at.joint, placement }
            }
            Some(kind) => {
                finite3("joint", &joint.name, "axis xyz", &joint.axis.xyz)?;
                let axis = Unit::try_new(Vector3::from(joint.axis.xyz.0), 1e-12)
                    .ok_or_else(|| ModelError::ZeroAxis { joint: joint.name.clone() })?;
                let limits = match kind {
                    JointKind::Continuous => None,
                    _ => {
                        let (lo, hi) = (joint.limit.lower, joint.limit.upper);
                        (lo.is_finite() && hi.is_finite() && lo < hi).then_some((lo, hi))
                    }
                };
                joints.push(Joint {
                    name: joint.name.clone(),
                    kind,
                    parent: at.joint,
                    placement,
                    axis,
                    limits,
                    body,
                    link: child.name.clone(),
                });
                Attachment { joint: Some(joints.len() - 1), placement: Isometry3::identity() }
            }
        };
        frames.push(Frame { name: child.name.clone(), joint: child_at.joint, placement: child_at.placement });
        stack.extend(kids_of(child.name.as_str()).map(|j| (j, child_at)));
    }
    if visited.len() != robot.links.len() {
        let unreached = robot.links.iter().filter(|l| !visited.contains(l.name.as_str()));
        return Err(ModelError::Cycle { links: unreached.map(|l| l.name.clone()).collect() });
    }
    if joints.is_empty() {
        return Err(ModelError::NoJoints);
    }
    Ok(LegModel { name: robot.name.clone(), base_link: root.name.clone(), joints, frames, base_body })
}
