#![doc = include_str!("../README.md")]

//! The simulated backend: a virtual human wearing (or not) a virtual Exo-Muscle, behind the same
//! device traits as the hardware, so the controller runs unchanged against it (embassy's
//! `MockDriver` and copper-rs's sim mode: the simulator replaces only sensors and actuators).
//!
//! One [`Simulator::step`] advances 1 ms (the 1 kHz rate of the paper's low-level force loop):
//!
//! 1. the actuator takes the command pending in its port (unless unresponsive);
//! 2. the [`motion`] gives the posture at the end of the step;
//! 3. the [`actuator`] physics runs two sub-steps (2 kHz) with the knee moving;
//! 4. every 5 ms (200 Hz, the paper's kinematics rate) the [`body`] solves the leg's
//!    quasi-static equilibrium and the IMUs and FT sensors are sampled;
//! 5. at the same 200 Hz the subject's true activation follows from the knee's internal torque
//!    (eq 4) with the current cable tension, and true fatigue from eq 8 (exact step over the
//!    held activation); every step one raw EMG sample is drawn from the activation;
//! 6. the load cell and the drive's state are sampled (every step), faults applied, and every
//!    sample published to the device ports with its timestamp.
//!
//! After [`Simulator::new`], stepping allocates nothing (except [`Simulator::request_stop`],
//! which appends the stand-up to a held static squat). The same seed gives the same run, bit
//! for bit: every noise source draws from its own stream of the simulator's PRNG ([`rng`]).

pub mod actuator;
pub mod arm;
pub mod body;
pub mod decimal;
pub mod faults;
pub mod motion;
mod ports;
pub mod population;
pub mod record;
pub mod rng;
pub mod sensors;
mod settings;
pub mod subject;
pub mod wrist;

use core::time::Duration;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use nalgebra::{UnitQuaternion, Vector3};

use exo_core::fatigue::FatigueModel;
use exo_core::imu::EulerYpr;
use exo_core::kinematics::Wrench;
use exo_core::knee::MomentArm;
use exo_core::model::LegModel;
use exo_core::pipeline::{KneeState, PipelineError};
use exo_core::signal::SignalError;

pub use actuator::{ActuatorModel, ActuatorParams, ActuatorTruth};
pub use body::{Body, BodyState};
pub use faults::{
    ActuatorFault, FaultEntry, FaultEntryError, FaultKind, FaultSchedule, FaultSite, FaultTarget, ImuSite, ScheduledFault, SensorFault,
    SensorId,
};
pub use motion::{MotionKind, MotionPlan, Posture};
pub use ports::{SimActuator, SimClock, SimDeviceError, SimDevices, SimImu, SimLoadCell, SimWrenchSensor};
pub use sensors::{ImuNoise, LoadCellSpec, WrenchSpec};
pub use settings::{Pace, SimSettings, SimSettingsError, SubjectChoice, TEMPLATE_URDF};
pub use subject::{ActivationMap, Physiology, Preset, SubjectSpec, subject_stream_seed};

use exo_hal::{ActuatorState, ErrorKind, Stamped};
use faults::MAX_DELAY;
use ports::{Ports, SensorPort};
use rng::{OrnsteinUhlenbeck, Rng};
use sensors::{EmgSynth, ImuModel, LoadCellModel, WrenchModel};

/// The simulator's base period: 1 ms (the force loop's 1 kHz).
pub const BASE_PERIOD: Duration = Duration::from_millis(1);
/// The base period in seconds.
pub const DT: f64 = 1e-3;

