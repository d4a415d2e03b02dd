//! Executors of a session and its summary:
//!
//! - **lock-step, as fast as possible** ([`Pace::Fast`]): one thread steps the simulator 1 ms at
//!   a time, the force loop every step, the control tick every 10th ([`SimController`]);
//!   deterministic, so a run can be replayed bit for bit;
//! - **real-time pace** ([`Pace::Realtime`]): two threads, as on the device. The force-loop
//!   thread runs [`ForceSide`](crate::sides::ForceSide) and advances the simulated plant on
//!   absolute 1 ms deadlines of `CLOCK_MONOTONIC` (`clock_nanosleep(TIMER_ABSTIME)`); the control
//!   thread runs [`ControlSide`](crate::sides::ControlSide) on 10 ms deadlines offset by half
//!   a force period, so it always sees readings at most 0.5 ms old. They share only the
//!   lock-free [`LoopLink`] (F_ref one way, readings and fault bits the other). Each thread takes
//!   its SCHED_FIFO priority and CPU from `[realtime]` where permitted (else a warning and normal
//!   scheduling), memory is locked once; wake-up latency and compute time are measured per
//!   period into pre-allocated buffers, overruns counted and logged.
//!
//! - **the real devices** ([`run_hardware`], `device.backend = "hardware"`): the same two
//!   threads and deadlines on the devices of [`crate::hardware::open`], with the operating
//!   system's monotonic clock as the devices' and the loops' time. There is no world to step
//!   and no catching up: a missed period is an overrun, never made up with commands sent back
//!   to back.
//!
//! Around the ticks (`Bookkeeping`): the signal flag and IPC commands become requests between
//! ticks, every tick's [`TickRecord`] goes to the log queue and the IPC publisher, supervisor
//! transitions and faults become log events, and the run ends (orderly stop) at
//! `run.stop_at_fatigue` or the duration. No equation of its own.

use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

use exo_hal::{Clock, LoadCell, MonotonicClock, OrientationSensor, TendonActuator, WrenchSensor};
use exo_record::Law;
use exo_sim::{Pace, Simulator, Truth};

use crate::config::{Config, LogFailurePolicy};

use crate::sides::{ControlSide, ControllerError, ForceSide, SimController, leg_model, load_gpr, step_plant};
use crate::link::LoopLink;
use exo_ipc::{CommandLimits, ControllerIpc, LiveSettings};
use exo_log::{EventRecord, LogOptions, LogSummary, LogWriter, Logger};
use exo_record::{SupervisorCode, TickRecord};
use crate::supervisor::Request;

/// Command-line overrides of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// MCAP path (overrides `logging.path`); `None`: the config's.
    pub log_path: Option<PathBuf>,
    /// Longest run, s (overrides `run.duration_s`).
    pub duration_s: Option<f64>,
    /// Pace (overrides `sim.pace`).
    pub pace: Option<Pace>,
    /// Write the loop-timing report here.
    pub timing_report: Option<PathBuf>,
    /// The configuration text, stored in the log.
    pub config_text: String,
    /// The embedded default model's text (used when the config names the default model path).
    pub embedded_model: Option<&'static str>,
    /// A model already read and validated, used in place of reading the configuration's
    /// `subject.gpr_model` (each session gets its own copy): a caller running many sessions of
    /// one model reads it once. The caller vouches that it is the configuration's model.
    pub gpr_model: Option<std::sync::Arc<exo_gpr::AnyModel>>,
    /// Disable logging whatever the config says.
    pub no_log: bool,
}

/// Median, p99, p99.9 and max of a sample, s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Percentiles {
    /// Samples.
    pub count: usize,
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// Of `samples` (sorted in place).
    pub fn of(samples: &mut [f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Self { count: samples.len(), median: at(0.5), p99: at(0.99), p999: at(0.999), max: samples[samples.len() - 1] }
    }
}

impl fmt::Display for Percentiles {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "median {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us (n = {})",
            self.median * 1e6,
            self.p99 * 1e6,
            self.p999 * 1e6,
            self.max * 1e6,
            self.count
        )
    }
}

/// What a session did.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Subject and motion.
    pub scenario: String,
    /// The law at the end.
    pub law: String,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall-clock time, s.
    pub wall_time_s: f64,
    /// When the estimated V reached the stop level, s.
    pub time_to_fatigue_s: Option<f64>,
    /// The stop level.
    pub stop_fatigue: Option<f64>,
    /// Estimated V at the end.
    pub final_v: f64,
    /// The simulated subject's true V at the end (`None` on the real device).
    pub true_v: Option<f64>,
    /// Mean assistance level p = tau_d / tau_kf while assisting (tau_kf > 1 N m).
    pub mean_p: f64,
    /// Mean force reference while assisting, N.
    pub mean_force: f64,
    /// Electrical energy drawn by the actuator, J (`None` where nothing measures it: the real
    /// device has no supply meter).
    pub energy_j: Option<f64>,
    /// Mean electrical power, W.
    pub mean_power_w: Option<f64>,
    /// Control ticks.
    pub ticks: u64,
    /// Control-loop overruns (tick finished after its period).
    pub overruns: u64,
    /// Force-loop overruns (step finished after the next 1 ms deadline).
    pub force_overruns: u64,
    /// Control-tick compute time.
    pub compute: Percentiles,
    /// Force-loop compute time.
    pub force_compute: Percentiles,
    /// Control-tick wake-up latency (real-time pace only).
    pub wake: Percentiles,
    /// Force-loop wake-up latency (real-time pace only).
    pub force_wake: Percentiles,
    /// Mean MFAC iterations per tick that ran MFAC.
    pub mean_solver_iterations: f64,
    /// Most MFAC iterations in a tick.
    pub max_solver_iterations: u32,
    /// Supervisor state at the end.
    pub final_state: String,
    /// Latched faults at the end.
    pub faults: u32,
    /// Where the log went, with what it holds.
    pub log: Option<(PathBuf, LogSummary)>,
    /// Real-time permissions that were not granted, and similar.
    pub warnings: Vec<String>,
    /// The pace.
    pub realtime: bool,
}

