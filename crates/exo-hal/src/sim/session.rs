//! A minimal closed loop on the simulator: the sensing of Sec. II-A (IMUs -> q and gravity,
//! eq 1; FT sensors and load cell -> eqs 3-6, [`KneeTorquePipeline`]), an assistance law chosen
//! by the caller at the control rate (100 Hz in the paper), and the 1 kHz force loop of Fig. 6
//! ([`ForceController`], the same code the device runs) commanding the drive's position loop.
//! The force loop gets the tendon path's rate as feedforward, `-L_a(theta) dtheta/dt` (eq 5),
//! with `dtheta/dt` from the control ticks' knee angles (smoothed over 30 ms).
//!
//! It drives the simulated devices only through the device traits, as the runtime will. It is
//! the harness of the simulator's experiments, benchmarks and recordings, not the runtime: it
//! has no supervisor beyond a safe fallback (on any sensor error or stale reading the force
//! reference drops to the pretension and the error is counted; a load cell or drive error
//! skips that period's command, so the drive holds its last set-point).

use core::time::Duration;

use exo_core::force_control::{ForceControlError, ForceControlSettings, ForceController};
use exo_core::imu::{EulerYpr, ImuError, ImuJointEstimator, ImuLayout};
use exo_core::pipeline::{KneeState, KneeTorquePipeline, PipelineConfig, PipelineError, PipelineInput};

use super::motion::CALIBRATION_STANCE_S;
use super::{DT, SimDevices, SimError, Simulator, Truth};
use crate::{ActuatorCommand, Clock, LoadCell, OrientationSensor, TendonActuator, WrenchSensor};

/// Why a session could not be set up.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SessionError {
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The IMU estimator (layout or calibration).
    #[error("IMU joint estimator: {0}")]
    Imu(#[from] ImuError),
    /// The knee pipeline.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// The force controller's settings.
    #[error(transparent)]
    ForceControl(#[from] ForceControlError),
    /// A sensor failed during calibration.
    #[error("calibration: {0}")]
    Calibration(String),
    /// A setting out of range.
    #[error("session setting {name} must be {expected}, got {value}")]
    InvalidSetting {
        /// The field of [`SessionSettings`].
        name: &'static str,
        /// The value.
        value: f64,
        /// Its domain.
        expected: &'static str,
    },
}

/// Rates and limits of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionSettings {
    /// Control (assistance-law) period in 1 ms steps. Default 10 (100 Hz, the paper's MFAC
    /// rate); 5 matches the 200 Hz sensors (what a recording uses).
    pub control_divisor: u32,
    /// The 1 kHz force loop's gains and limits.
    pub force_control: ForceControlSettings,
    /// The pretension, and the force reference on any fault, N. Default 5.
    pub pretension: f64,
    /// Readings older than this are stale. Default 20 ms.
    pub max_age: Duration,
    /// Feed the tendon path's rate forward to the force loop. Default true.
    pub velocity_feedforward: bool,
}

impl Default for SessionSettings {
    fn default() -> Self {
        Self {
            control_divisor: 10,
            force_control: ForceControlSettings::default(),
            pretension: 5.0,
            max_age: Duration::from_millis(20),
            velocity_feedforward: true,
        }
    }
}

/// What the assistance law sees each control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// Simulated time, s.
    pub time: f64,
    /// Knee state from the sensors (eqs 3-6).
    pub knee: KneeState,
    /// The previous force reference, N.
    pub f_prev: f64,
}

/// The result of one control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlTick {
    /// Time of the tick, s.
    pub time: f64,
    /// Knee state from the sensors; `None` when a sensor failed.
    pub knee: Option<KneeState>,
    /// The force reference handed to the force loop, N.
    pub f_ref: f64,
}