/// Why a simulator could not be built or stepped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The subject.
    #[error(transparent)]
    Subject(#[from] subject::SubjectError),
    /// The leg model.
    #[error(transparent)]
    Body(#[from] body::BodyError),
    /// The fault schedule.
    #[error(transparent)]
    Faults(#[from] faults::FaultError),
    /// The EMG filter design (a bug if it happens).
    #[error("EMG synthesis: {0}")]
    Signal(#[from] SignalError),
    /// The statics failed (a bug if it happens: the inputs are the simulator's own).
    #[error("leg statics: {0}")]
    Statics(#[from] PipelineError),
    /// A configuration value out of range.
    #[error("simulator setting {name} must be {expected}, got {value}")]
    InvalidSetting {
        /// The field of [`SimConfig`] (or of a part of it).
        name: &'static str,
        /// The value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
}

/// Everything a run depends on.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The subject.
    pub subject: SubjectSpec,
    /// The template leg URDF (`tests/fixtures/lower_limb.urdf`), scaled to the subject.
    pub template_urdf: String,
    /// The motion.
    pub motion: MotionKind,
    /// The seed of every random choice (motion variation, noise, mounts, heading), mixed with
    /// the subject's id ([`SubjectSpec::stream_seed`]).
    pub seed: u64,
    /// Whether the Exo-Muscle is worn (its mass on the leg, its tendon on the knee).
    pub device_worn: bool,
    /// IMU error model. Default [`ImuNoise::VN100`].
    pub imu_noise: ImuNoise,
    /// FT sensors. Default [`WrenchSpec::IT_SHOE`].
    pub wrench: WrenchSpec,
    /// Load cell. Default [`LoadCellSpec::DEFAULT`].
    pub load_cell: LoadCellSpec,
    /// Motor, drum, tendon and drive.
    pub actuator: ActuatorParams,
    /// The tendon's moment arm (eq 5). Default: the paper's.
    pub moment_arm: MomentArm,
    /// IMU and FT sample period in base periods (5: 200 Hz).
    pub sensor_divisor: u32,
    /// Faults by time.
    pub faults: FaultSchedule,
}

impl SimConfig {
    /// A run of `motion` for `subject` on `template_urdf`, device not worn, seed 0, realistic
    /// sensors.
    pub fn new(subject: SubjectSpec, template_urdf: impl Into<String>, motion: MotionKind) -> Self {
        Self {
            subject,
            template_urdf: template_urdf.into(),
            motion,
            seed: 0,
            device_worn: false,
            imu_noise: ImuNoise::VN100,
            wrench: WrenchSpec::IT_SHOE,
            load_cell: LoadCellSpec::DEFAULT,
            actuator: ActuatorParams::default(),
            moment_arm: MomentArm::default(),
            sensor_divisor: 5,
            faults: FaultSchedule::new(),
        }
    }

    fn validate(&self) -> Result<(), SimError> {
        self.subject.validate()?;
        self.faults.validate()?;
        if !(1..=100).contains(&self.sensor_divisor) {
            return Err(SimError::InvalidSetting {
                name: "sensor_divisor",
                value: f64::from(self.sensor_divisor),
                expected: "in 1..=100 base periods",
            });
        }
        let n = &self.imu_noise;
        for (name, v) in [("imu_noise.noise_deg", n.noise_deg), ("imu_noise.drift_tau_s", n.drift_tau_s)]
            .into_iter()
            .chain(n.drift_deg.map(|d| ("imu_noise.drift_deg", d)))
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::InvalidSetting { name, value: v, expected: "finite and >= 0" });
            }
        }
        let w = &self.wrench;
        for (name, v) in [
            ("wrench.force_range", w.force_range),
            ("wrench.torque_range", w.torque_range),
            ("wrench.force_resolution", w.force_resolution),
            ("wrench.torque_resolution", w.torque_resolution),
            ("wrench.force_noise", w.force_noise),
            ("wrench.torque_noise", w.torque_noise),
            ("load_cell.noise", self.load_cell.noise),
            ("load_cell.resolution", self.load_cell.resolution),
            ("load_cell.range", self.load_cell.range),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::InvalidSetting { name, value: v, expected: "finite and >= 0" });
            }
        }
        self.actuator
            .validate()
            .map_err(|(name, value)| SimError::InvalidSetting { name, value, expected: "finite and positive" })?;
        Ok(())
    }
}