/// How a session ended, as the device binary's exit code says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionEnd {
    /// It ran to its end (duration, fatigue stop) or was stopped in order: exit code 0.
    Completed,
    /// It ended in the fault state (the device made itself safe): exit code 3.
    Faulted,
    /// An emergency stop (SIGINT/SIGTERM or an IPC command) ended it: exit code 4.
    EmergencyStopped,
}

impl SessionEnd {
    /// The process exit code (2 is left for a session that could not start).
    pub fn exit_code(self) -> u8 {
        match self {
            Self::Completed => 0,
            Self::Faulted => 3,
            Self::EmergencyStopped => 4,
        }
    }

    /// In words.
    pub fn name(self) -> &'static str {
        match self {
            Self::Completed => "completed",
            Self::Faulted => "faulted",
            Self::EmergencyStopped => "emergency stop",
        }
    }
}

impl Summary {
    /// How the session ended.
    pub fn end(&self) -> SessionEnd {
        if self.faults & exo_record::fault::EMERGENCY_STOP != 0 {
            SessionEnd::EmergencyStopped
        } else if self.faults != 0 || self.final_state == SupervisorCode::Fault.name() {
            SessionEnd::Faulted
        } else {
            SessionEnd::Completed
        }
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "exo-controller: {} with {} ({} pace)", self.scenario, self.law, if self.realtime { "real-time" } else { "as-fast-as-possible" })?;
        let truth = self.true_v.map(|v| format!(" (true {v:.3})")).unwrap_or_default();
        match (self.time_to_fatigue_s, self.stop_fatigue) {
            (Some(t), Some(v)) => match self.true_v {
                Some(true_v) => writeln!(f, "  time to V = {v}: {t:.2} s (estimated V; true V {true_v:.3} at the end)")?,
                None => writeln!(f, "  time to V = {v}: {t:.2} s (estimated V)")?,
            },
            (None, Some(v)) => writeln!(f, "  V stayed below {v}: V = {:.3}{truth} after {:.1} s", self.final_v, self.sim_time_s)?,
            _ => writeln!(f, "  V = {:.3}{truth} after {:.1} s", self.final_v, self.sim_time_s)?,
        }
        writeln!(f, "  mean assistance p = {:.3}, mean force reference {:.1} N", self.mean_p, self.mean_force)?;
        match (self.energy_j, self.mean_power_w) {
            (Some(e), Some(p)) => writeln!(f, "  actuator energy {e:.1} J, mean power {p:.2} W")?,
            _ => writeln!(f, "  actuator energy not measured (no supply meter on this device)")?,
        }
        writeln!(
            f,
            "  loops: {} ticks, {} control overruns, {} force-loop overruns; {:.1} simulated s in {:.2} s wall",
            self.ticks, self.overruns, self.force_overruns, self.sim_time_s, self.wall_time_s
        )?;
        writeln!(f, "  control tick compute: {}", self.compute)?;
        writeln!(f, "  force loop compute:   {}", self.force_compute)?;
        if self.realtime {
            writeln!(f, "  control wake-up latency: {}", self.wake)?;
            writeln!(f, "  force wake-up latency:   {}", self.force_wake)?;
        }
        writeln!(
            f,
            "  MFAC work per tick (active-set iterations + QP solves): mean {:.2}, max {}",
            self.mean_solver_iterations, self.max_solver_iterations
        )?;
        writeln!(f, "  supervisor: {} (faults {:#x})", self.final_state, self.faults)?;
        let end = self.end();
        writeln!(f, "  session: {} (exit code {})", end.name(), end.exit_code())?;
        if let Some((path, log)) = &self.log {
            writeln!(f, "  log: {} ({} ticks, {} events, {} dropped)", path.display(), log.ticks_written, log.events_written, log.dropped_records)?;
        }
        for w in &self.warnings {
            writeln!(f, "  warning: {w}")?;
        }
        Ok(())
    }
}

fn law_name(l: Law) -> String {
    match l {
        Law::None => "no assistance".into(),
        Law::Constant { fraction } => format!("constant {:.0} %", fraction * 100.0),
        Law::Mfac => "MFAC".into(),
    }
}

/// In lock-step (not real-time) a push waits for room in the queue instead of dropping.
fn wait_for_room(logger: &Logger, wait: bool) {
    while wait && logger.queued() >= logger.capacity() && logger.is_writing() {
        std::thread::sleep(std::time::Duration::from_micros(200));
    }
}

fn log_push(logger: &Logger, record: &TickRecord, wait: bool) {
    wait_for_room(logger, wait);
    logger.push(record);
}

fn log_event(logger: Option<&Logger>, event: &EventRecord, wait: bool) {
    if let Some(l) = logger {
        wait_for_room(l, wait);
        l.push_event(event);
    }
}