/// The simulator with the sensing, a law and the force loop around it.
#[derive(Debug)]
pub struct Session {
    sim: Simulator,
    devices: SimDevices,
    estimator: ImuJointEstimator,
    pipeline: KneeTorquePipeline,
    force: ForceController,
    settings: SessionSettings,
    q: [f64; super::body::NQ],
    f_ref: f64,
    /// Set-point velocity feedforward for the force loop, m/s.
    velocity_ff: f64,
    /// Knee flexion and its smoothed rate at the last good control tick.
    last_flexion: Option<(f64, f64)>,
    last_tick: Option<ControlTick>,
    sensor_errors: u64,
    actuator_errors: u64,
}

impl Session {
    /// Wraps `sim` (fresh, at t = 0): builds the IMU estimator and the knee pipeline on the
    /// subject's model, and calibrates the IMUs over the plan's upright stance (0.2-0.9 s), with
    /// the force loop holding the pretension meanwhile.
    pub fn new(sim: Simulator, settings: SessionSettings) -> Result<Self, SessionError> {
        if !(1..=1000).contains(&settings.control_divisor) {
            return Err(SessionError::InvalidSetting {
                name: "control_divisor",
                value: f64::from(settings.control_divisor),
                expected: "in 1..=1000 steps",
            });
        }
        if !(settings.pretension.is_finite() && settings.pretension >= 0.0) {
            return Err(SessionError::InvalidSetting {
                name: "pretension",
                value: settings.pretension,
                expected: "finite and >= 0 N",
            });
        }
        let model = sim.model().clone();
        let estimator = ImuJointEstimator::new(&model, &ImuLayout::exo_muscle())?;
        let config = PipelineConfig { moment_arm: sim.config().moment_arm, ..PipelineConfig::default() };
        let pipeline = KneeTorquePipeline::new(model, &config)?;
        let force = ForceController::new(settings.force_control)?;
        let devices = sim.devices();
        let mut session = Self {
            sim,
            devices,
            estimator,
            pipeline,
            force,
            settings,
            q: [0.0; super::body::NQ],
            f_ref: settings.pretension,
            velocity_ff: 0.0,
            last_flexion: None,
            last_tick: None,
            sensor_errors: 0,
            actuator_errors: 0,
        };
        session.calibrate()?;
        Ok(session)
    }

    fn calibrate(&mut self) -> Result<(), SessionError> {
        let mut samples: Vec<[EulerYpr; 4]> = Vec::new();
        let end = CALIBRATION_STANCE_S - 0.1;
        while self.sim.truth().time < end {
            self.force_loop();
            let truth = self.sim.step()?;
            if truth.sensors_sampled && truth.time >= 0.2 {
                let mut reading = [EulerYpr::default(); 4];
                for (r, imu) in reading.iter_mut().zip(self.devices.imus.iter_mut()) {
                    *r = imu.read_orientation().map_err(|e| SessionError::Calibration(e.to_string()))?.value;
                }
                samples.push(reading);
            }
        }
        self.estimator.calibrate_average(&samples)?;
        Ok(())
    }

    /// The simulator.
    pub fn sim(&self) -> &Simulator {
        &self.sim
    }

    /// The simulator, mutably (e.g. to [`Simulator::request_stop`]).
    pub fn sim_mut(&mut self) -> &mut Simulator {
        &mut self.sim
    }

    /// The last control tick.
    pub fn last_tick(&self) -> Option<&ControlTick> {
        self.last_tick.as_ref()
    }

    /// Control ticks whose sensors failed or were stale.
    pub fn sensor_errors(&self) -> u64 {
        self.sensor_errors
    }

    /// Force-loop periods skipped for a load cell, drive or controller error.
    pub fn actuator_errors(&self) -> u64 {
        self.actuator_errors
    }

    /// The knee state of the sensors now (eqs 1, 3-6), through the traits.
    fn sense(&mut self) -> Option<KneeState> {
        let now = self.devices.clock.now();
        let max_age = self.settings.max_age;
        let mut readings = [EulerYpr::default(); 4];
        for (r, imu) in readings.iter_mut().zip(self.devices.imus.iter_mut()) {
            *r = imu.read_fresh(now, max_age).ok()?.value;
        }
        let gravity_base = self.estimator.estimate(&readings, &mut self.q).ok()?;
        let wrench_front = self.devices.wrench_front.read_fresh(now, max_age).ok()?.value;
        let wrench_rear = self.devices.wrench_rear.read_fresh(now, max_age).ok()?.value;
        let cable_force = if self.sim.config().device_worn {
            self.devices.load_cell.read_fresh(now, max_age).ok()?.value
        } else {
            0.0
        };
        let input = PipelineInput { q: &self.q, gravity_base, wrench_front, wrench_rear, cable_force };
        self.pipeline.evaluate(&input).ok()
    }

