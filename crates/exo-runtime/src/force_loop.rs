//! The 1 kHz force-loop tick (Fig. 6 of the MFAC paper): load cell and drive state in,
//! [`ForceController`] (PI on the cable-force error with the tendon path's rate fed forward,
//! eq 5), a position command out. While the supervisor has the motor disabled the drive is
//! commanded off and the controller reset (bumpless restart).
//!
//! The load cell and drive readings of every step are kept for the control tick
//! ([`crate::link::LoopLink`]). A load cell or drive problem (device error, NaN, stale) turns
//! the drive off for that period and is reported as [`fault`] bits, which the next control tick hands to the
//! supervisor (at most one control period later). Allocation-free, never panics.

use core::time::Duration;

use exo_core::force_control::{ForceControlError, ForceControlSettings, ForceController};
use exo_hal::{ActuatorCommand, Clock, LoadCell, TendonActuator};

use exo_mfac::ForceLimits;
use exo_record::fault;

use crate::checks::{Reading, reading_bits};
use crate::link::ForceReadings;
use crate::tick::TickOutput;

/// `[force_loop]`: the 1 kHz PI of Fig. 6 ([`ForceControlSettings`] less the force limit,
/// which is the configuration's `limits.f_max`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceLoopSettings {
    /// Proportional gain, m/N. Default 2.5e-5.
    pub kp: f64,
    /// Integral gain, m/(N s). Default 4e-3.
    pub ki: f64,
    /// Largest lead of the set-point over the measured position, m. Default 0.01.
    pub max_lead: f64,
    /// Drum travel, lower end, m. Default -0.25.
    pub position_min: f64,
    /// Drum travel, upper end, m. Default 0.25.
    pub position_max: f64,
    /// Feed the tendon path's rate forward (eq 5). Default true.
    pub velocity_feedforward: bool,
}

impl Default for ForceLoopSettings {
    fn default() -> Self {
        let c = ForceControlSettings::default();
        Self {
            kp: c.kp,
            ki: c.ki,
            max_lead: c.max_lead,
            position_min: c.position_min,
            position_max: c.position_max,
            velocity_feedforward: true,
        }
    }
}

/// The force loop's period, s.
pub const FORCE_PERIOD: f64 = 1e-3;

/// What one force-loop step did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForceStep {
    /// The position command sent, m (`None`: disabled or skipped).
    pub position: Option<f64>,
    /// The measured force, N (NaN when unreadable).
    pub measured: f64,
    /// Fault bits of this step.
    pub faults: u32,
}

/// The force loop's state.
#[derive(Debug, Clone)]
pub struct ForceLoop {
    controller: ForceController,
    max_age: Duration,
    faults: u32,
    steps: u64,
    readings: ForceReadings,
}

impl ForceLoop {
    /// The loop with the `[force_loop]` gains within `limits`; `max_age` is the staleness
    /// limit of the load cell.
    pub fn new(config: &ForceLoopSettings, limits: &ForceLimits, max_age: Duration) -> Result<Self, ForceControlError> {
        let settings = ForceControlSettings {
            kp: config.kp,
            ki: config.ki,
            max_lead: config.max_lead,
            position_min: config.position_min,
            position_max: config.position_max,
            force_max: limits.f_max(),
        };
        Ok(Self { controller: ForceController::new(settings)?, max_age, faults: 0, steps: 0, readings: ForceReadings::default() })
    }

    /// Fault bits raised since the last call (the control tick takes them).
    pub fn take_faults(&mut self) -> u32 {
        core::mem::take(&mut self.faults)
    }

    /// Steps run.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One 1 kHz step on `clock` with the control tick's latest `output`. The load cell and the
    /// drive are read every step, also while the motor is disabled, so the control tick keeps
    /// watching them ([`Self::readings`]); their ages are judged at the clock's time after the
    /// reads (a real driver stamps what it reads during the read).
    pub fn step<C: Clock, L: LoadCell, A: TendonActuator>(&mut self, clock: &C, load_cell: &mut L, actuator: &mut A, output: &TickOutput) -> ForceStep {
        self.steps += 1;
        let mut step = ForceStep { position: None, measured: f64::NAN, faults: 0 };
        let load = Reading::from_result(load_cell.read_force());
        let drive = Reading::from_result(actuator.state());
        let now = clock.now();
        self.readings = ForceReadings { load_cell: load, actuator: drive };
        if !output.motor_enabled {
            self.controller.reset();
            if actuator.disable().is_err() {
                step.faults |= fault::ACTUATOR;
            }
            self.faults |= step.faults;
            return step;
        }
        let load_bits = reading_bits(&load, now, self.max_age);
        step.faults |= load_bits;
        let force = (load_bits == 0).then_some(load.value);
        // Device error or a stale state (the position stands for the state's freshness).
        let drive_bits = reading_bits(&Reading { value: drive.value.position, timestamp: drive.timestamp, error: drive.error }, now, self.max_age);
        let state = if drive_bits == 0 && drive.value.faults.is_empty() {
            Some(drive.value)
        } else {
            step.faults |= fault::ACTUATOR;
            None
        };
        if let (Some(force), Some(state)) = (force, state) {
            step.measured = force;
            let command = self
                .controller
                .step_with_feedforward(output.force_ref, force, state.position, output.velocity_ff, FORCE_PERIOD)
                .ok()
                .and_then(|c| ActuatorCommand::position(c.position));
            match command {
                Some(c) if actuator.command(c).is_ok() => step.position = Some(c.value()),
                _ => step.faults |= fault::ACTUATOR,
            }
        } else {
            // Without a tension or a drive state the loop cannot follow the reference; a drive
            // holding its last position could tighten the cable as the knee moves: motor off
            // until the readings return (the supervisor faults on the next tick).
            self.controller.reset();
            if actuator.disable().is_err() {
                step.faults |= fault::ACTUATOR;
            }
        }
        self.faults |= step.faults;
        step
    }

    /// The load-cell and drive readings of the last step.
    pub fn readings(&self) -> &ForceReadings {
        &self.readings
    }
}