/// The simulator's truth after a step (what no sensor shows directly).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Simulated time, s.
    pub time: f64,
    /// The posture.
    pub posture: Posture,
    /// Knee flexion rate, rad/s.
    pub knee_flexion_rate: f64,
    /// The leg's statics at the last sensor sample (q, gravity, wrenches, eq 3).
    pub body: BodyState,
    /// Eqs 4-6 with the current cable tension.
    pub knee: KneeState,
    /// True quadriceps activation M, [0, 1].
    pub activation: f64,
    /// True fatigue index V (eq 8).
    pub fatigue: f64,
    /// The raw EMG sample of this step, uV.
    pub emg_uv: f64,
    /// The actuator (zero when not worn).
    pub actuator: ActuatorTruth,
    /// Whether the IMUs and FT sensors were sampled in this step.
    pub sensors_sampled: bool,
}

/// Values a fault can corrupt.
trait Corruptible: Copy {
    fn nan() -> Self;
    fn spiked(&self, magnitude: f64) -> Self;
}

impl Corruptible for EulerYpr {
    fn nan() -> Self {
        EulerYpr::new(f64::NAN, f64::NAN, f64::NAN)
    }
    fn spiked(&self, magnitude: f64) -> Self {
        let yaw = (self.yaw_deg + magnitude + 180.0).rem_euclid(360.0) - 180.0;
        EulerYpr { yaw_deg: yaw, ..*self }
    }
}

impl Corruptible for Wrench {
    fn nan() -> Self {
        Wrench::repeat(f64::NAN)
    }
    fn spiked(&self, magnitude: f64) -> Self {
        let mut w = *self;
        w[2] += magnitude;
        w
    }
}

impl Corruptible for f64 {
    fn nan() -> Self {
        f64::NAN
    }
    fn spiked(&self, magnitude: f64) -> Self {
        self + magnitude
    }
}

/// Samples kept for late delivery: [`MAX_DELAY`] at the fastest rate (1 kHz), plus one.
const HISTORY: usize = 256;

/// Applies faults between a sensor model and its port.
#[derive(Debug, Clone)]
struct Publisher<T: Copy> {
    id: SensorId,
    history: [Option<Stamped<T>>; HISTORY],
    head: usize,
    /// The last value published without a fault (what a frozen value sticks at).
    last_good: Option<T>,
    /// The value a freeze holds, captured when it started.
    frozen: Option<T>,
}

impl<T: Corruptible> Publisher<T> {
    fn new(id: SensorId) -> Self {
        Self { id, history: [None; HISTORY], head: 0, last_good: None, frozen: None }
    }

    fn publish(&mut self, port: &SensorPort<T>, sample: Stamped<T>, faults: &FaultSchedule) {
        self.head = (self.head + 1) % HISTORY;
        self.history[self.head] = Some(sample);
        let fault = faults.sensor_fault(self.id, sample.timestamp);
        if !matches!(fault, Some(SensorFault::FreezeValue)) {
            self.frozen = None;
        }
        let out = match fault {
            None => Some(sample),
            Some(SensorFault::Timeout | SensorFault::Disconnected) => None,
            Some(SensorFault::NotANumber) => Some(Stamped::new(sample.timestamp, T::nan())),
            Some(SensorFault::FreezeTimestamp) => {
                port.answer(None);
                return;
            }
            Some(SensorFault::FreezeValue) => {
                let held = *self.frozen.get_or_insert(self.last_good.unwrap_or(sample.value));
                Some(Stamped::new(sample.timestamp, held))
            }
            Some(SensorFault::Spike { magnitude }) => Some(Stamped::new(sample.timestamp, sample.value.spiked(magnitude))),
            Some(SensorFault::Late { delay }) => {
                let due = sample.timestamp.saturating_sub(delay.min(MAX_DELAY));
                // Newest sample no later than `due`.
                let mut found = None;
                for k in 0..HISTORY {
                    let i = (self.head + HISTORY - k) % HISTORY;
                    match self.history[i] {
                        Some(s) if s.timestamp <= due => {
                            found = Some(s);
                            break;
                        }
                        Some(_) => {}
                        None => break,
                    }
                }
                found
            }
        };
        match fault.and_then(|f| f.error_kind()) {
            Some(kind) => port.fail(kind),
            None => port.answer(out),
        }
        if fault.is_none() {
            self.last_good = Some(sample.value);
        }
    }
}

