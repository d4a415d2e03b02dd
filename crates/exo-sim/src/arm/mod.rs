//! The upper-limb exoskeleton of Ali & Tokhi (`upper-limb-extended-fuzzy.md`) beside a human
//! arm, as a deterministic simulated system.
//!
//! | part | implements | module |
//! |---|---|---|
//! | arm + exoskeleton, 4 joints `theta_1 .. theta_4` | Sec. 2.1-2.2, Fig. 1, 3 (de Leva for Table 1) | [`model`] |
//! | the human: fuzzy PD, torque limits, strength | Sec. 2.5, Tables 6, 8, 9 | [`human`] |
//! | desired shoulder flexion | Fig. 11 | [`trajectory`] |
//! | the exoskeleton's PID and extended fuzzy controllers | Sec. 2.4-2.6, Figs. 8-10, Tables 6-7 | [`control`] |
//! | one trial: a condition, a law, RMSE, MAE, MAT | Sec. 3, eqs 8-10, Tables 9, 12-13 | [`experiment`] |
//! | a fatiguing human over repeated cycles | Sec. 4's future work, eq 8 of the MFAC paper | [`experiment::run_fatigue_trial`] |
//! | plant and integrator | M(q) a + b(q, v) = tau_h + tau_exo - B v | [`ArmSim`] |
//!
//! One [`ArmSim::step`] advances [`DT`] = 1 ms (1 kHz):
//!
//! ```text
//! state (t_k, q_k, v_k), desired q_d(t_k)
//!   --> human fuzzy PD (Sec. 2.5) --> tau_h, held over the step (a 1 kHz controller)
//!   --> tau = tau_h + tau_exo (the caller's exoskeleton torque, held too)
//!   --> classic RK4 on  q' = v,  v' = ABA(q, v, tau - B v)   (exo-core's articulated-body
//!       algorithm; B the joint viscous damping, part of the plant, so evaluated at every stage)
//!   --> state (t_{k+1}, q_{k+1}, v_{k+1}), desired at t_{k+1}
//! ```
//!
//! RK4 rather than semi-implicit Euler: the four ABA calls cost microseconds, and its energy
//! error is small enough (far below 1e-6 J over seconds at 1 kHz) that the tests can hold the
//! model to conservation of energy. Time is `k * DT` from the step count, not a running sum.
//!
//! Gravity is a vector in the base (shoulder) frame, default `+9.81 x_0` (the arm hangs along
//! `x_0` at q = 0). The dynamics are exo-core's ([`LegModel::forward_dynamics`]) on the URDF of
//! [`model`]; this module writes no dynamics of its own.
//!
//! After [`ArmSim::new`], stepping allocates nothing, and the same settings give the same run
//! bit for bit (there is no randomness). Bad exoskeleton torques and failures are statuses in
//! the [`ArmState`] ([`StepStatus`]), not panics.

pub mod control;
pub mod experiment;
pub mod human;
pub mod model;
pub mod trajectory;

use nalgebra::Vector3;

use exo_core::dh::DhError;
use exo_core::dynamics::{DynamicsData, DynamicsError};
use exo_core::kinematics::{KinematicsData, KinematicsError};
use exo_core::model::{LegModel, ModelError};
use exo_core::scaling::SubjectBody;
use exo_fuzzy::FuzzyError;

pub use human::{Condition, FuzzyPdGains, HumanController, HumanInput, HumanSettings, TABLE_8, TorqueLimits};
pub use model::{ArmModel, DeLevaArmSegment, ExoLinks, JOINT_NAMES};
pub use trajectory::{FIG_11_DURATION, FlexionTrajectory, Setpoint};

/// The step, s (1 kHz).
pub const DT: f64 = 1e-3;

/// Number of joints.
pub const NQ: usize = 4;

/// Index of the shoulder flexion-extension joint `theta_3`.
pub const FLEXION: usize = 2;

/// Default joint viscous damping `[theta_1 .. theta_4]`, N m s/rad: our choice, in the range of
/// passive viscosities reported for the human shoulder and elbow (0.1 to 1 N m s/rad) plus the
/// exoskeleton's bearings; the paper gives none.
pub const DEFAULT_DAMPING: [f64; 4] = [0.5, 0.5, 0.5, 0.3];