/// The log event of an IPC command and its outcome, formatted into the event's fixed buffer
/// (no allocation), with the sender: `ipc #3 uid 1000 pid 4242 set-wr 0.6: accepted`; a
/// command that failed authentication shows its unverified claims:
/// `ipc unauthenticated (claims uid 0 pid 7) estop: refused: not signed with the operator key`.
fn command_event(tick: u64, time_ns: u64, outcome: &exo_ipc::CommandOutcome) -> EventRecord {
    use core::fmt::Write;
    use exo_ipc::Reply;
    let kind = match outcome.reply {
        Reply::Accepted => exo_record::EventKind::Command,
        Reply::Refused(_) => exo_record::EventKind::CommandRefused,
    };
    let r = &outcome.request;
    let mut event = EventRecord::new(kind, tick, time_ns, "ipc ");
    // Writing to an event cannot fail (a long text is cut).
    let _ = if outcome.authenticated {
        write!(event, "#{} uid {} pid {} ", r.sequence, r.sender_uid, r.sender_pid)
    } else {
        write!(event, "unauthenticated (claims uid {} pid {}) ", r.sender_uid, r.sender_pid)
    };
    let _ = r.describe(&mut event);
    let _ = match outcome.reply {
        Reply::Accepted => write!(event, ": accepted"),
        Reply::Refused(refusal) => write!(event, ": refused: {refusal}"),
    };
    event
}

/// The bookkeeping around the ticks, shared by both executors.
struct Bookkeeping<'a> {
    config: &'a Config,
    logger: Option<Logger>,
    ipc: Option<ControllerIpc>,
    realtime: bool,
    /// The clock's reading when the loops started, s: the session's times count from it (0 for
    /// a simulator; the device clock's epoch is before the devices were opened).
    origin: f64,
    duration: f64,
    stop_v: Option<f64>,
    time_to_v: Option<f64>,
    stop_sent: bool,
    stopped_at: Option<f64>,
    p_sum: f64,
    p_n: u64,
    f_sum: f64,
    f_n: u64,
    it_sum: u64,
    it_n: u64,
    it_max: u32,
    overruns: u64,
    prev_state: SupervisorCode,
    prev_faults: u32,
    /// When the log writer was found dead, s.
    log_lost_at: Option<f64>,
    compute: Vec<f64>,
    wake: Vec<f64>,
    force_timing: Option<ForceTiming>,
}

impl Bookkeeping<'_> {
    /// Between ticks: the signal flag, IPC commands and the end of the duration become requests.
    fn before_tick<C: Clock, I: OrientationSensor, W: WrenchSensor>(&mut self, control: &mut ControlSide<C, I, W>, t: f64) {
        let t = t - self.origin;
        if crate::realtime::signalled() {
            control.request(Request::EmergencyStop);
        }
        // The log is part of the session: a writer that died (disk full, I/O error) is seen on
        // the next tick.
        if self.log_lost_at.is_none()
            && let Some(logger) = self.logger.as_ref()
            && !logger.is_writing()
        {
            self.log_lost_at = Some(t);
            let then = match self.config.logging.on_log_failure {
                LogFailurePolicy::Fault => "faulting the session (assistance ramps to pretension, the motor turns off)",
                LogFailurePolicy::Continue => "ASSISTING ON WITHOUT A LOG (logging.on_log_failure = \"continue\")",
            };
            eprintln!("exo-controller: the session log stopped being written at {t:.2} s; {then}");
        }
        if self.log_lost_at.is_some() && self.config.logging.on_log_failure == LogFailurePolicy::Fault {
            control.report_faults(exo_record::fault::LOG_LOST);
        }
        if let Some(ipc) = self.ipc.as_mut() {
            // Every command the controller handled, and its outcome, is an event of the log.
            let logger = self.logger.as_ref();
            let wait = !self.realtime;
            let (tick, time_ns) = (control.record().tick, control.record().time_ns);
            ipc.poll(|c| control.apply_command(c), |outcome| log_event(logger, &command_event(tick, time_ns, outcome), wait));
        }
        if !self.stop_sent && t >= self.duration {
            control.request(Request::Stop);
            self.stop_sent = true;
        }
    }

    /// After a tick: timing fields, log, IPC, statistics, the end of the run. Returns whether
    /// the session is over.
    fn after_tick<C: Clock, I: OrientationSensor, W: WrenchSensor>(
        &mut self,
        control: &mut ControlSide<C, I, W>,
        wake_latency: f64,
        overruns: u64,
        force_overruns: u64,
    ) -> bool {
        self.overruns += overruns;
        let dropped = self.logger.as_ref().map_or(0, Logger::dropped_records);
        let r = control.record_mut();
        r.wake_latency = wake_latency;
        r.overruns = self.overruns;
        r.dropped_records = dropped;
        r.force_overruns = force_overruns;
        let r = *control.record();
        if self.compute.len() < self.compute.capacity() {
            self.compute.push(r.compute_time);
        }
        if self.realtime && self.wake.len() < self.wake.capacity() {
            self.wake.push(wake_latency);
        }
        let wait = !self.realtime;
        if let Some(l) = self.logger.as_ref() {
            log_push(l, &r, wait);
        }
        let state = control.state();
        if state != self.prev_state {
            let ev = EventRecord::transition(r.tick, r.time_ns, self.prev_state, state, r.faults, control.tick().fault_culprit().unwrap_or(""));
            log_event(self.logger.as_ref(), &ev, wait);
            self.prev_state = state;
        }
        if r.faults != self.prev_faults {
            let new = r.faults & !self.prev_faults;
            if new != 0 {
                let ev = EventRecord::fault(r.tick, r.time_ns, new, control.tick().fault_culprit().unwrap_or("detected by the tick"));
                log_event(self.logger.as_ref(), &ev, wait);
            }
            self.prev_faults = r.faults;
        }
        if let Some(ipc) = self.ipc.as_mut() {
            let s = LiveSettings {
                w_r: control.tick().w_r(),
                constant_fraction: control.tick().constant_fraction(),
                commands_accepted: ipc.stats().accepted,
                commands_refused: ipc.stats().refused,
            };
            ipc.publish(&r, &s);
        }
        if state == SupervisorCode::Assisting {
            if r.tau_kf > 1.0 {
                self.p_sum += r.tau_d / r.tau_kf;
                self.p_n += 1;
            }
            self.f_sum += r.force_ref;
            self.f_n += 1;
        }
        if r.law == exo_record::LawCode::Mfac as u8 && r.solver_status != 0 {
            self.it_sum += u64::from(r.solver_iterations);
            self.it_n += 1;
            self.it_max = self.it_max.max(r.solver_iterations);
        }
        let t = r.time_ns as f64 * 1e-9 - self.origin;
        if let Some(v) = self.stop_v
            && self.time_to_v.is_none()
            && r.fatigue >= v
        {
            self.time_to_v = Some(t);
            if !self.stop_sent {
                control.request(Request::Stop);
                self.stop_sent = true;
            }
        }
        let halted = state == SupervisorCode::Stopped || (state == SupervisorCode::Fault && !control.output().motor_enabled);
        match (halted, self.stopped_at) {
            (true, None) => self.stopped_at = Some(t),
            (false, _) => self.stopped_at = None,
            _ => {}
        }
        // A faulted device waits for a reset over IPC until the duration; otherwise the
        // session ends 0.1 s after the device is safe, or 5 s after the duration at the latest.
        let waiting_for_reset = self.config.ipc.enabled && state == SupervisorCode::Fault && !self.stop_sent;
        (self.stopped_at.is_some_and(|s| t >= s + 0.1) && !waiting_for_reset) || t >= self.duration + 5.0
    }
}

