//! Quasi-static equilibrium of the subject's leg (Sec. II-A of the MFAC paper): from a
//! [`Posture`] to the joint state q (eq 1), the segments' orientations in the world, the ground
//! reaction wrenches at the iT-Shoe's two sensors (eq 2) and the knee torque of eq 3.
//!
//! World frame: x forward, y left, z up; the rear foot stands flat (its frame aligned with the
//! world), so the thigh's orientation follows from q: `R_thigh = R_foot_in_base^T`.
//!
//! Ground reaction: quasi-static, so the ground carries the weight and nothing else. The
//! vertical force under this foot is `support * (m_body + m_device + m_load) g` (the body above
//! the knee, this leg and the carried load, in the share this leg takes), with no shear, its
//! centre of pressure under the centre of mass, i.e. `cop_forward` ahead of the ankle and
//! `cop_lateral` beside the foot's midline. It is split between the rear and front sensors by
//! the lever rule along the line joining them; what the lever rule cannot place (a centre of
//! pressure beside the line, or beyond a sensor) becomes the sensors' moments, so the two
//! wrenches together are exactly the one force at the centre of pressure.
//!
//! The knee torque is the simulator's truth: the foundation's eq 3 code
//! ([`exo_core::kinematics`]: generalized gravity and contact torques) and eqs 4-6
//! ([`exo_core::knee`]) on the true q, gravity, wrenches and cable force, with the knee sign
//! conventions of [`KneeTorquePipeline`], on the subject's own scaled model (with the device's
//! mass when worn). `tests/motions.rs` checks it against a moment balance by hand.

use nalgebra::{Isometry3, UnitQuaternion, Vector2, Vector3};

use exo_core::imu::STANDARD_GRAVITY;
use exo_core::kinematics::{KinematicsData, Wrench};
use exo_core::model::{FrameId, LegModel};
use exo_core::knee::{device_torque, internal_knee_torque};
use exo_core::pipeline::{KneeState, KneeTorquePipeline, PipelineConfig, PipelineError};

use crate::motion::Posture;

/// Number of joints of the leg model (eq 1).
pub const NQ: usize = 5;

/// The IMU links, in [`exo_core::imu::ImuLayout::exo_muscle`] order.
pub const IMU_LINKS: [&str; 4] = ["thigh", "calf", "foot_rear", "foot_front"];

/// Errors binding the body to a model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BodyError {
    /// The model does not have the template's joints.
    #[error("the simulator needs the template's five joints {expected:?}; the model has {got:?}")]
    Joints {
        /// The joints expected, in eq 1's set.
        expected: [&'static str; NQ],
        /// The model's joints.
        got: Vec<String>,
    },
    /// A joint axis that is not the lateral (y) or forward (x) axis the posture needs.
    #[error("joint '{joint}' turns about {axis:?} in the base frame at q = 0; the simulator needs it along {needed}")]
    Axis {
        /// The joint.
        joint: &'static str,
        /// Its axis.
        axis: [f64; 3],
        /// The axis needed.
        needed: &'static str,
    },
    /// A frame or joint name, or the pipeline.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A frame name.
    #[error(transparent)]
    Model(#[from] exo_core::model::ModelError),
}

/// The leg's state at one instant (true values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Joint positions in model order, rad.
    pub q: [f64; NQ],
    /// Gravity in the thigh frame, m/s^2.
    pub gravity_base: Vector3<f64>,
    /// Orientation of the IMU links ([`IMU_LINKS`]) in the world.
    pub link_orientations: [UnitQuaternion<f64>; 4],
    /// Ground wrench on the front sensor, in its frame.
    pub wrench_front: Wrench,
    /// Ground wrench on the rear sensor, in its frame.
    pub wrench_rear: Wrench,
    /// Total vertical ground force under this foot, N.
    pub ground_force: f64,
    /// Knee quantities of eqs 3-6 (with the true cable force).
    pub knee: KneeState,
    /// All joint torques of eq 3, model order.
    pub joint_torques: [f64; NQ],
}