/// Streams of the PRNG (fixed, so adding a source never shifts another).
mod stream {
    pub const HEADING: u64 = 1;
    pub const IMU: u64 = 10; // + site
    pub const WRENCH_FRONT: u64 = 20;
    pub const WRENCH_REAR: u64 = 21;
    pub const LOAD_CELL: u64 = 22;
    pub const EMG: u64 = 30;
    pub const ACTIVATION: u64 = 31;
}

/// The simulated human and exoskeleton.
#[derive(Debug)]
pub struct Simulator {
    config: SimConfig,
    ports: Arc<Ports>,
    plan: MotionPlan,
    body: Body,
    activation_map: ActivationMap,
    fatigue: FatigueModel,
    activation_fluctuation: OrnsteinUhlenbeck,
    activation_rng: Rng,
    imus: [ImuModel; 4],
    world_to_ned: UnitQuaternion<f64>,
    wrench_front: WrenchModel,
    wrench_rear: WrenchModel,
    load_cell: LoadCellModel,
    emg: EmgSynth,
    actuator: Option<ActuatorModel>,
    imu_pub: [Publisher<EulerYpr>; 4],
    front_pub: Publisher<Wrench>,
    rear_pub: Publisher<Wrench>,
    load_pub: Publisher<f64>,
    tick: u64,
    theta: f64,
    truth: Truth,
}

impl Simulator {
    /// Builds the subject, the motion, the sensors and (when worn) the actuator, and samples
    /// every sensor once at t = 0.
    pub fn new(config: SimConfig) -> Result<Self, SimError> {
        config.validate()?;
        let spec = &config.subject;
        let seed = spec.stream_seed(config.seed);
        let (model, lambda) = subject::leg_model(&config.template_urdf, &spec.body, config.device_worn)?;
        let device_mass = if config.device_worn { device_link_mass(&config.template_urdf)? } else { 0.0 };
        let body = Body::new(model, spec.body.mass_kg, device_mass)?;
        let activation_map = ActivationMap::new(spec.physiology, lambda);
        let fatigue = FatigueModel::new(activation_map.fatigue_params().map_err(subject::SubjectError::from)?);
        let mut activation_rng = Rng::stream(seed, stream::ACTIVATION);
        let activation_fluctuation =
            spec.physiology.activation_fluctuation(DT * f64::from(config.sensor_divisor), &mut activation_rng);
        let sensor_rate = 1.0 / (DT * f64::from(config.sensor_divisor));
        let imus = ImuSite::ALL.map(|s| ImuModel::new(config.imu_noise, sensor_rate, s == ImuSite::Thigh, Rng::stream(seed, stream::IMU + s as u64)));
        let heading = Rng::stream(seed, stream::HEADING).uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
        let world_to_ned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let emg = EmgSynth::new(spec.physiology.emg_rms_at_mvc_uv, spec.physiology.emg_baseline_uv, 1.0 / DT, Rng::stream(seed, stream::EMG))?;
        let mut plan = MotionPlan::new(config.motion, seed);
        let start = plan.sample(0.0);
        let actuator = config.device_worn.then(|| ActuatorModel::new(config.actuator, config.moment_arm, start.posture.knee_flexion));
        let ports = Arc::new(Ports::new());
        if !config.device_worn {
            ports.load_cell.fail(ErrorKind::Disconnected);
            ports.actuator.state.fail(ErrorKind::Disconnected);
        }
        let mut sim = Self {
            wrench_front: WrenchModel::new(config.wrench, Rng::stream(seed, stream::WRENCH_FRONT)),
            wrench_rear: WrenchModel::new(config.wrench, Rng::stream(seed, stream::WRENCH_REAR)),
            load_cell: LoadCellModel::new(config.load_cell, Rng::stream(seed, stream::LOAD_CELL)),
            config,
            ports,
            plan,
            body,
            activation_map,
            fatigue,
            activation_fluctuation,
            activation_rng,
            imus,
            world_to_ned,
            emg,
            actuator,
            imu_pub: ImuSite::ALL.map(|s| Publisher::new(SensorId::Imu(s))),
            front_pub: Publisher::new(SensorId::WrenchFront),
            rear_pub: Publisher::new(SensorId::WrenchRear),
            load_pub: Publisher::new(SensorId::LoadCell),
            tick: 0,
            theta: start.posture.knee_flexion,
            truth: Truth {
                time: 0.0,
                posture: start.posture,
                knee_flexion_rate: 0.0,
                body: BodyState {
                    q: [0.0; body::NQ],
                    gravity_base: Vector3::zeros(),
                    link_orientations: [UnitQuaternion::identity(); 4],
                    wrench_front: Wrench::zeros(),
                    wrench_rear: Wrench::zeros(),
                    ground_force: 0.0,
                    knee: KneeState::default(),
                    joint_torques: [0.0; body::NQ],
                },
                knee: KneeState::default(),
                activation: 0.0,
                fatigue: 0.0,
                emg_uv: 0.0,
                actuator: ActuatorTruth::default(),
                sensors_sampled: false,
            },
        };
        sim.observe(start.posture, 0.0, true)?;
        Ok(sim)
    }