/// What the force-loop side measured.
#[derive(Debug, Default)]
struct ForceTiming {
    compute: Vec<f64>,
    wake: Vec<f64>,
    overruns: u64,
}

/// Least free space on the log's file system for a session to start, bytes (a session logs
/// about 90 kB per simulated second).
pub const MIN_FREE_LOG_SPACE: u64 = 64 << 20;

/// Whether a session can log to `path`: not a directory, its directory exists and is writable,
/// with at least [`MIN_FREE_LOG_SPACE`] free. (An existing file is fine: the log then gets a
/// dated name.)
pub fn check_log_path(path: &std::path::Path) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!("log path {} is a directory", path.display()));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        return Err(format!("log directory {} does not exist", dir.display()));
    }
    let free = crate::realtime::free_space(&dir).map_err(|e| format!("log directory {}: {e}", dir.display()))?;
    if !free.writable {
        return Err(format!("log directory {} is not writable", dir.display()));
    }
    if free.bytes < MIN_FREE_LOG_SPACE {
        return Err(format!("log directory {} has {} MiB free, less than the {} MiB a session needs", dir.display(), free.bytes >> 20, MIN_FREE_LOG_SPACE >> 20));
    }
    Ok(())
}

/// What a caller sees of each tick: its record and, in lock-step, the simulator's hidden truth
/// at the end of the tick's first millisecond (at real-time pace the simulator lives on the
/// force thread: `None`). Runs outside the tick's timing.
pub type TickObserver<'a> = dyn FnMut(&TickRecord, Option<&Truth>) + 'a;

/// Called after every 1 ms simulator step of a lock-step run with the simulator's hidden truth
/// (the experiments read the 1 kHz EMG from it, which the 100 Hz ticks would alias).
pub type StepObserver<'a> = dyn FnMut(&Truth) + 'a;

/// Lock-step, as fast as possible, on this thread.
fn run_lock_step(
    ctl: &mut SimController,
    session: &mut Bookkeeping<'_>,
    timing: &mut ForceTiming,
    observe: &mut TickObserver<'_>,
    observe_step: &mut StepObserver<'_>,
) -> Result<(), ControllerError> {
    let mut step: u64 = 0;
    loop {
        let is_tick = step.is_multiple_of(u64::from(crate::tick::FORCE_STEPS_PER_TICK));
        if is_tick {
            let t = ctl.sim().truth().time;
            session.before_tick(ctl.control_mut(), t);
        }
        ctl.step_ms()?;
        observe_step(ctl.sim().truth());
        if is_tick {
            if timing.compute.len() < timing.compute.capacity() {
                timing.compute.push(ctl.force_compute_time());
            }
            let finished = session.after_tick(ctl.control_mut(), 0.0, 0, 0);
            observe(ctl.record(), Some(ctl.sim().truth()));
            if finished {
                return Ok(());
            }
        }
        step += 1;
    }
}

/// The longest wait before the first control tick for every device's first reading, ns.
const START_WAIT_NS: u64 = 500_000_000;

/// What the force-loop thread advances besides the force loop: the simulated plant, or nothing
/// (the real world advances by itself).
trait World: Send {
    /// One base period after the force step.
    fn step(&mut self, link: &LoopLink) -> Result<(), ControllerError>;
    /// Whether periods the thread missed are made up in lock-step (the simulated device, whose
    /// clock would otherwise fall behind); never for real devices, which a burst of commands
    /// would only jolt.
    fn catches_up(&self) -> bool;
}

