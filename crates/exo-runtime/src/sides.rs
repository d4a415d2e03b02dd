//! The two sides of the controller and the simulated device they drive:
//!
//! - [`ControlSide`], the 100 Hz tick's thread: reads the IMUs and shoe sensors through the
//!   device traits, takes the force loop's load-cell and drive readings and fault bits from the
//!   [`LoopLink`], runs [`ControlTick`] (supervisor requests and IPC commands are applied
//!   between ticks) and publishes F_ref on the link;
//! - [`ForceSide`], the 1 kHz force loop's thread: owns the load cell and the drive, steps
//!   [`ForceLoop`] on the latest F_ref, publishes its readings and faults;
//! - [`SimController`]: both sides and the simulator in lock-step on one thread, 1 ms at a time
//!   (force loop, control tick every 10th step, simulator), which makes a run deterministic and
//!   replayable; [`SimController::into_parts`] hands the sides to the two-thread executor of
//!   [`crate::runner`].
//!
//! No equation of its own.

use core::time::Duration;

use std::time::Instant;

use exo_gpr::AnyModel;
use exo_hal::{Clock, LoadCell, OrientationSensor, TendonActuator, WrenchSensor};
use exo_ipc::{Command, Refusal, RefusalReason, Reply};
use exo_mfac::ForceLimits;
use exo_record::{SupervisorCode, TickRecord, fault};
use exo_sim::{SimActuator, SimClock, SimImu, SimLoadCell, SimWrenchSensor, Simulator};

use crate::checks::{Reading, SensorFrame};
use crate::config::{Config, LegSource};
use crate::force_loop::ForceLoop;
use crate::link::{ForceReadings, LoopLink};
use crate::supervisor::{PostureProblem, Request, ResetRefused};
use crate::tick::{ControlTick, FORCE_STEPS_PER_TICK, SettingRefused, TickOutput};