/// Why an arm simulation could not be built (or a human step was refused).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// A setting out of range.
    #[error("arm setting {name} must be {expected}, got {value}")]
    InvalidSetting {
        /// The field.
        name: &'static str,
        /// The value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
    /// The DH chain of the segment lengths.
    #[error(transparent)]
    Dh(#[from] DhError),
    /// The generated URDF does not compile (a bug if it happens).
    #[error("arm URDF: {0}")]
    Model(#[from] ModelError),
    /// The fuzzy system (construction, or a non-finite input).
    #[error("human fuzzy PD: {0}")]
    Fuzzy(#[from] FuzzyError),
    /// The dynamics.
    #[error(transparent)]
    Dynamics(#[from] DynamicsError),
    /// The kinematics.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
}

/// Everything a run depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSettings {
    /// The subject. Default [`SubjectBody::TEMPLATE`] (1.75 m, 75 kg), the knee model's.
    pub body: SubjectBody,
    /// The exoskeleton's links. Default [`ExoLinks::default`].
    pub exo: ExoLinks,
    /// Joint viscous damping, N m s/rad, each >= 0. Default [`DEFAULT_DAMPING`].
    pub damping: [f64; 4],
    /// Gravity in the base frame, m/s^2. Default `[9.81, 0, 0]`.
    pub gravity_base: Vector3<f64>,
    /// The human. Default [`HumanSettings::default`] (full strength).
    pub human: HumanSettings,
    /// The desired shoulder flexion. Default [`FlexionTrajectory::default`].
    pub trajectory: FlexionTrajectory,
    /// Desired angles of the joints other than [`FLEXION`] (held), rad. Default zeros: the arm
    /// straight, in the plane of flexion.
    pub hold: [f64; 4],
    /// Joint angles at t = 0, rad. Default zeros (on the trajectory's start).
    pub initial_q: [f64; 4],
    /// Joint rates at t = 0, rad/s. Default zeros.
    pub initial_v: [f64; 4],
}

impl Default for ArmSettings {
    fn default() -> Self {
        Self {
            body: SubjectBody::TEMPLATE,
            exo: ExoLinks::default(),
            damping: DEFAULT_DAMPING,
            gravity_base: Vector3::new(9.81, 0.0, 0.0),
            human: HumanSettings::default(),
            trajectory: FlexionTrajectory::default(),
            hold: [0.0; 4],
            initial_q: [0.0; 4],
            initial_v: [0.0; 4],
        }
    }
}

impl ArmSettings {
    /// The defaults for one condition of Table 9.
    pub fn for_condition(condition: Condition) -> Self {
        Self { human: HumanSettings::for_condition(condition), ..Self::default() }
    }

    fn validate(&self) -> Result<(), ArmError> {
        // By joint: damping, hold, initial_q, initial_v.
        const NAMES: [[&str; 4]; NQ] = [
            ["damping[0]", "hold[0]", "initial_q[0]", "initial_v[0]"],
            ["damping[1]", "hold[1]", "initial_q[1]", "initial_v[1]"],
            ["damping[2]", "hold[2]", "initial_q[2]", "initial_v[2]"],
            ["damping[3]", "hold[3]", "initial_q[3]", "initial_v[3]"],
        ];
        for (i, names) in NAMES.iter().enumerate() {
            let d = self.damping[i];
            if !(d.is_finite() && (0.0..=100.0).contains(&d)) {
                return Err(ArmError::InvalidSetting { name: names[0], value: d, expected: "in [0, 100]" });
            }
            for (k, value) in [(1, self.hold[i]), (2, self.initial_q[i])] {
                if !(value.is_finite() && value.abs() <= core::f64::consts::PI) {
                    return Err(ArmError::InvalidSetting { name: names[k], value, expected: "within +-pi rad" });
                }
            }
            let v = self.initial_v[i];
            if !(v.is_finite() && v.abs() <= 50.0) {
                return Err(ArmError::InvalidSetting { name: names[3], value: v, expected: "within +-50 rad/s" });
            }
        }
        for (name, g) in [("gravity_base.x", self.gravity_base.x), ("gravity_base.y", self.gravity_base.y)]
            .into_iter()
            .chain([("gravity_base.z", self.gravity_base.z)])
        {
            if !(g.is_finite() && g.abs() <= 100.0) {
                return Err(ArmError::InvalidSetting { name, value: g, expected: "within +-100 m/s^2" });
            }
        }
        self.trajectory.validate()
    }
}

/// How the last step went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepStatus {
    /// The state advanced.
    Advanced,
    /// The exoskeleton torque of `joint` was NaN or infinite: the state did not advance.
    RejectedExoTorque {
        /// Joint index.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// The simulation is halted at the last good state; further steps do nothing.
    Halted(HaltCause),
}

/// Why a simulation halted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HaltCause {
    /// The dynamics failed (the state or torques so large that the products overflow).
    Dynamics(DynamicsError),
    /// The human law refused the state (not finite).
    Human,
}

/// The simulation's state after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// Simulated time, s.
    pub time: f64,
    /// Joint angles, rad, in [`JOINT_NAMES`] order.
    pub q: [f64; 4],
    /// Joint rates, rad/s.
    pub v: [f64; 4],
    /// Desired joint angles at `time`, rad.
    pub q_desired: [f64; 4],
    /// Desired joint rates at `time`, rad/s.
    pub v_desired: [f64; 4],
    /// The human's torques over the step that ended at `time`, N m (zero at t = 0).
    pub human_torque: [f64; 4],
    /// The exoskeleton's torques over that step, N m.
    pub exo_torque: [f64; 4],
    /// How the step went.
    pub status: StepStatus,
}

impl ArmState {
    /// Tracking error `q - q_desired` of the shoulder flexion, rad (the paper's `theta_e` sign).
    pub fn flexion_error(&self) -> f64 {
        self.q[FLEXION] - self.q_desired[FLEXION]
    }
}

/// The arm, the exoskeleton and the human, stepped at 1 kHz.
#[derive(Debug, Clone)]
pub struct ArmSim {
    settings: ArmSettings,
    arm: ArmModel,
    dynamics: DynamicsData,
    kinematics: KinematicsData,
    human: HumanController,
    tick: u64,
    state: ArmState,
}

impl ArmSim {
    /// Validates `settings`, builds and compiles the model and the human, and sets the state at
    /// t = 0. The only allocations of the simulation.
    pub fn new(settings: ArmSettings) -> Result<Self, ArmError> {
        settings.validate()?;
        let arm = ArmModel::new(&settings.body, &settings.exo)?;
        let dynamics = DynamicsData::new(arm.model());
        let kinematics = KinematicsData::new(arm.model());
        let human = HumanController::new(settings.human)?;
        let (q_desired, v_desired) = desired(&settings, 0.0);
        let state = ArmState {
            time: 0.0,
            q: settings.initial_q,
            v: settings.initial_v,
            q_desired,
            v_desired,
            human_torque: [0.0; 4],
            exo_torque: [0.0; 4],
            status: StepStatus::Advanced,
        };
        Ok(Self { settings, arm, dynamics, kinematics, human, tick: 0, state })
    }

    /// The settings.
    pub fn settings(&self) -> &ArmSettings {
        &self.settings
    }

    /// The arm model.
    pub fn arm(&self) -> &ArmModel {
        &self.arm
    }

    /// The compiled model.
    pub fn model(&self) -> &LegModel {
        self.arm.model()
    }

    /// The state after the last step.
    pub fn state(&self) -> &ArmState {
        &self.state
    }

    /// The human's strength of `joint` from the next step on ([`HumanController::set_strength`]).
    pub fn set_human_strength(&mut self, joint: usize, strength: f64) -> Result<(), ArmError> {
        self.human.set_strength(joint, strength)
    }

    /// The human's law.
    pub fn human(&self) -> &HumanController {
        &self.human
    }

    /// Advances [`DT`] with the exoskeleton's joint torques `exo_torque` (N m, held over the
    /// step) added to the human's. Allocation-free; see [`StepStatus`] for what can go wrong.
    pub fn step(&mut self, exo_torque: [f64; 4]) -> &ArmState {
        if let StepStatus::Halted(_) = self.state.status {
            return &self.state;
        }
        if let Some(joint) = exo_torque.iter().position(|t| !t.is_finite()) {
            self.state.status = StepStatus::RejectedExoTorque { joint, value: exo_torque[joint] };
            return &self.state;
        }
        let input = HumanInput { q: self.state.q, q_desired: self.state.q_desired };
        let human = match self.human.step(&input, DT) {
            Ok(tau) => tau,
            // The state is finite (the dynamics check their results), so only a bug gets here;
            // halting keeps the last good state.
            Err(_) => {
                self.state.status = StepStatus::Halted(HaltCause::Human);
                return &self.state;
            }
        };
        let mut tau = [0.0; 4];
        for i in 0..NQ {
            tau[i] = human[i] + exo_torque[i];
        }
        match self.rk4(&tau) {
            Ok((q, v)) => {
                self.tick += 1;
                let time = self.tick as f64 * DT;
                let (q_desired, v_desired) = desired(&self.settings, time);
                self.state = ArmState {
                    time,
                    q,
                    v,
                    q_desired,
                    v_desired,
                    human_torque: human,
                    exo_torque,
                    status: StepStatus::Advanced,
                };
            }
            Err(e) => self.state.status = StepStatus::Halted(HaltCause::Dynamics(e)),
        }
        &self.state
    }

    /// `q' = v, v' = ABA(q, v, tau - B v)`.
    fn derivative(&mut self, q: &[f64; 4], v: &[f64; 4], tau: &[f64; 4]) -> Result<[f64; 4], DynamicsError> {
        let mut net = [0.0; 4];
        for i in 0..NQ {
            net[i] = tau[i] - self.settings.damping[i] * v[i];
        }
        let mut a = [0.0; 4];
        self.arm.model().forward_dynamics(&mut self.dynamics, q, v, &net, &self.settings.gravity_base, &mut a)?;
        Ok(a)
    }

    /// One classic fourth-order Runge-Kutta step of [`DT`] with `tau` held.
    fn rk4(&mut self, tau: &[f64; 4]) -> Result<([f64; 4], [f64; 4]), DynamicsError> {
        let (q0, v0) = (self.state.q, self.state.v);
        let along = |x: &[f64; 4], dx: &[f64; 4], h: f64| {
            let mut out = *x;
            for (o, d) in out.iter_mut().zip(dx) {
                *o += h * d;
            }
            out
        };
        let h = DT;
        let a1 = self.derivative(&q0, &v0, tau)?;
        let (q2, v2) = (along(&q0, &v0, 0.5 * h), along(&v0, &a1, 0.5 * h));
        let a2 = self.derivative(&q2, &v2, tau)?;
        let (q3, v3) = (along(&q0, &v2, 0.5 * h), along(&v0, &a2, 0.5 * h));
        let a3 = self.derivative(&q3, &v3, tau)?;
        let (q4, v4) = (along(&q0, &v3, h), along(&v0, &a3, h));
        let a4 = self.derivative(&q4, &v4, tau)?;
        let (mut q, mut v) = (q0, v0);
        for i in 0..NQ {
            q[i] += h / 6.0 * (v0[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i]);
            v[i] += h / 6.0 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]);
        }
        Ok((q, v))
    }

    /// Mechanical energy of the current state, J: kinetic `v^T M(q) v / 2` plus the potential
    /// `-sum m_i g . c_i` of every body's centre of mass `c_i` (zero at the shoulder centre).
    /// Allocation-free.
    pub fn mechanical_energy(&mut self) -> Result<f64, ArmError> {
        let (q, v) = (self.state.q, self.state.v);
        let model = self.arm.model();
        let m = model.mass_matrix(&mut self.dynamics, &q)?;
        let mut kinetic = 0.0;
        for i in 0..NQ {
            for j in 0..NQ {
                kinetic += 0.5 * v[i] * m[(i, j)] * v[j];
            }
        }
        model.forward_kinematics(&mut self.kinematics, &q)?;
        let mut potential = 0.0;
        for (i, joint) in model.joints().iter().enumerate() {
            let c = self.kinematics.joint_placement(i).transform_point(&joint.body.com.into());
            potential -= joint.body.mass * self.settings.gravity_base.dot(&c.coords);
        }
        Ok(kinetic + potential)
    }
}

/// The desired angles and rates at `t`: the Fig. 11 flexion, the other joints held.
fn desired(settings: &ArmSettings, t: f64) -> ([f64; 4], [f64; 4]) {
    let mut q = settings.hold;
    let mut v = [0.0; 4];
    let s = settings.trajectory.sample(t);
    q[FLEXION] = s.q;
    v[FLEXION] = s.v;
    (q, v)
}