impl World for Simulator {
    fn step(&mut self, link: &LoopLink) -> Result<(), ControllerError> {
        step_plant(self, link)
    }

    fn catches_up(&self) -> bool {
        true
    }
}

/// The real device's world: nothing to step.
struct RealWorld;

impl World for RealWorld {
    fn step(&mut self, _: &LoopLink) -> Result<(), ControllerError> {
        Ok(())
    }

    fn catches_up(&self) -> bool {
        false
    }
}

/// The force-loop thread: the force side and the world on 1 ms deadlines from `t0`, until the
/// control side asks it to quit. Returns the world (for the summary) and its timing.
fn force_thread<C: Clock, L: LoadCell, A: TendonActuator, P: World>(
    mut force: ForceSide<C, L, A>,
    mut world: P,
    link: &LoopLink,
    t0: u64,
    mut timing: ForceTiming,
    rt: &crate::realtime::RealtimeSettings,
) -> (P, ForceTiming, Vec<String>, Result<(), ControllerError>) {
    let warnings = crate::realtime::apply(rt, rt.force_priority, rt.force_cpu, false);
    let mut step: u64 = 0;
    let result = loop {
        if link.quit_requested() {
            break Ok(());
        }
        let deadline = t0 + step * 1_000_000;
        crate::realtime::sleep_until_ns(deadline);
        let woke = crate::realtime::monotonic_ns();
        force.step(link);
        if let Err(e) = world.step(link) {
            // The control side sees the devices go quiet and faults; it then asks to quit.
            break Err(e);
        }
        let done = crate::realtime::monotonic_ns();
        if timing.wake.len() < timing.wake.capacity() {
            timing.wake.push(woke.saturating_sub(deadline) as f64 * 1e-9);
            timing.compute.push(force.compute_time());
        }
        let (next, skipped) = crate::realtime::next_period(step, t0, 1_000_000, done);
        let overran = u64::from(done > deadline + 1_000_000);
        for _ in 0..overran.max(skipped) {
            timing.overruns += 1;
            link.count_force_overrun();
        }
        // Periods missed while the thread was not running: the simulated device (the force loop
        // and the plant it is part of) catches up in lock-step, as the physical world would not
        // have waited, so its clock and readings stay current for the control thread.
        if world.catches_up() {
            for _ in 0..skipped {
                force.step(link);
                if let Err(e) = world.step(link) {
                    return (world, timing, warnings, Err(e));
                }
            }
        }
        step = next;
    };
    (world, timing, warnings, result)
}

/// Two threads at real-time pace: this one runs the control side, a scoped thread the force
/// side and the world.
fn run_two_threads<C, I, W, FC, L, A, P>(
    mut control: ControlSide<C, I, W>,
    force: ForceSide<FC, L, A>,
    world: P,
    link: LoopLink,
    opened: &mut Opened<'_>,
    observe: &mut TickObserver<'_>,
) -> Result<(P, Law, TickRecord), ControllerError>
where
    C: Clock,
    I: OrientationSensor,
    W: WrenchSensor,
    FC: Clock + Send,
    L: LoadCell + Send,
    A: TendonActuator + Send,
    P: World,
{
    let timing = std::mem::take(&mut opened.timing);
    let Opened { session, warnings, .. } = opened;
    let rt = session.config.realtime;
    // Memory locked once for the process, before either loop starts.
    if rt.lock_memory
        && let Err(e) = crate::realtime::lock_memory()
    {
        warnings.push(e);
    }
    // The first force deadline a little ahead, so both threads have started.
    let t0 = crate::realtime::monotonic_ns() + 2_000_000;
    std::thread::scope(|scope| {
        let link = &link;
        let rt_force = &rt;
        let force_handle = std::thread::Builder::new()
            .name("exo-force-1khz".into())
            .spawn_scoped(scope, move || force_thread(force, world, link, t0, timing, rt_force))
            .map_err(|_| ControllerError::Thread("cannot start the force-loop thread"))?;
        warnings.extend(crate::realtime::apply(&rt, rt.control_priority, rt.control_cpu, false));
        let period = u64::from(crate::tick::FORCE_STEPS_PER_TICK) * 1_000_000;
        let mut overrun_watch = crate::realtime::OverrunWatch::new(rt.max_consecutive_overruns);
        // The first tick waits until every device has a reading (the force loop's thread, a
        // drive's first reply or a sensor's first sample may take longer than the half period),
        // at most START_WAIT; ticks then keep their grid. What is still missing then faults the
        // first tick, naming the device.
        let waited_from = crate::realtime::monotonic_ns().max(t0);
        while !control.sensors_ready(link)
            && !force_handle.is_finished()
            && crate::realtime::monotonic_ns() < waited_from + START_WAIT_NS
        {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        let first_deadline = t0 + 500_000;
        let mut k: u64 = crate::realtime::monotonic_ns().saturating_sub(first_deadline).div_ceil(period);
        loop {
            // Half a force period after the force step of the same millisecond.
            let deadline = t0 + k * period + 500_000;
            crate::realtime::sleep_until_ns(deadline);
            let woke = crate::realtime::monotonic_ns();
            let t = control.record().time_ns as f64 * 1e-9 + crate::tick::CONTROL_PERIOD;
            session.before_tick(&mut control, t);
            control.run(link);
            let done = crate::realtime::monotonic_ns();
            // A tick that ended after its period, or periods missed altogether (skipped, not
            // run back to back on the same readings): overruns.
            let (next, skipped) = crate::realtime::next_period(k, t0 + 500_000, period, done);
            let overran = u64::from(done > deadline + period);
            if overrun_watch.note(overran.max(skipped) > 0) {
                // The next tick faults on it, as on the force loop's watchdog.
                link.report_faults(exo_record::fault::OVERRUN);
            }
            let wake = woke.saturating_sub(deadline) as f64 * 1e-9;
            let finished = session.after_tick(&mut control, wake, overran.max(skipped), link.force_overruns());
            observe(control.record(), None);
            if finished || force_handle.is_finished() {
                break;
            }
            k = next;
        }
        link.request_quit();
        let (world, t, w, result) =
            force_handle.join().map_err(|_| ControllerError::Thread("the force-loop thread panicked"))?;
        warnings.extend(w);
        session.force_timing = Some(t);
        result.map(|()| (world, control.tick().law(), *control.record()))
    })
}

/// Runs the simulated session of a validated `config`.
pub fn run(config: &Config, options: &RunOptions) -> Result<Summary, ControllerError> {
    run_observed(config, options, &mut |_, _| {})
}

/// What a session opens before its loops start and closes after them: the log, IPC, the
/// bookkeeping and the sample buffers.
struct Opened<'a> {
    started: Instant,
    writer: Option<(Logger, LogWriter)>,
    /// The live Foxglove server, fed by the writer; closed after it.
    live: Option<exo_foxglove::LiveServer>,
    session: Bookkeeping<'a>,
    timing: ForceTiming,
    warnings: Vec<String>,
}