    /// One period of the 1 kHz force loop, through the traits.
    fn force_loop(&mut self) {
        if !self.sim.config().device_worn {
            return;
        }
        let now = self.devices.clock.now();
        let max_age = self.settings.max_age;
        let measured = self.devices.load_cell.read_fresh(now, max_age);
        let state = self.devices.actuator.state();
        let (Ok(force), Ok(state)) = (measured, state) else {
            self.actuator_errors += 1;
            return;
        };
        if !state.value.faults.is_empty() {
            self.actuator_errors += 1;
            return;
        }
        let command = self
            .force
            .step_with_feedforward(self.f_ref, force.value, state.value.position, self.velocity_ff, DT)
            .ok()
            .and_then(|c| ActuatorCommand::position(c.position));
        match command {
            Some(c) if self.devices.actuator.command(c).is_ok() => {}
            _ => self.actuator_errors += 1,
        }
    }

    /// Advances 1 ms: a control tick (every `control_divisor` steps) with `law` giving the force
    /// reference, one force-loop period, one simulator step. Allocation-free.
    pub fn step<L: FnMut(&ControlInput) -> f64>(&mut self, law: &mut L) -> Result<&Truth, SessionError> {
        let tick = (self.sim.truth().time / DT).round() as u64;
        if tick.is_multiple_of(u64::from(self.settings.control_divisor)) {
            let time = self.sim.truth().time;
            let knee = self.sense();
            self.feedforward(knee.as_ref());
            self.f_ref = match &knee {
                Some(knee) => {
                    let f = law(&ControlInput { time, knee: *knee, f_prev: self.f_ref });
                    if f.is_finite() { f } else { self.settings.pretension }
                }
                None => {
                    self.sensor_errors += 1;
                    self.settings.pretension
                }
            };
            self.last_tick = Some(ControlTick { time, knee, f_ref: self.f_ref });
        }
        self.force_loop();
        Ok(self.sim.step()?)
    }

    /// Updates the force loop's feedforward from the knee's flexion rate.
    fn feedforward(&mut self, knee: Option<&KneeState>) {
        let period = DT * f64::from(self.settings.control_divisor);
        let Some(knee) = knee.filter(|_| self.settings.velocity_feedforward) else {
            self.velocity_ff = 0.0;
            self.last_flexion = None;
            return;
        };
        let rate = match self.last_flexion {
            Some((previous, smoothed)) => {
                let alpha = period / (period + 0.03);
                smoothed + alpha * ((knee.flexion - previous) / period - smoothed)
            }
            None => 0.0,
        };
        self.last_flexion = Some((knee.flexion, rate));
        self.velocity_ff = -knee.moment_arm * rate;
    }

    /// The force reference in use, N.
    pub fn f_ref(&self) -> f64 {
        self.f_ref
    }
}

/// The paper's baseline of Sec. III-C as a closure: compensate `fraction` of the knee torque,
/// `F = fraction tau_kf / L_a(theta)` (eq 30 with constant p), within `[f_min, f_max]` and at
/// most `df_max` change per control tick (eq 26's limits).
pub fn constant_fraction(fraction: f64, f_min: f64, f_max: f64, df_max: f64) -> impl FnMut(&ControlInput) -> f64 {
    move |input: &ControlInput| {
        let target = (fraction * input.knee.tau_kf / input.knee.moment_arm).clamp(f_min, f_max);
        let prev = input.f_prev.clamp(f_min, f_max);
        target.clamp(prev - df_max, prev + df_max)
    }
}