/// Why a controller could not be built or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControllerError {
    /// The configuration.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The simulator.
    #[error("simulator: {0}")]
    Sim(#[from] exo_sim::SimError),
    /// The configuration has no simulated device to build.
    #[error("the configuration has no [sim] section")]
    NoSim,
    /// The configuration has no real devices to open.
    #[error("the configuration has no [hardware] section")]
    NoHardware,
    /// The pace asked for is not one this device has.
    #[error("pace: {0}")]
    Pace(&'static str),
    /// Devices of `[hardware]` that did not answer at start-up, each with its port and what to
    /// check.
    #[error("{}", device_errors(.0))]
    Devices(Vec<crate::hardware::IdentifyError>),
    /// The leg model.
    #[error("subject.urdf: {0}")]
    Model(#[from] exo_core::model::ModelError),
    /// The GPR model file.
    #[error("subject.gpr_model {}: {source}", path.display())]
    GprModel {
        /// The file.
        path: std::path::PathBuf,
        /// Why it cannot be used.
        #[source]
        source: exo_gpr::ModelFileError,
    },
    /// The tick.
    #[error(transparent)]
    Tick(#[from] crate::tick::TickError),
    /// The force loop's settings.
    #[error("force_loop: {0}")]
    ForceLoop(#[from] exo_core::force_control::ForceControlError),
    /// The log.
    #[error("logging: {0}")]
    Log(#[from] exo_log::LogError),
    /// IPC.
    #[error("ipc: {0}")]
    Ipc(#[from] exo_ipc::IpcError),
    /// The live Foxglove server (`[foxglove]`).
    #[error("foxglove: {0}")]
    Foxglove(#[from] exo_foxglove::FoxgloveError),
    /// A thread of the executor could not be started or died.
    #[error("{0}")]
    Thread(&'static str),
    /// A file of the run (replay input, timing report) could not be used.
    #[error("{}: {reason}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

fn device_errors(errors: &[crate::hardware::IdentifyError]) -> String {
    let lines: Vec<String> = errors.iter().map(ToString::to_string).collect();
    format!("{} device(s) did not answer at start-up:\n  {}", errors.len(), lines.join("\n  "))
}

/// Loads the GPR model the configuration names; `embedded` is the text of the bundled default
/// model, used instead of the file when the path is the default's.
pub fn load_gpr(config: &Config, embedded: Option<&str>) -> Result<AnyModel, ControllerError> {
    let path = &config.subject.gpr_model;
    let result = if let Some(text) = embedded.filter(|_| path == crate::config::DEFAULT_GPR_MODEL_PATH) {
        AnyModel::from_json_bytes(text.as_bytes())
    } else {
        AnyModel::load(config.resolve(path))
    };
    result.map_err(|source| ControllerError::GprModel { path: config.resolve(path), source })
}

/// The leg model the configuration names: the simulated subject's scaled template (`sim`) or a
/// URDF file.
pub fn leg_model(config: &Config) -> Result<exo_core::model::LegModel, ControllerError> {
    match &config.subject.urdf {
        LegSource::Sim => {
            let sc = config.sim.as_ref().ok_or(ControllerError::NoSim)?.sim_config(true);
            let (model, _) = exo_sim::subject::leg_model(&sc.template_urdf, &sc.subject.body, sc.device_worn).map_err(exo_sim::SimError::from)?;
            Ok(model)
        }
        LegSource::File(path) => Ok(exo_core::model::LegModel::from_urdf_file(config.resolve(path))?),
    }
}

/// Reads the control thread's sensors through the device traits; the load cell and the drive
/// state are the force loop's latest readings, `force`.
pub fn read_frame<C, I, W>(clock: &C, imus: &mut [I; 4], front: &mut W, rear: &mut W, force: &ForceReadings) -> SensorFrame
where
    C: Clock,
    I: OrientationSensor,
    W: WrenchSensor,
{
    let mut frame = SensorFrame::default();
    for (r, imu) in frame.imus.iter_mut().zip(imus.iter_mut()) {
        *r = Reading::from_result(imu.read_orientation());
    }
    let wrench = |w: &mut W| {
        Reading::from_result(w.read_wrench().map(|s| {
            s.map(|v| {
                let mut a = [0.0; 6];
                a.copy_from_slice(v.as_slice());
                a
            })
        }))
    };
    frame.wrench_front = wrench(front);
    frame.wrench_rear = wrench(rear);
    frame.load_cell = force.load_cell;
    frame.actuator = force.actuator;
    // The tick's time after the reads: a real driver stamps what it reads during the read, and
    // a sample stamped after `now` would be future-dated.
    frame.now = clock.now();
    frame
}

/// The control tick with its sensors: the 100 Hz side.
pub struct ControlSide<C, I, W> {
    tick: ControlTick,
    clock: C,
    imus: [I; 4],
    front: W,
    rear: W,
    output: TickOutput,
    pending: Request,
    energy_at_tick: f64,
    /// The force loop's last readings read off the link (kept when a read gives up: they age
    /// into stale readings).
    force_readings: ForceReadings,
    /// Whether an IPC reset may end an emergency stop (else only one at the device).
    reset_after_estop: bool,
    /// Fault bits the executor reported for the next tick (a dead logger, ...).
    reported_faults: u32,
}

impl<C, I, W> core::fmt::Debug for ControlSide<C, I, W> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ControlSide").field("tick", &self.tick).field("output", &self.output).finish_non_exhaustive()
    }
}

impl<C: Clock, I: OrientationSensor, W: WrenchSensor> ControlSide<C, I, W> {
    /// The side of `tick` reading `imus` (layout order) and the shoe's two FT sensors.
    pub fn new(tick: ControlTick, clock: C, imus: [I; 4], front: W, rear: W, f_min: f64) -> Self {
        Self {
            tick,
            clock,
            imus,
            front,
            rear,
            output: TickOutput { force_ref: f_min, motor_enabled: false, velocity_ff: 0.0 },
            pending: Request::None,
            energy_at_tick: 0.0,
            force_readings: ForceReadings::default(),
            reset_after_estop: false,
            reported_faults: 0,
        }
    }

    /// Reports fault bits to the next tick, as the force loop does through the link (the
    /// executor's own findings: a log writer that died).
    pub fn report_faults(&mut self, bits: u32) {
        self.reported_faults |= bits;
    }

    /// Lets an IPC reset end an emergency stop (`[ipc] reset_after_estop`); by default only a
    /// reset at the device ([`ControlSide::request`]) does.
    pub fn set_reset_after_estop(&mut self, allowed: bool) {
        self.reset_after_estop = allowed;
    }

    /// Whether every device has a reading without an error yet: the IMUs and the wrench sensors
    /// read now, the load cell and the drive from the force loop's last readings on `link`.
    /// Real devices start streaming a little after they are opened; the executor waits on this
    /// (bounded) before the first tick, so start-up does not fault on a sample still on its way.
    pub fn sensors_ready(&mut self, link: &LoopLink) -> bool {
        let Some(force) = link.readings().filter(|_| link.readings_published()) else {
            return false;
        };
        let frame = read_frame(&self.clock, &mut self.imus, &mut self.front, &mut self.rear, &force);
        frame.imus.iter().all(|r| r.error.is_none())
            && frame.wrench_front.error.is_none()
            && frame.wrench_rear.error.is_none()
            && frame.load_cell.error.is_none()
            && frame.actuator.error.is_none()
    }

    /// One control tick: sensors in, F_ref out on `link` (published before any bookkeeping, so
    /// the force loop has it as early as possible). Allocation-free after start-up (MFAC's
    /// Clarabel fallback aside).
    pub fn run(&mut self, link: &LoopLink) -> TickOutput {
        let started = Instant::now();
        if let Some(readings) = link.readings() {
            self.force_readings = readings;
        }
        let frame = read_frame(&self.clock, &mut self.imus, &mut self.front, &mut self.rear, &self.force_readings);
        let faults = link.take_faults() | core::mem::take(&mut self.reported_faults);
        let request = core::mem::take(&mut self.pending);
        self.output = self.tick.run_once(&frame, faults, request);
        link.publish_output(&self.output);
        let energy = link.energy();
        let r = self.tick.record_mut();
        r.compute_time = started.elapsed().as_secs_f64();
        r.power = (energy - self.energy_at_tick) / crate::tick::CONTROL_PERIOD;
        self.energy_at_tick = energy;
        self.output
    }
}

impl<C, I, W> ControlSide<C, I, W> {
    /// The control tick.
    pub fn tick(&self) -> &ControlTick {
        &self.tick
    }

    /// The control tick, mutably.
    pub fn tick_mut(&mut self) -> &mut ControlTick {
        &mut self.tick
    }

    /// The last output of the control tick.
    pub fn output(&self) -> &TickOutput {
        &self.output
    }

    /// The last control tick's record.
    pub fn record(&self) -> &TickRecord {
        self.tick.record()
    }

    /// The last control tick's record, mutably (timing fields).
    pub fn record_mut(&mut self) -> &mut TickRecord {
        self.tick.record_mut()
    }

    /// The supervisor's state.
    pub fn state(&self) -> SupervisorCode {
        self.tick.supervisor().state()
    }

    /// Whether a reset sent over IPC would be taken: the tick's rules and the latch of an
    /// emergency stop.
    pub fn check_remote_reset(&self) -> Result<(), ResetRefused> {
        self.tick.check_reset()?;
        if !self.reset_after_estop && self.tick.record().faults & fault::EMERGENCY_STOP != 0 {
            return Err(ResetRefused::EmergencyStopLatched);
        }
        Ok(())
    }

    /// Asks for `request` on the next control tick (an emergency stop always wins). This is the
    /// device's own path (a local button, the signal handler, the end of a run): a reset asked
    /// here ends even a latched emergency stop, once the wearer stands still and upright.
    pub fn request(&mut self, request: Request) {
        if self.pending != Request::EmergencyStop {
            self.pending = request;
        }
    }

    /// Applies an IPC command between ticks; a refused command changes nothing.
    pub fn apply_command(&mut self, command: Command) -> Reply {
        match command {
            Command::EmergencyStop => {
                self.request(Request::EmergencyStop);
                Reply::Accepted
            }
            Command::Reset => match self.check_remote_reset() {
                Ok(()) => {
                    self.request(Request::Reset);
                    Reply::Accepted
                }
                Err(ResetRefused::FaultPresent(bits)) => Reply::Refused(Refusal::fault_present(bits)),
                Err(ResetRefused::NotFaulted(_)) => Reply::Refused(Refusal::new(RefusalReason::NotInFault)),
                Err(ResetRefused::StillRamping) => Reply::Refused(Refusal::new(RefusalReason::NotAllowedInState)),
                Err(ResetRefused::EmergencyStopLatched) => Reply::Refused(Refusal::new(RefusalReason::EmergencyStopLatched)),
                Err(ResetRefused::NotStandingStill(p)) => Reply::Refused(posture_refusal(&p)),
            },
            Command::SetSuppression(w_r) => match self.tick.set_w_r(w_r) {
                Ok(()) => Reply::Accepted,
                Err(e) => Reply::Refused(refusal(&e, w_r)),
            },
            Command::SetLaw(law) => match self.tick.set_law(law) {
                Ok(()) => Reply::Accepted,
                Err(e) => Reply::Refused(refusal(&e, law_value(law))),
            },
        }
    }
}

/// The wire refusal of a reset the wearer's posture forbids: what was out of bounds, and its
/// bound.
fn posture_refusal(p: &PostureProblem) -> Refusal {
    let (value, upper) = match *p {
        PostureProblem::KneeFlexed { deg, max } | PostureProblem::ThighTilted { deg, max } => (deg, max),
        PostureProblem::Moving { deg_per_s, max } => (deg_per_s, max),
        PostureProblem::ShoeUnloaded { newtons, min, .. } => (newtons, min),
        PostureProblem::Unknown => (f64::NAN, f64::NAN),
    };
    Refusal { reason: RefusalReason::NotStandingStill, value, lower: 0.0, upper }
}

/// The parameter of a law command, as a refusal reports it.
fn law_value(law: exo_record::Law) -> f64 {
    match law {
        exo_record::Law::Constant { fraction } => fraction,
        _ => f64::NAN,
    }
}

/// The wire refusal of a settings change the tick refused, with the real range and reason.
fn refusal(e: &SettingRefused, value: f64) -> Refusal {
    match *e {
        SettingRefused::OutOfRange { value, lower, upper, .. } => Refusal { reason: RefusalReason::OutOfRange, value, lower, upper },
        // The law refused a value within the range (MFAC's own check of w_r).
        _ => Refusal { reason: RefusalReason::NotAllowedInState, value, lower: f64::NAN, upper: f64::NAN },
    }
}

/// How long the force loop waits for a new output of the control tick (10 periods) before its
/// watchdog takes over, on the device clock.
pub const CONTROL_WATCHDOG: Duration = Duration::from_millis(100);

/// The force loop with the load cell and the drive: the 1 kHz side.
#[derive(Debug)]
pub struct ForceSide<C, L, A> {
    force: ForceLoop,
    clock: C,
    load_cell: L,
    actuator: A,
    compute: f64,
    f_min: f64,
    df_per_step: f64,
    last_sequence: u64,
    last_change: Duration,
    /// The tick's last output read off the link (kept when a read gives up).
    last_output: TickOutput,
    watchdog_force: Option<f64>,
}

impl<C: Clock, L: LoadCell, A: TendonActuator> ForceSide<C, L, A> {
    /// The side of `force` driving `actuator` on `load_cell`'s tension within `limits`.
    pub fn new(force: ForceLoop, clock: C, load_cell: L, actuator: A, limits: &ForceLimits) -> Self {
        let df_per_step = limits.df_max() / f64::from(FORCE_STEPS_PER_TICK);
        let last_change = clock.now();
        Self {
            force,
            clock,
            load_cell,
            actuator,
            compute: 0.0,
            f_min: limits.f_min(),
            df_per_step,
            last_sequence: u64::MAX,
            last_change,
            last_output: TickOutput { force_ref: limits.f_min(), motor_enabled: false, velocity_ff: 0.0 },
            watchdog_force: None,
        }
    }

    /// What the force loop follows this step: the tick's output, unless
    /// - SIGINT/SIGTERM arrived: motor off on this very step (the tick stops on its next);
    /// - the tick has published nothing for [`CONTROL_WATCHDOG`] (its thread hung or died):
    ///   ramp to pretension at the rate limit, then motor off, reporting [`fault::OVERRUN`];
    ///   the drive then stays off until the tick itself disables the motor (its supervisor has
    ///   faulted on the report), so a resuming tick cannot jump the cable back up.
    fn guarded_output(&mut self, link: &LoopLink, now: Duration) -> TickOutput {
        // A read that gave up counts as no new output (the watchdog's clock runs on).
        let (mut output, sequence) = link.output_and_sequence().unwrap_or((self.last_output, self.last_sequence));
        self.last_output = output;
        if sequence != self.last_sequence {
            self.last_sequence = sequence;
            self.last_change = now;
        }
        let silent = now.saturating_sub(self.last_change) > CONTROL_WATCHDOG;
        if let Some(f) = self.watchdog_force {
            if !output.motor_enabled && !silent {
                self.watchdog_force = None;
            } else {
                let f = (f - self.df_per_step).max(self.f_min);
                self.watchdog_force = Some(f);
                output = TickOutput { force_ref: f, motor_enabled: silent && f > self.f_min, velocity_ff: 0.0 };
                link.report_faults(fault::OVERRUN);
            }
        } else if silent && output.motor_enabled {
            self.watchdog_force = Some(output.force_ref);
            output.velocity_ff = 0.0;
            link.report_faults(fault::OVERRUN);
        }
        if crate::realtime::signalled() {
            output.motor_enabled = false;
        }
        output
    }

    /// One 1 kHz step on the tick's latest output from `link`; readings and faults back to it.
    /// Allocation-free.
    pub fn step(&mut self, link: &LoopLink) {
        let started = Instant::now();
        self.step_untimed(link);
        self.compute = started.elapsed().as_secs_f64();
    }

    /// [`Self::step`] without measuring its compute time ([`Self::compute_time`] keeps the last
    /// measured step's). Lock-step simulation reports the time of one step per control tick;
    /// two clock reads on each of the other nine were a twentieth of its loop.
    pub fn step_untimed(&mut self, link: &LoopLink) {
        let now = self.clock.now();
        let output = self.guarded_output(link, now);
        self.force.step(&self.clock, &mut self.load_cell, &mut self.actuator, &output);
        link.publish_readings(self.force.readings());
        link.report_faults(self.force.take_faults());
    }

    /// Compute time of the last measured step, s.
    pub fn compute_time(&self) -> f64 {
        self.compute
    }

    /// The force loop.
    pub fn force_loop(&self) -> &ForceLoop {
        &self.force
    }
}

/// The control side on the simulator's devices.
pub type SimControlSide = ControlSide<SimClock, SimImu, SimWrenchSensor>;
/// The force side on the simulator's devices.
pub type SimForceSide = ForceSide<SimClock, SimLoadCell, SimActuator>;

/// The simulated plant: advances 1 ms and publishes its energy meter on `link`.
pub fn step_plant(sim: &mut Simulator, link: &LoopLink) -> Result<(), ControllerError> {
    sim.step()?;
    link.publish_energy(sim.truth().actuator.supply_energy);
    Ok(())
}

/// Both sides and the simulator, in lock-step.
pub struct SimController {
    sim: Simulator,
    control: SimControlSide,
    force: SimForceSide,
    link: LoopLink,
    steps: u64,
    ticked: bool,
}

impl core::fmt::Debug for SimController {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SimController").field("steps", &self.steps).field("control", &self.control).finish_non_exhaustive()
    }
}

impl SimController {
    /// Builds the simulator, the tick and the force loop of a validated `config` with `gpr`.
    pub fn new(config: &Config, gpr: AnyModel) -> Result<Self, ControllerError> {
        let sim = Simulator::new(config.sim.as_ref().ok_or(ControllerError::NoSim)?.sim_config(true))?;
        Self::on(sim, config, gpr)
    }

    /// The controller of `config` with `gpr` on a simulator built by the caller (fresh, at
    /// t = 0), for experiments that vary the simulated device beyond what `[sim]` says.
    pub fn on(mut sim: Simulator, config: &Config, gpr: AnyModel) -> Result<Self, ControllerError> {
        // Start-up: one base period with the drive idle, so every simulated device has
        // published a sample (the load cell and the drive publish from the first step on).
        sim.step()?;
        let model = match config.subject.urdf {
            LegSource::Sim => sim.model().clone(),
            LegSource::File(_) => leg_model(config)?,
        };
        let tick = ControlTick::new(&config.tick_settings()?, model, gpr)?;
        let limits = config.force_limits()?;
        let force = ForceLoop::new(&config.force_loop, &limits, config.checks.max_age())?;
        let d = sim.devices();
        let mut control = ControlSide::new(tick, d.clock.clone(), d.imus, d.wrench_front, d.wrench_rear, limits.f_min());
        control.set_reset_after_estop(config.ipc.reset_after_estop);
        let force = ForceSide::new(force, d.clock, d.load_cell, d.actuator, &limits);
        let link = LoopLink::new(*control.output());
        link.publish_energy(sim.truth().actuator.supply_energy);
        Ok(Self { sim, control, force, link, steps: 0, ticked: false })
    }

    /// The simulator.
    pub fn sim(&self) -> &Simulator {
        &self.sim
    }

    /// The simulator, mutably (e.g. [`Simulator::request_stop`]: the subject stands up).
    pub fn sim_mut(&mut self) -> &mut Simulator {
        &mut self.sim
    }

    /// The control side.
    pub fn control(&self) -> &SimControlSide {
        &self.control
    }

    /// The control side, mutably (requests, commands).
    pub fn control_mut(&mut self) -> &mut SimControlSide {
        &mut self.control
    }

    /// The control tick.
    pub fn tick(&self) -> &ControlTick {
        self.control.tick()
    }

    /// The control tick, mutably.
    pub fn tick_mut(&mut self) -> &mut ControlTick {
        self.control.tick_mut()
    }

    /// The last output of the control tick.
    pub fn output(&self) -> &TickOutput {
        self.control.output()
    }

    /// Asks for `request` on the next control tick (an emergency stop always wins).
    pub fn request(&mut self, request: Request) {
        self.control.request(request);
    }

    /// Applies an IPC command between ticks; a refused command changes nothing.
    pub fn apply_command(&mut self, command: Command) -> Reply {
        self.control.apply_command(command)
    }

    /// Compute time of the force-loop step of the last control tick (the steps between are not
    /// timed), s.
    pub fn force_compute_time(&self) -> f64 {
        self.force.compute_time()
    }

    /// Whether the last step ran a control tick (its record is [`Self::record`]).
    pub fn ticked(&self) -> bool {
        self.ticked
    }

    /// The last control tick's record.
    pub fn record(&self) -> &TickRecord {
        self.control.record()
    }

    /// The last control tick's record, mutably (timing fields).
    pub fn record_mut(&mut self) -> &mut TickRecord {
        self.control.record_mut()
    }

    /// The supervisor's state.
    pub fn state(&self) -> SupervisorCode {
        self.control.state()
    }

    /// Advances 1 ms: a force-loop step, a control tick every 10th step (it sees the readings
    /// of the force step just before and its F_ref reaches the next force step, as on two
    /// threads), a simulator step. Allocation-free after start-up (MFAC's Clarabel aside).
    pub fn step_ms(&mut self) -> Result<(), ControllerError> {
        self.ticked = self.steps.is_multiple_of(u64::from(FORCE_STEPS_PER_TICK));
        // The force step of each tick is timed: the one [`Self::force_compute_time`] reports.
        if self.ticked {
            self.force.step(&self.link);
        } else {
            self.force.step_untimed(&self.link);
        }
        if self.ticked {
            self.control.run(&self.link);
        }
        step_plant(&mut self.sim, &self.link)?;
        self.steps += 1;
        Ok(())
    }

    /// Steps until the next control tick has run; returns its record.
    pub fn run_tick(&mut self) -> Result<&TickRecord, ControllerError> {
        loop {
            self.step_ms()?;
            if self.ticked {
                // Finish the tick's period (the force loop's 10 steps) before handing it back,
                // so the next call starts on a tick boundary.
                for _ in 1..FORCE_STEPS_PER_TICK {
                    self.step_ms()?;
                }
                return Ok(self.record());
            }
        }
    }

    /// The parts, for the two-thread executor: the control side, the force side, the
    /// simulator and the link between them.
    pub fn into_parts(self) -> (SimControlSide, SimForceSide, Simulator, LoopLink) {
        (self.control, self.force, self.sim, self.link)
    }
}