/// Opens the log (with `metadata` beside the configuration's), IPC and the bookkeeping of a
/// session of `config` whose loops start at `origin` s of its clock.
fn open_session<'a>(
    config: &'a Config,
    options: &RunOptions,
    realtime: bool,
    joint_names: Vec<String>,
    metadata: Vec<(String, String)>,
    mut warnings: Vec<String>,
) -> Result<Opened<'a>, ControllerError> {
    let started = Instant::now();
    let duration = options.duration_s.unwrap_or(config.run.duration_s);
    if let Err(e) = crate::realtime::install_signal_handlers() {
        warnings.push(e);
    }
    let log_path = options.log_path.clone().unwrap_or_else(|| PathBuf::from(&config.logging.path));
    let logging = config.logging.enabled && !options.no_log;
    // The live Foxglove view is fed by the log writer, on its thread.
    let live = if config.foxglove.enabled && logging { Some(exo_foxglove::LiveServer::start(&config.foxglove, &config.device.name)?) } else { None };
    if config.foxglove.enabled && !logging {
        warnings.push("the Foxglove server is not started: it publishes what the log writer writes, and this session does not log".to_owned());
    }
    if logging {
        check_log_path(&log_path).map_err(|reason| ControllerError::File { path: log_path.clone(), reason })?;
    }
    let writer = if logging {
        let mut meta = std::collections::BTreeMap::new();
        meta.insert("device".to_owned(), config.device.name.clone());
        meta.insert("backend".to_owned(), config.device.backend.name().to_owned());
        meta.insert("pace".to_owned(), if realtime { "realtime (two threads)" } else { "fast (lock-step)" }.to_owned());
        meta.extend(metadata);
        if let Some(live) = &live {
            meta.insert("foxglove".to_owned(), format!("ws://{}:{}", live.address(), live.port()));
        }
        let lo = LogOptions {
            queue_capacity: config.logging.queue_capacity as usize,
            flush_interval: std::time::Duration::from_secs_f64(config.logging.flush_period_s),
            joint_names,
            config: Some(options.config_text.clone()),
            session_metadata: meta,
            live: live.as_ref().map(exo_foxglove::LiveServer::sink),
            ..LogOptions::default()
        };
        Some(LogWriter::create(&log_path, &lo)?)
    } else {
        None
    };
    let logger = writer.as_ref().map(|(l, _)| l.clone());
    let ipc = if config.ipc.enabled {
        let m = &config.law.mfac;
        let limits = CommandLimits::new(m.w_r_min, m.w_r_max, m.p_max)?;
        exo_ipc::quiet_iceoryx2_logging();
        let names = config.ipc.names(&config.device.name)?;
        // The operator key, or a fresh one for this session that only this user can read.
        let key = match &config.ipc.key_file {
            Some(path) => exo_ipc::OperatorKey::load(path)?,
            None => {
                names.prepare_serving_root()?;
                exo_ipc::OperatorKey::generate(&names.default_key_path())?
            }
        };
        let auth = exo_ipc::Authenticator::new(key, exo_ipc::auth::random_u64()?);
        Some(ControllerIpc::start(names, limits, auth)?)
    } else {
        None
    };

    // Sample buffers, allocated before the loops.
    // Timing samples of at most an hour are kept (a longer run keeps its first hour).
    let expected_ticks = ((duration.min(3600.0) + 5.0) * 100.0) as usize + 16;
    let force_samples = if realtime { expected_ticks * 10 } else { expected_ticks };
    let timing = ForceTiming { compute: Vec::with_capacity(force_samples), wake: Vec::with_capacity(if realtime { force_samples } else { 0 }), overruns: 0 };
    let session = Bookkeeping {
        config,
        logger,
        ipc,
        realtime,
        origin: 0.0,
        duration,
        stop_v: config.run.stop_at_fatigue.filter(|&v| v < 1.0),
        time_to_v: None,
        stop_sent: false,
        stopped_at: None,
        p_sum: 0.0,
        p_n: 0,
        f_sum: 0.0,
        f_n: 0,
        it_sum: 0,
        it_n: 0,
        it_max: 0,
        overruns: 0,
        prev_state: SupervisorCode::Startup,
        prev_faults: 0,
        log_lost_at: None,
        compute: Vec::with_capacity(expected_ticks),
        wake: Vec::with_capacity(if realtime { expected_ticks } else { 0 }),
        force_timing: None,
    };
    Ok(Opened { started, writer, live, session, timing, warnings })
}