/// The subject's leg with its workspace.
#[derive(Debug, Clone)]
pub struct Body {
    pipeline: KneeTorquePipeline,
    data: KinematicsData,
    /// Model index of each of: knee_sagittal, knee_coronal, ankle_flexion, ankle_inversion, mtp.
    index: [usize; NQ],
    /// Sign turning each anatomical angle of the posture into the joint coordinate.
    sign: [f64; NQ],
    links: [FrameId; 4],
    front: FrameId,
    rear: FrameId,
    ankle: usize,
    /// Mass that stands on the ground: body, plus the device when worn, kg.
    standing_mass: f64,
}

const JOINTS: [&str; NQ] = ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"];

impl Body {
    /// Binds a subject's leg model. `body_mass` is the whole body's mass (kg) and
    /// `device_mass` what the worn device adds (0 when not worn).
    pub fn new(model: LegModel, body_mass: f64, device_mass: f64) -> Result<Self, BodyError> {
        let names: Vec<String> = model.joint_names().map(str::to_owned).collect();
        if model.nq() != NQ || JOINTS.iter().any(|j| !names.iter().any(|n| n == j)) {
            return Err(BodyError::Joints { expected: JOINTS, got: names });
        }
        let mut index = [0; NQ];
        let mut sign = [0.0; NQ];
        // Axis of each joint in the base frame at q = 0.
        let mut rest: Vec<Isometry3<f64>> = Vec::with_capacity(NQ);
        for j in model.joints() {
            let parent = j.parent.map_or_else(Isometry3::identity, |p| rest[p]);
            rest.push(parent * j.placement);
        }
        for (k, name) in JOINTS.iter().enumerate() {
            let i = model.joint_index(name)?;
            let axis = rest[i].rotation * model.joints()[i].axis.into_inner();
            // Sagittal joints turn about y, coronal ones about x.
            let (component, needed) = if k == 1 || k == 3 { (axis.x, "the base x axis") } else { (axis.y, "the base y axis") };
            if component.abs() < 0.9 {
                return Err(BodyError::Axis { joint: name, axis: [axis.x, axis.y, axis.z], needed });
            }
            index[k] = i;
            // Flexion turns the calf about +y; dorsiflexion and MTP extension turn the distal
            // segment about -y relative to the proximal one; coronal angles follow the axis.
            sign[k] = match k {
                0 => component.signum(),
                2 | 4 => -component.signum(),
                _ => component.signum(),
            };
        }
        let links = [
            model.frame_id(IMU_LINKS[0])?,
            model.frame_id(IMU_LINKS[1])?,
            model.frame_id(IMU_LINKS[2])?,
            model.frame_id(IMU_LINKS[3])?,
        ];
        let config = PipelineConfig::default();
        let front = model.frame_id(&config.front_frame)?;
        let rear = model.frame_id(&config.rear_frame)?;
        let data = KinematicsData::new(&model);
        let pipeline = KneeTorquePipeline::new(model, &config)?;
        Ok(Self {
            pipeline,
            data,
            ankle: index[2],
            index,
            sign,
            links,
            front,
            rear,
            standing_mass: body_mass + device_mass,
        })
    }

    /// The leg model.
    pub fn model(&self) -> &LegModel {
        self.pipeline.model()
    }

    /// The joint coordinates of a posture, model order.
    pub fn q_of(&self, p: &Posture) -> [f64; NQ] {
        let angles = [p.knee_flexion, p.knee_coronal, p.ankle_dorsiflexion, p.ankle_inversion, p.mtp_extension];
        let mut q = [0.0; NQ];
        for k in 0..NQ {
            q[self.index[k]] = self.sign[k] * angles[k];
        }
        q
    }