    /// Handles to the simulated devices (cheap: they share the simulator's ports).
    pub fn devices(&self) -> SimDevices {
        SimDevices::new(&self.ports)
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The subject's leg model (scaled, with the device's mass when worn).
    pub fn model(&self) -> &LegModel {
        self.body.model()
    }

    /// The subject's hidden activation map.
    pub fn activation_map(&self) -> &ActivationMap {
        &self.activation_map
    }

    /// The motion plan.
    pub fn plan(&self) -> &MotionPlan {
        &self.plan
    }

    /// The truth after the last step.
    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    /// Simulated time.
    pub fn time(&self) -> Duration {
        Duration::from_nanos(self.tick.saturating_mul(1_000_000))
    }

    /// Whether the motion is over (a held static squat is never over until released).
    pub fn finished(&self) -> bool {
        !self.plan.is_held() && self.truth.time >= self.plan.duration()
    }

    /// Ends a held static squat now: the subject stands up over 2 s.
    pub fn request_stop(&mut self) {
        self.plan.release(self.truth.time);
    }

    /// Advances 1 ms. Allocation-free.
    pub fn step(&mut self) -> Result<&Truth, SimError> {
        let now_ns = (self.tick + 1).saturating_mul(1_000_000);
        let now = Duration::from_nanos(now_ns);
        let t = now.as_secs_f64();
        let (unresponsive, flags) = self.config.faults.actuator_faults(now);
        let sample = self.plan.sample(t);
        let theta = sample.posture.knee_flexion;
        let mut tension = 0.0;
        if let Some(act) = &mut self.actuator {
            if !unresponsive
                && let Some(command) = self.ports.actuator.pending.take()
            {
                act.set_command(command);
            }
            act.set_faults(flags);
            self.truth.actuator = act.step(DT, self.theta, theta);
            tension = self.truth.actuator.tension;
        }
        self.theta = theta;
        self.tick += 1;
        self.ports.time_ns.store(now_ns, Ordering::Release);
        let sensors = self.tick.is_multiple_of(u64::from(self.config.sensor_divisor));
        self.truth.time = t;
        self.truth.knee_flexion_rate = sample.knee_flexion_rate;
        self.observe(sample.posture, tension, sensors)?;
        if self.actuator.is_some() {
            let a = &self.truth.actuator;
            let state = ActuatorState { position: a.position, velocity: a.velocity, current: a.current, faults: a.faults };
            let port = &self.ports.actuator.state;
            if unresponsive {
                port.fail(ErrorKind::Timeout);
            } else {
                port.answer(Some(Stamped::new(now, state)));
            }
            let reading = self.load_cell.sample(tension);
            self.load_pub.publish(&self.ports.load_cell, Stamped::new(now, reading), &self.config.faults);
        }
        Ok(&self.truth)
    }