/// What only the world knows at the end of a session.
struct WorldEnd {
    scenario: String,
    /// Time since the loops started, s.
    time: f64,
    true_v: Option<f64>,
    energy_j: Option<f64>,
}

/// Closes the log and IPC of a session and sums it up.
fn close_session(opened: Opened<'_>, options: &RunOptions, law: Law, last: TickRecord, world: WorldEnd) -> Result<Summary, ControllerError> {
    let Opened { started, writer, live, mut session, timing: _, mut warnings } = opened;
    let mut log_fault = 0;
    let log = match writer {
        // A writer that failed does not cost the session its summary: its error is a warning.
        Some((_, w)) => match w.finish() {
            // The file actually written: a new, dated name when the configured one existed.
            Ok(summary) => Some((summary.path.clone(), summary)),
            Err(e) => {
                let policy = session.config.logging.on_log_failure;
                if session.log_lost_at.is_none() {
                    // Found only as the writer closed: the session's last records never reached
                    // the file. The run is over, but under "fault" it still ends faulted.
                    session.log_lost_at = Some(world.time);
                    let then = match policy {
                        LogFailurePolicy::Fault => "the session ends faulted",
                        LogFailurePolicy::Continue => "the session ends without it (logging.on_log_failure = \"continue\")",
                    };
                    eprintln!(
                        "exo-controller: the session log stopped being written at {:.2} s, as it was closed; {then}",
                        world.time
                    );
                }
                if policy == LogFailurePolicy::Fault {
                    log_fault = exo_record::fault::LOG_LOST;
                }
                warnings.push(format!(
                    "the session log stopped being written{}: {e}",
                    session.log_lost_at.map(|t| format!(" at {t:.2} s")).unwrap_or_default()
                ));
                None
            }
        },
        None => None,
    };
    if let Some(ipc) = session.ipc.take() {
        ipc.shutdown();
    }
    if let Some(live) = live {
        if let Some(problem) = live.problem() {
            warnings.push(format!("foxglove: {problem}"));
        }
        live.stop();
    }
    let mut ft = session.force_timing.take().unwrap_or_default();
    let summary = Summary {
        scenario: world.scenario,
        law: law_name(law),
        sim_time_s: world.time,
        wall_time_s: started.elapsed().as_secs_f64(),
        time_to_fatigue_s: session.time_to_v,
        stop_fatigue: session.stop_v,
        final_v: last.fatigue,
        true_v: world.true_v,
        mean_p: if session.p_n > 0 { session.p_sum / session.p_n as f64 } else { 0.0 },
        mean_force: if session.f_n > 0 { session.f_sum / session.f_n as f64 } else { 0.0 },
        energy_j: world.energy_j,
        mean_power_w: world.energy_j.map(|e| if world.time > 0.0 { e / world.time } else { 0.0 }),
        ticks: last.tick + 1,
        overruns: session.overruns,
        force_overruns: ft.overruns,
        compute: Percentiles::of(&mut session.compute),
        force_compute: Percentiles::of(&mut ft.compute),
        wake: Percentiles::of(&mut session.wake),
        force_wake: Percentiles::of(&mut ft.wake),
        mean_solver_iterations: if session.it_n > 0 { session.it_sum as f64 / session.it_n as f64 } else { 0.0 },
        max_solver_iterations: session.it_max,
        final_state: SupervisorCode::try_from(last.supervisor).map_or("unknown", SupervisorCode::name).to_owned(),
        faults: last.faults | log_fault,
        log,
        warnings,
        realtime: session.realtime,
    };
    if let Some(path) = &options.timing_report {
        std::fs::write(path, timing_report(&summary))
            .map_err(|e| ControllerError::File { path: path.clone(), reason: format!("cannot write the timing report: {e}") })?;
    }
    Ok(summary)
}

/// [`run`], handing every tick to `observe` (`exo sim run` prints the hidden truth beside the
/// controller's estimates with it).
pub fn run_observed(config: &Config, options: &RunOptions, observe: &mut TickObserver<'_>) -> Result<Summary, ControllerError> {
    let pace = options.pace.unwrap_or_else(|| config.pace());
    run_simulated(config, options, pace == Pace::Realtime, observe, &mut |_| {})
}

/// [`run_observed`] lock-step whatever the pace, handing also every 1 ms simulator step to
/// `observe_step` (the experiments' EMG-driven fatigue index reads the 1 kHz EMG there).
pub fn run_lock_step_observed(
    config: &Config,
    options: &RunOptions,
    observe: &mut TickObserver<'_>,
    observe_step: &mut StepObserver<'_>,
) -> Result<Summary, ControllerError> {
    run_simulated(config, options, false, observe, observe_step)
}

/// The session's model: the caller's, already read, or the configuration's.
fn session_model(config: &Config, options: &RunOptions) -> Result<exo_gpr::AnyModel, ControllerError> {
    match &options.gpr_model {
        Some(model) => Ok(exo_gpr::AnyModel::clone(model)),
        None => load_gpr(config, options.embedded_model),
    }
}