    /// The leg's true state in `posture` with cable tension `cable_force` (N). Allocation-free.
    pub fn evaluate(&mut self, posture: &Posture, cable_force: f64) -> Result<BodyState, PipelineError> {
        let q = self.q_of(posture);
        let model = self.pipeline.model();
        model.forward_kinematics(&mut self.data, &q)?;
        let foot_in_base = model.frame_placement(&self.data, self.links[2]).rotation;
        // The rear foot is flat: world <- base is the inverse of the foot's rotation in the base.
        let base_in_world = foot_in_base.inverse();
        let gravity_base = base_in_world.inverse() * Vector3::new(0.0, 0.0, -STANDARD_GRAVITY);
        let mut link_orientations = [UnitQuaternion::identity(); 4];
        for (o, id) in link_orientations.iter_mut().zip(self.links) {
            *o = base_in_world * model.frame_placement(&self.data, id).rotation;
        }
        let world = |iso: &Isometry3<f64>| (base_in_world * iso.translation.vector, base_in_world * iso.rotation);
        let (p_front, r_front) = world(&model.frame_placement(&self.data, self.front));
        let (p_rear, r_rear) = world(&model.frame_placement(&self.data, self.rear));
        let ankle = base_in_world * self.data.joint_placement(self.ankle).translation.vector;

        let mass = (self.standing_mass + posture.load_kg.max(0.0)) * posture.support.clamp(0.0, 1.0);
        let ground_force = mass * STANDARD_GRAVITY;
        // Centre of pressure on the ground plane, and the lever rule along rear -> front.
        let cop = Vector2::new(ankle.x + posture.cop_forward, ankle.y + posture.cop_lateral);
        let (h_rear, h_front) = (p_rear.xy(), p_front.xy());
        let line = h_front - h_rear;
        let share = ((cop - h_rear).dot(&line) / line.norm_squared()).clamp(0.0, 1.0);
        let wrench = |force: f64, at: Vector2<f64>, origin: Vector2<f64>, rot: UnitQuaternion<f64>| {
            let f = Vector3::new(0.0, 0.0, force);
            let arm = at - origin;
            let tau = Vector3::new(arm.x, arm.y, 0.0).cross(&f);
            let (f, tau) = (rot.inverse() * f, rot.inverse() * tau);
            Wrench::new(f.x, f.y, f.z, tau.x, tau.y, tau.z)
        };
        // Each sensor's force acts at the point that makes the pair's resultant act at the COP.
        let on_line = h_rear + line * share;
        let (f_front, f_rear) = (ground_force * share, ground_force * (1.0 - share));
        let wrench_front = wrench(f_front, h_front + (cop - on_line), h_front, r_front);
        let wrench_rear = wrench(f_rear, h_rear + (cop - on_line), h_rear, r_rear);
        // Eq 3 on the kinematics already computed (what `KneeTorquePipeline::evaluate` does,
        // without running the forward kinematics a second time), then eqs 4-6.
        let mut joint_torques = [0.0; NQ];
        model.gravity_torque(&mut self.data, &gravity_base, &mut joint_torques)?;
        model.subtract_contact_torque(&self.data, self.front, &wrench_front, &mut joint_torques)?;
        model.subtract_contact_torque(&self.data, self.rear, &wrench_rear, &mut joint_torques)?;
        let sign = self.pipeline.flexion_sign();
        let flexion = sign * q[self.pipeline.knee_index()];
        let tau_kf = -sign * joint_torques[self.pipeline.knee_index()];
        let moment_arm = self.pipeline.moment_arm().at_rad(flexion).map_err(PipelineError::from)?;
        let tau_d = device_torque(cable_force, moment_arm);
        let knee = KneeState { flexion, tau_kf, moment_arm, tau_d, tau_hat: internal_knee_torque(tau_kf, tau_d) };
        Ok(BodyState {
            q,
            gravity_base,
            link_orientations,
            wrench_front,
            wrench_rear,
            ground_force,
            knee,
            joint_torques,
        })
    }

    /// The knee quantities of eqs 4-6 for a new cable force, keeping the last eq 3 result
    /// (the cable does not change the ground reaction: its forces are internal to the leg).
    pub fn with_cable_force(&self, state: &KneeState, cable_force: f64) -> KneeState {
        let tau_d = cable_force * state.moment_arm;
        KneeState { tau_d, tau_hat: state.tau_kf - tau_d, ..*state }
    }
}