    /// Physiology and sensors for the posture at the current time.
    fn observe(&mut self, posture: Posture, tension: f64, sample_sensors: bool) -> Result<(), SimError> {
        let now = Duration::from_nanos(self.tick.saturating_mul(1_000_000));
        self.truth.posture = posture;
        self.truth.sensors_sampled = sample_sensors;
        if sample_sensors {
            self.truth.body = self.body.evaluate(&posture, tension)?;
        }
        let knee = self.body.with_cable_force(&self.truth.body.knee, tension);
        self.truth.knee = knee;
        if sample_sensors {
            // Activation and fatigue at the sensor rate: activation changes far slower than
            // 100 Hz, and eq 8's exact step is exact for the activation held over the period.
            let period = DT * f64::from(self.config.sensor_divisor);
            let v = if self.tick > 0 {
                // The held activation is finite and in [0, 1] and the period > 0: cannot fail.
                self.fatigue.step(self.truth.activation, period).unwrap_or(self.fatigue.v())
            } else {
                self.fatigue.v()
            };
            self.truth.fatigue = v;
            let fluctuation = self.activation_fluctuation.step(&mut self.activation_rng);
            let drive = self.activation_map.activation(knee.tau_hat, posture.knee_flexion, self.truth.knee_flexion_rate, v);
            self.truth.activation = subject::fluctuated(drive, fluctuation);
        }
        self.truth.emg_uv = self.emg.sample(self.truth.activation);
        if sample_sensors {
            let faults = &self.config.faults;
            for (k, imu) in self.imus.iter_mut().enumerate() {
                let reading = imu.sample(&self.truth.body.link_orientations[k], &self.world_to_ned);
                self.imu_pub[k].publish(&self.ports.imus[k], Stamped::new(now, reading), faults);
            }
            let front = self.wrench_front.sample(&self.truth.body.wrench_front);
            self.front_pub.publish(&self.ports.wrench_front, Stamped::new(now, front), faults);
            let rear = self.wrench_rear.sample(&self.truth.body.wrench_rear);
            self.rear_pub.publish(&self.ports.wrench_rear, Stamped::new(now, rear), faults);
        }
        Ok(())
    }

    /// Steps until the simulated time reaches `t` (s) or the motion ends.
    pub fn run_until(&mut self, t: f64) -> Result<(), SimError> {
        while self.truth.time + 0.5 * DT < t && !self.finished() {
            self.step()?;
        }
        Ok(())
    }
}

/// The mass the worn device adds: the template's `knee_device` link (hardware: not scaled with
/// the subject).
fn device_link_mass(template_urdf: &str) -> Result<f64, SimError> {
    exo_core::model::check_urdf_text(template_urdf).map_err(|e| subject::SubjectError::Template(e.to_string()))?;
    let robot = urdf_rs::read_from_string(template_urdf).map_err(|e| subject::SubjectError::Template(e.to_string()))?;
    robot
        .links
        .iter()
        .find(|l| l.name == subject::DEVICE_LINK)
        .map(|l| l.inertial.mass.value)
        .ok_or_else(|| subject::SubjectError::MissingDeviceLink { link: subject::DEVICE_LINK.to_owned() }.into())
}