/// A session on the simulator, on two threads at real-time pace or lock-step on this one.
fn run_simulated(
    config: &Config,
    options: &RunOptions,
    realtime: bool,
    observe: &mut TickObserver<'_>,
    observe_step: &mut StepObserver<'_>,
) -> Result<Summary, ControllerError> {
    let gpr = session_model(config, options)?;
    let ctl = SimController::new(config, gpr)?;
    let joint_names = ctl.sim().model().joint_names().map(str::to_owned).collect();
    let mut opened = open_session(config, options, realtime, joint_names, Vec::new(), Vec::new())?;
    let (sim, law, last) = if realtime {
        let (control, force, sim, link) = ctl.into_parts();
        run_two_threads(control, force, sim, link, &mut opened, observe)?
    } else {
        let mut ctl = ctl;
        let mut timing = std::mem::take(&mut opened.timing);
        run_lock_step(&mut ctl, &mut opened.session, &mut timing, observe, observe_step)?;
        opened.session.force_timing = Some(timing);
        let law = ctl.tick().law();
        let last = *ctl.record();
        let (_, _, sim, _) = ctl.into_parts();
        (sim, law, last)
    };
    let truth = *sim.truth();
    let sim_cfg = config.sim.as_ref();
    let world = WorldEnd {
        scenario: format!(
            "simulated {} ({})",
            sim_cfg.map_or_else(|| "?".to_owned(), |s| s.subject_spec().id).to_uppercase(),
            sim_cfg.map_or("?", |s| s.motion.description())
        ),
        time: truth.time,
        true_v: Some(truth.fatigue),
        energy_j: Some(truth.actuator.supply_energy),
    };
    close_session(opened, options, law, last, world)
}

/// Runs a session of a validated `config` with `device.backend = "hardware"` on its real
/// devices: opens and identifies every device of `[hardware]` ([`crate::hardware::open`];
/// every one that does not answer is named in the error), builds the tick and the force loop as
/// for the simulator, and runs them on two threads at real-time pace (the only pace a real
/// device has). The devices' identities and the clock's epoch go into the log's metadata.
pub fn run_hardware(config: &Config, options: &RunOptions) -> Result<Summary, ControllerError> {
    let hardware = config.hardware.as_ref().ok_or(ControllerError::NoHardware)?;
    if options.pace == Some(Pace::Fast) {
        return Err(ControllerError::Pace("a real device runs at real-time pace only"));
    }
    let gpr = session_model(config, options)?;
    let model = leg_model(config)?;
    let joint_names = model.joint_names().map(str::to_owned).collect();
    let tick = crate::tick::ControlTick::new(&config.tick_settings()?, model, gpr)?;
    let limits = config.force_limits()?;
    let force = crate::force_loop::ForceLoop::new(&config.force_loop, &limits, config.checks.max_age())?;
    // One clock for every device and both loops: samples are stamped on the time base the
    // staleness checks and the watchdog read.
    let epoch_ns = crate::realtime::monotonic_ns();
    let clock = MonotonicClock::new();
    let devices = crate::hardware::open(hardware, clock).map_err(ControllerError::Devices)?;
    let mut metadata: Vec<(String, String)> =
        devices.reports.iter().map(|r| (format!("hardware.{}", r.role), format!("{} on {}", r.identity, r.at))).collect();
    metadata.push(("clock_epoch_monotonic_ns".to_owned(), epoch_ns.to_string()));
    let mut opened = open_session(config, options, true, joint_names, metadata, Vec::new())?;
    let mut control = ControlSide::new(tick, clock, devices.imus, devices.wrench_front, devices.wrench_rear, limits.f_min());
    control.set_reset_after_estop(config.ipc.reset_after_estop);
    let force = ForceSide::new(force, clock, devices.load_cell, devices.drive, &limits);
    let link = LoopLink::new(*control.output());
    // The session's times count from here; the devices were opened on the same clock before.
    let origin = clock.now().as_secs_f64();
    opened.session.origin = origin;
    let (_, law, last) = run_two_threads(control, force, RealWorld, link, &mut opened, &mut |_, _| {})?;
    let world = WorldEnd {
        scenario: format!("{} on its devices", config.device.name),
        time: last.time_ns as f64 * 1e-9 - origin,
        true_v: None,
        energy_j: None,
    };
    close_session(opened, options, law, last, world)
}

/// The loop-timing report (Markdown).
pub fn timing_report(s: &Summary) -> String {
    let row = |name: &str, p: &Percentiles| {
        format!(
            "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
            p.count,
            p.median * 1e6,
            p.p99 * 1e6,
            p.p999 * 1e6,
            p.max * 1e6
        )
    };
    let mut out = String::new();
    out.push_str(&format!(
        "# Loop timing: {} with {}, {:.0} s simulated at {} pace ({:.0} s wall)\n\n",
        s.scenario,
        s.law,
        s.sim_time_s,
        if s.realtime { "real-time" } else { "as-fast-as-possible" },
        s.wall_time_s
    ));
    out.push_str("| signal | samples | median us | p99 us | p99.9 us | max us |\n|---|---:|---:|---:|---:|---:|\n");
    out.push_str(&row("control tick wake-up latency", &s.wake));
    out.push_str(&row("control tick compute", &s.compute));
    out.push_str(&row("force loop wake-up latency", &s.force_wake));
    out.push_str(&row("force loop compute (the force step; the simulator step not included)", &s.force_compute));
    out.push_str(&format!("\ncontrol overruns: {}, force-loop overruns: {}\n", s.overruns, s.force_overruns));
    for w in &s.warnings {
        out.push_str(&format!("\nwarning: {w}\n"));
    }
    out
}
