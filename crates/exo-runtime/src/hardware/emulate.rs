//! The simulated subject behind the real protocols: every device of the Exo-Muscle's
//! `[hardware]` emulated by exo-drivers' emulators and fed by one simulator running at real
//! time, so `exo-controller` with `device.backend = "hardware"` runs the same session it runs
//! on the simulated backend, through serial lines, SLCAN, MIT frames and RDT datagrams.
//!
//! ```text
//!                         Simulator (1 kHz, real time, from the drive's first motor-mode frame)
//!   segment orientations --> 4 x Vn100Emulator on ptys      (binary output, registers)
//!   shoe wrenches        --> 2 x NetFtServer on 127.0.0.1    (RDT)
//!   tendon tension       --> LoadCellStreamEmulator on a pty (text lines, N)
//!   cable x, x'  <-- force K_f i = tau / (r / N) <-- AkEmulator (MIT law) <-- loopback CAN
//!                                                      <-- SlcanAdapterEmulator on a pty
//! ```
//!
//! The drive is the simulator's own (its drum, tendon and friction, [`exo_sim::actuator`]):
//! each MIT frame's law (`kp (p_des - p) + kd (v_des - v) + t_ff`, on the 16/12-bit quantised
//! values the frame carries) becomes the simulated motor's force, held until the next frame,
//! and the reply carries the simulated drum's position and velocity through the drum radius and
//! gear of the written configuration. What differs from the simulated backend is exactly what a
//! real device adds: quantisation of every field, samples taken at each device's own rate and
//! stamped at reception, the drive's torque held for a whole frame period (the simulated drive
//! updates at 2 kHz), and the transport's latency.
//!
//! Fault switches, at a time of the session ([`ScheduledFault`], `--fault DEVICE:KIND@SECONDS`
//! on `exo hw emulate`): an IMU unplugged, silent, sending garbage or bad checksums; a Net F/T
//! losing every datagram or reporting an error status; the drive's error code or silence;
//! bus-off; the adapter or the load cell unplugged. Each is applied between two simulator steps
//! and reported with the monotonic clock's time, so a test can measure how long the controller
//! took to see it.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use exo_core::kinematics::Wrench;
use exo_drivers::SerialPort;
use exo_drivers::ak::{AkEmulator, AkFirmware, AkModel, MitLimits};
use exo_drivers::can::loopback::{LoopbackBus, LoopbackHandle};
use exo_drivers::emulate::{
    AkDriveEmulator, Emulate, EmulatorError, EmulatorThread, LineOutput, LoadCellStreamEmulator, NetFtServer,
    NetFtServerConfig, SharedValue, SlcanAdapterConfig, SlcanAdapterEmulator, Vn100Emulator, Vn100EmulatorConfig,
};
use exo_drivers::loadcell::{LineFormat, Scaling};
use exo_drivers::netft::{NetFtScale, RdtStatus};
use exo_drivers::vn100::encode::Measurement;
use exo_hal::{ActuatorCommand, LoadCell, OrientationSensor, TendonActuator, WrenchSensor};
use exo_sim::{SimActuator, SimConfig, Simulator};

use super::settings::{ImuRole, WrenchRole};

/// The emulated drive: an AK80-9 under CubeMars firmware, id 1, with the drum on its output.
pub const DRIVE_MODEL: AkModel = AkModel::Ak80_9;
/// Its firmware.
pub const DRIVE_FIRMWARE: AkFirmware = AkFirmware::CubeMars;
/// The emulated drum radius, m: the AK's +-12.5 rad cover +-0.31 m of cable, more than the
/// runtime's default travel (+-0.25 m).
pub const DRUM_RADIUS: f64 = 0.025;
/// The AK error code the `motor-error` fault sets (2: over-current).
pub const MOTOR_ERROR_CODE: u8 = 2;
/// Serial line speed written into the configuration for every pty.
const BAUD: u32 = 921_600;

/// How the emulated device runs.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorOptions {
    /// VN-100 binary output rate, Hz (800 / an integer). Default 200.
    pub imu_rate_hz: u32,
    /// Net F/T records per second. Default 1000.
    pub netft_rate_hz: f64,
    /// Load-cell lines per second. Default 1000.
    pub load_cell_rate_hz: f64,
    /// How often each emulator thread polls. Default 200 us.
    pub poll_period: Duration,
    /// The emulators end by themselves after this. Default 1 h.
    pub limit: Duration,
    /// Faults to inject, at times of the session.
    pub faults: Vec<ScheduledFault>,
}

impl Default for EmulatorOptions {
    fn default() -> Self {
        Self {
            imu_rate_hz: 200,
            netft_rate_hz: 1000.0,
            load_cell_rate_hz: 1000.0,
            poll_period: Duration::from_micros(200),
            limit: Duration::from_secs(3600),
            faults: Vec::new(),
        }
    }
}

/// A fault switch of the emulated device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmulatedFault {
    /// The IMU's cable pulled: its pty closes.
    ImuUnplug(ImuRole),
    /// The IMU sends nothing.
    ImuSilent(ImuRole),
    /// Every message of the IMU has a wrong checksum.
    ImuBadChecksums(ImuRole),
    /// 64 garbage bytes before every message of the IMU.
    ImuGarbage(ImuRole),
    /// Every datagram of the Net F/T lost.
    WrenchLoss(WrenchRole),
    /// The Net F/T reports an error status (its error and saturation bits).
    WrenchStatus(WrenchRole),
    /// The drive reports error code [`MOTOR_ERROR_CODE`].
    MotorError,
    /// The drive answers nothing.
    DriveSilent,
    /// The adapter's CAN controller is bus-off.
    BusOff,
    /// The SLCAN adapter's USB cable pulled.
    AdapterUnplug,
    /// The load cell's cable pulled.
    LoadCellUnplug,
    /// 32 garbage bytes before every load-cell line.
    LoadCellGarbage,
}

impl fmt::Display for EmulatedFault {
    /// The `DEVICE:KIND` form [`FromStr`] reads.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let imu = |role: &ImuRole| format!("imu-{}", role.key().replace('_', "-"));
        let wrench = |role: &WrenchRole| format!("wrench-{}", role.key());
        match self {
            Self::ImuUnplug(r) => write!(f, "{}:unplug", imu(r)),
            Self::ImuSilent(r) => write!(f, "{}:silent", imu(r)),
            Self::ImuBadChecksums(r) => write!(f, "{}:bad-checksums", imu(r)),
            Self::ImuGarbage(r) => write!(f, "{}:garbage", imu(r)),
            Self::WrenchLoss(r) => write!(f, "{}:loss", wrench(r)),
            Self::WrenchStatus(r) => write!(f, "{}:status", wrench(r)),
            Self::MotorError => f.write_str("drive:error"),
            Self::DriveSilent => f.write_str("drive:silent"),
            Self::BusOff => f.write_str("bus:off"),
            Self::AdapterUnplug => f.write_str("adapter:unplug"),
            Self::LoadCellUnplug => f.write_str("load-cell:unplug"),
            Self::LoadCellGarbage => f.write_str("load-cell:garbage"),
        }
    }
}

/// The faults `DEVICE:KIND` names, for error messages.
pub const FAULT_NAMES: &str = "imu-{thigh,calf,rear-shoe,front-shoe}:{unplug,silent,bad-checksums,garbage}, \
                               wrench-{front,rear}:{loss,status}, drive:{error,silent}, bus:off, adapter:unplug, \
                               load-cell:{unplug,garbage}";

impl FromStr for EmulatedFault {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let unknown = || format!("unknown fault {s:?}: one of {FAULT_NAMES}");
        let (device, kind) = s.split_once(':').ok_or_else(unknown)?;
        let imu = match device {
            "imu-thigh" => Some(ImuRole::Thigh),
            "imu-calf" => Some(ImuRole::Calf),
            "imu-rear-shoe" => Some(ImuRole::RearShoe),
            "imu-front-shoe" => Some(ImuRole::FrontShoe),
            _ => None,
        };
        let wrench = match device {
            "wrench-front" => Some(WrenchRole::Front),
            "wrench-rear" => Some(WrenchRole::Rear),
            _ => None,
        };
        Ok(match (imu, wrench, device, kind) {
            (Some(r), _, _, "unplug") => Self::ImuUnplug(r),
            (Some(r), _, _, "silent") => Self::ImuSilent(r),
            (Some(r), _, _, "bad-checksums") => Self::ImuBadChecksums(r),
            (Some(r), _, _, "garbage") => Self::ImuGarbage(r),
            (_, Some(r), _, "loss") => Self::WrenchLoss(r),
            (_, Some(r), _, "status") => Self::WrenchStatus(r),
            (_, _, "drive", "error") => Self::MotorError,
            (_, _, "drive", "silent") => Self::DriveSilent,
            (_, _, "bus", "off") => Self::BusOff,
            (_, _, "adapter", "unplug") => Self::AdapterUnplug,
            (_, _, "load-cell", "unplug") => Self::LoadCellUnplug,
            (_, _, "load-cell", "garbage") => Self::LoadCellGarbage,
            _ => return Err(unknown()),
        })
    }
}

/// A fault and when: seconds after the session started (the drive's first motor-mode frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledFault {
    /// When, s.
    pub at_s: f64,
    /// What.
    pub fault: EmulatedFault,
}

impl FromStr for ScheduledFault {
    type Err = String;

    /// `DEVICE:KIND@SECONDS`, e.g. `imu-calf:unplug@5`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (fault, at) = s.split_once('@').ok_or_else(|| format!("{s:?}: expected DEVICE:KIND@SECONDS"))?;
        let at_s: f64 = at.parse().map_err(|_| format!("{s:?}: {at:?} is not a time in seconds"))?;
        if !(at_s.is_finite() && (0.0..=86_400.0).contains(&at_s)) {
            return Err(format!("{s:?}: the time must be in [0, 86400] s"));
        }
        Ok(Self { at_s, fault: fault.parse()? })
    }
}

/// A fault that was injected, and when on the monotonic clock (`CLOCK_MONOTONIC`, ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InjectedFault {
    /// The fault.
    pub fault: EmulatedFault,
    /// Session time, s.
    pub session_s: f64,
    /// `CLOCK_MONOTONIC` as the injection started, ns.
    pub monotonic_ns: u64,
}

/// What went wrong starting the emulated device.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulateError {
    /// The simulator.
    #[error("simulator: {0}")]
    Sim(#[from] exo_sim::SimError),
    /// A pty, socket or thread.
    #[error("{what}: {source}")]
    Io {
        /// What was being made.
        what: &'static str,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A pseudo-terminal.
    #[error("{what}: {source}")]
    Pty {
        /// What it was for.
        what: &'static str,
        /// The error.
        #[source]
        source: exo_drivers::serial::SerialError,
    },
    /// An emulator's settings.
    #[error("emulator settings: {0}")]
    Settings(String),
}

fn pty(what: &'static str) -> impl FnOnce(exo_drivers::serial::SerialError) -> EmulateError {
    move |source| EmulateError::Pty { what, source }
}

/// A pty pair whose emulator end never waits for its host (a device's output does not).
fn emulator_pty(what: &'static str) -> Result<(SerialPort, SerialPort), EmulateError> {
    let (mut emulator_end, controller_end) = SerialPort::pty_pair().map_err(pty(what))?;
    emulator_end.set_write_timeout(Duration::from_millis(1));
    Ok((emulator_end, controller_end))
}

fn io(what: &'static str) -> impl FnOnce(std::io::Error) -> EmulateError {
    move |source| EmulateError::Io { what, source }
}

type Imu = Vn100Emulator<SerialPort, SharedValue<Measurement>>;
type NetFt = NetFtServer<SharedValue<Wrench>>;
type Cell = LoadCellStreamEmulator<LineOutput<SerialPort>, SharedValue<f64>>;
type Plant = Box<dyn FnMut(Duration, f64) -> (f64, f64) + Send>;

/// The adapter and the drive behind it, polled together (adapter, drive, adapter) so a command
/// is answered within one poll, as a real drive answers within ~100 us; after each poll the
/// drive's torque becomes the simulated motor's force.
struct BusSide {
    adapter: SlcanAdapterEmulator<SerialPort, LoopbackHandle>,
    drive: AkDriveEmulator<LoopbackHandle, Plant>,
    actuator: SimActuator,
    metres_per_radian: f64,
    motor_mode: Arc<AtomicBool>,
    /// Set when the drive leaves motor mode after having been in it: the session is over.
    exited: Arc<AtomicBool>,
    last_force: f64,
}

impl Emulate for BusSide {
    fn poll(&mut self, now: Duration) -> Result<(), EmulatorError> {
        self.adapter.poll(now)?;
        self.drive.poll(now)?;
        self.adapter.poll(now)?;
        let d = &self.drive.drive;
        if d.motor_mode {
            self.motor_mode.store(true, Ordering::Release);
        } else if self.motor_mode.load(Ordering::Acquire) {
            self.exited.store(true, Ordering::Release);
        }
        let force = if d.motor_mode && !d.silent { d.torque / self.metres_per_radian } else { 0.0 };
        if force != self.last_force {
            self.last_force = force;
            // A force the simulated drive refuses (not finite) cannot come out of the MIT law's
            // clamped torque; the command stays as it was then.
            if let Some(command) = ActuatorCommand::force(force) {
                let _ = self.actuator.command(command);
            }
        }
        Ok(())
    }
}

/// Every emulator, polled in turn on one thread (nine threads of their own would cost more
/// in context switches on a small machine than the emulators cost to run).
struct Emulators {
    imus: [Imu; 4],
    netft: [NetFt; 2],
    bus_side: BusSide,
    load_cell: Cell,
    bus: LoopbackBus,
}

impl Emulate for Emulators {
    fn poll(&mut self, now: Duration) -> Result<(), EmulatorError> {
        // An unplugged device's emulator fails its polls: that is the fault, not the end of the
        // others.
        for imu in &mut self.imus {
            let _ = imu.poll(now);
        }
        for netft in &mut self.netft {
            let _ = netft.poll(now);
        }
        let _ = self.bus_side.poll(now);
        let _ = self.load_cell.poll(now);
        Ok(())
    }
}

type Devices = EmulatorThread<Emulators>;

/// Where the controller finds the emulated devices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmulatedPorts {
    /// The IMUs' ptys, thigh, calf, rear shoe, front shoe.
    pub imus: [String; 4],
    /// The Net F/T servers, front, rear (`127.0.0.1:port`).
    pub wrench: [String; 2],
    /// The SLCAN adapter's pty.
    pub slcan: String,
    /// The load cell's pty.
    pub load_cell: String,
}

/// The emulated Exo-Muscle: see the [module documentation](self). Dropping it stops the
/// simulator and every emulator.
pub struct EmulatedDevice {
    ports: EmulatedPorts,
    imu_rate_hz: u32,
    /// The ptys' controller ends, held open so each pty lives as long as the device.
    _controller_ends: Vec<SerialPort>,
    stop: Arc<AtomicBool>,
    steps: Arc<AtomicU64>,
    exited: Arc<AtomicBool>,
    sim_thread: Option<JoinHandle<SimEnd>>,
}

impl fmt::Debug for EmulatedDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("EmulatedDevice").field("ports", &self.ports).finish_non_exhaustive()
    }
}

/// How the simulator thread ended.
#[derive(Debug, Clone, Default)]
pub struct SimEnd {
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// The subject's true fatigue at the end.
    pub true_v: f64,
    /// The simulated drive's supply energy, J.
    pub energy_j: f64,
    /// Faults injected.
    pub injected: Vec<InjectedFault>,
    /// Whether the session ever started (the drive entered motor mode).
    pub started: bool,
    /// How far the simulator fell behind real time at worst, s (it catches up by stepping
    /// back to back).
    pub max_lag_s: f64,
    /// A simulator error that ended it.
    pub error: Option<String>,
}

impl EmulatedDevice {
    /// Starts the simulator of `sim` (held at its first step until the drive enters motor
    /// mode), every emulator and their threads. `on_fault` hears each fault as it is injected
    /// (on the simulator's thread).
    pub fn start(
        sim: SimConfig,
        options: &EmulatorOptions,
        on_fault: impl FnMut(&InjectedFault) + Send + 'static,
    ) -> Result<Self, EmulateError> {
        if options.imu_rate_hz == 0 || !800_u32.is_multiple_of(options.imu_rate_hz) {
            return Err(EmulateError::Settings(format!("imu_rate_hz = {}: 800 Hz / an integer", options.imu_rate_hz)));
        }
        let mut sim = Simulator::new(sim)?;
        // One step, so every simulated device has a sample to emulate.
        sim.step()?;
        let devices = sim.devices();
        let mut controller_ends = Vec::new();
        let limit = Some(options.limit);
        let period = options.poll_period;

        let mut imu_values = Vec::with_capacity(4);
        let mut imus = Vec::with_capacity(4);
        let mut imu_ports = Vec::with_capacity(4);
        for i in 0..4u32 {
            let (emulator_end, controller_end) = emulator_pty("a pty for an IMU")?;
            let value = SharedValue::new(Measurement::default());
            let config = Vn100EmulatorConfig { serial_number: 100_012_340 + i, ..Vn100EmulatorConfig::default() };
            let emulator = Vn100Emulator::new(emulator_end, value.clone(), config)
                .map_err(|e| EmulateError::Settings(format!("{e:?}")))?;
            imus.push(emulator);
            imu_ports.push(controller_end.name().to_owned());
            controller_ends.push(controller_end);
            imu_values.push(value);
        }

        let mut wrench_values = Vec::with_capacity(2);
        let mut netft = Vec::with_capacity(2);
        let mut wrench_addrs = Vec::with_capacity(2);
        for _ in 0..2 {
            let value = SharedValue::new(Wrench::zeros());
            let config = NetFtServerConfig {
                scale: NetFtScale::default(),
                rate_hz: options.netft_rate_hz,
                limit: options.limit,
                ..NetFtServerConfig::default()
            };
            let server = NetFtServer::bind(config, value.clone()).map_err(io("a Net F/T server"))?;
            wrench_addrs.push(server.local_addr().map_err(io("a Net F/T server's address"))?.to_string());
            netft.push(server);
            wrench_values.push(value);
        }

        let bus = LoopbackBus::new();
        let limits = MitLimits::of(DRIVE_MODEL, DRIVE_FIRMWARE)
            .ok_or_else(|| EmulateError::Settings("no MIT ranges for the emulated drive".into()))?;
        let metres_per_radian = DRUM_RADIUS;
        let mut state_of = devices.actuator.clone();
        let mut last = (0.0, 0.0);
        let plant: Plant = Box::new(move |_, _| {
            // The drum's cable position and velocity as the drive's output angle.
            if let Ok(s) = state_of.state() {
                last = (s.value.position / metres_per_radian, s.value.velocity / metres_per_radian);
            }
            last
        });
        let mut firmware = AkEmulator::new(1, limits);
        // 25 deg C under the firmware's -40 deg C offset.
        firmware.temperature_raw = 65;
        let drive = AkDriveEmulator::new(bus.handle(), firmware, plant);
        let (emulator_end, controller_end) = emulator_pty("a pty for the SLCAN adapter")?;
        let adapter = SlcanAdapterEmulator::new(emulator_end, bus.handle(), SlcanAdapterConfig::default());
        let slcan = controller_end.name().to_owned();
        controller_ends.push(controller_end);
        let motor_mode = Arc::new(AtomicBool::new(false));
        let exited = Arc::new(AtomicBool::new(false));
        let bus_side = BusSide {
            adapter,
            drive,
            actuator: devices.actuator.clone(),
            metres_per_radian,
            motor_mode: Arc::clone(&motor_mode),
            exited: Arc::clone(&exited),
            last_force: f64::NAN,
        };

        let (emulator_end, controller_end) = emulator_pty("a pty for the load cell")?;
        let cell_value = SharedValue::new(0.0);
        let format = LineFormat { unit: Some("N".to_owned()), unit_required: false };
        let cell = LoadCellStreamEmulator::new(
            LineOutput::new(emulator_end, format),
            cell_value.clone(),
            Scaling { scale: 1.0, offset: 0.0 },
            options.load_cell_rate_hz,
        )
        .map_err(|e| EmulateError::Settings(format!("{e:?}")))?;
        let load_cell = cell;
        let load_cell_port = controller_end.name().to_owned();
        controller_ends.push(controller_end);

        let ports = EmulatedPorts {
            imus: [imu_ports[0].clone(), imu_ports[1].clone(), imu_ports[2].clone(), imu_ports[3].clone()],
            wrench: [wrench_addrs[0].clone(), wrench_addrs[1].clone()],
            slcan,
            load_cell: load_cell_port,
        };
        let emulators = Emulators {
            imus: imus.try_into().map_err(|_| EmulateError::Settings("four IMUs".into()))?,
            netft: netft.try_into().map_err(|_| EmulateError::Settings("two Net F/Ts".into()))?,
            bus_side,
            load_cell,
            bus,
        };
        let emulators = EmulatorThread::spawn_limited(emulators, period, limit).map_err(io("the emulators' thread"))?;
        let mut feeds = Feeds {
            imus: imu_values,
            wrenches: wrench_values,
            load_cell: cell_value,
            sim_imus: devices.imus,
            sim_front: devices.wrench_front,
            sim_rear: devices.wrench_rear,
            sim_cell: devices.load_cell,
        };
        feeds.publish();
        let stop = Arc::new(AtomicBool::new(false));
        let steps = Arc::new(AtomicU64::new(0));
        let mut faults = options.faults.clone();
        faults.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let (stop_flag, step_count) = (Arc::clone(&stop), Arc::clone(&steps));
        let sim_thread = std::thread::Builder::new()
            .name("exo-emulated-world".into())
            .spawn(move || run_world(sim, feeds, emulators, &motor_mode, &stop_flag, &step_count, faults, on_fault))
            .map_err(io("the simulator thread"))?;
        Ok(Self {
            ports,
            imu_rate_hz: options.imu_rate_hz,
            _controller_ends: controller_ends,
            stop,
            steps,
            exited,
            sim_thread: Some(sim_thread),
        })
    }

    /// Where the devices are.
    pub fn ports(&self) -> &EmulatedPorts {
        &self.ports
    }

    /// Simulator steps since the session started.
    pub fn steps(&self) -> u64 {
        self.steps.load(Ordering::Relaxed)
    }

    /// Whether the drive has left motor mode after a session drove it: the controller ended
    /// its session (its driver sends "exit motor mode" on the way out).
    pub fn session_over(&self) -> bool {
        self.exited.load(Ordering::Acquire)
    }

    /// Whether the simulator thread has ended (the simulated motion finished, or the limit).
    pub fn is_finished(&self) -> bool {
        self.sim_thread.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// The `[hardware]` section that points at these devices.
    pub fn hardware_toml(&self) -> String {
        let p = &self.ports;
        let mut out = String::from("[hardware]\n");
        for (role, port) in ["thigh", "calf", "rear_shoe", "front_shoe"].iter().zip(&p.imus) {
            out.push_str(&format!(
                "\n[hardware.imus.{role}]\nport = {port:?}\nbaud = {BAUD}\nrate_hz = {}\nchecksum = \"xor8\"\n",
                self.imu_rate_hz
            ));
        }
        let scale = NetFtScale::default();
        for (role, addr) in ["front", "rear"].iter().zip(&p.wrench) {
            out.push_str(&format!(
                "\n[hardware.wrench.{role}]\naddress = {addr:?}\ncounts_per_force = {:?}\ncounts_per_torque = {:?}\n",
                scale.counts_per_force, scale.counts_per_torque
            ));
        }
        out.push_str(&format!(
            "\n[hardware.actuator]\nslcan = {:?}\nserial_baud = {BAUD}\nbitrate = \"1M\"\nmotor_id = 1\nmodel = \"ak80-9\"\n\
             firmware = \"cubemars\"\ndrum_radius_m = {DRUM_RADIUS:?}\ngear_ratio = 1.0\ndirection = \"positive\"\n\
             temperature_offset = -40.0\n# the emulated drive shares this machine's CPUs with its controller: its replies wait\n\
             # for the emulator's thread as well as for the bus (a real drive answers within 0.1 ms)\n\
             reply_timeout_ms = 20.0\n",
            p.slcan
        ));
        out.push_str(&format!(
            "\n[hardware.load_cell]\nserial = {:?}\nbaud = {BAUD}\nunit = \"N\"\nunit_required = false\nscale = 1.0\n\
             offset = 0.0\n",
            p.load_cell
        ));
        out
    }

    /// `config_text` (a configuration with a `[sim]` section, which stays: it names the
    /// subject the leg model is scaled to) turned into one for these devices:
    /// `device.backend = "hardware"`, every line whose key is one of `set` replaced by
    /// `key = value` (`value` as TOML), and the `[hardware]` section appended. `Err` when it has
    /// a `[hardware]` section already or no `backend` key.
    pub fn hardware_config(&self, config_text: &str, set: &[(&str, String)]) -> Result<String, String> {
        if config_text.lines().any(|l| l.trim() == "[hardware]" || l.trim_start().starts_with("[hardware.")) {
            return Err("the configuration has a [hardware] section already".into());
        }
        let mut replaced = false;
        let mut out = String::with_capacity(config_text.len() + 2048);
        for line in config_text.lines() {
            let key = line.split('=').next().map(str::trim);
            let setting = line.contains('=').then(|| set.iter().find(|(k, _)| Some(*k) == key)).flatten();
            if !replaced && key == Some("backend") {
                out.push_str("backend = \"hardware\"  # the emulated device of `exo hw emulate`\n");
                replaced = true;
            } else if let Some((k, v)) = setting {
                out.push_str(&format!("{k} = {v}\n"));
            } else {
                out.push_str(line);
                out.push('\n');
            }
        }
        if !replaced {
            return Err("the configuration has no device.backend key to set to \"hardware\"".into());
        }
        out.push('\n');
        out.push_str(&self.hardware_toml());
        Ok(out)
    }

    /// Stops the simulator and the emulators; how the simulator ended.
    pub fn stop(mut self) -> SimEnd {
        self.stop.store(true, Ordering::Release);
        self.sim_thread.take().and_then(|t| t.join().ok()).unwrap_or_default()
    }

    /// Waits until the simulator thread ends by itself (the simulated motion finished, the
    /// limit, or `stop_when` says so), then stops everything.
    pub fn wait(self, mut stop_when: impl FnMut(&Self) -> bool) -> SimEnd {
        while !self.is_finished() && !stop_when(&self) {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.stop()
    }
}

impl Drop for EmulatedDevice {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.sim_thread.take() {
            let _ = t.join();
        }
    }
}

/// The simulator's devices and the emulators' sources they are copied into.
struct Feeds {
    imus: Vec<SharedValue<Measurement>>,
    wrenches: Vec<SharedValue<Wrench>>,
    load_cell: SharedValue<f64>,
    sim_imus: [exo_sim::SimImu; 4],
    sim_front: exo_sim::SimWrenchSensor,
    sim_rear: exo_sim::SimWrenchSensor,
    sim_cell: exo_sim::SimLoadCell,
}

impl Feeds {
    /// Copies the simulator's latest samples to the emulators; a simulated device in fault
    /// (a `[sim]` fault) keeps its emulator's last value, which then ages as the real one would.
    fn publish(&mut self) {
        for (sim, value) in self.sim_imus.iter_mut().zip(&self.imus) {
            if let Ok(s) = sim.read_orientation() {
                let m = Measurement {
                    ypr: [s.value.yaw_deg, s.value.pitch_deg, s.value.roll_deg],
                    ..Measurement::default()
                };
                value.set(m);
            }
        }
        for (sim, value) in [&mut self.sim_front, &mut self.sim_rear].into_iter().zip(&self.wrenches) {
            if let Ok(s) = sim.read_wrench() {
                value.set(s.value);
            }
        }
        if let Ok(s) = self.sim_cell.read_force() {
            self.load_cell.set(s.value);
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn run_world(
    mut sim: Simulator,
    mut feeds: Feeds,
    emulators: Devices,
    motor_mode: &AtomicBool,
    stop: &AtomicBool,
    steps: &AtomicU64,
    faults: Vec<ScheduledFault>,
    mut on_fault: impl FnMut(&InjectedFault),
) -> SimEnd {
    let mut end = SimEnd::default();
    // Held at its first step until the controller's force loop drives the motor.
    while !motor_mode.load(Ordering::Acquire) {
        if stop.load(Ordering::Acquire) || !emulators.is_running() {
            return finish(end, &sim);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    end.started = true;
    let t0 = crate::realtime::monotonic_ns();
    let mut next_fault = 0;
    let mut k: u64 = 0;
    while !stop.load(Ordering::Acquire) && !sim.finished() {
        let deadline = t0 + (k + 1) * 1_000_000;
        crate::realtime::sleep_until_ns(deadline);
        let session_s = (k + 1) as f64 * 1e-3;
        while let Some(f) = faults.get(next_fault).filter(|f| f.at_s <= session_s) {
            // Stamped as the injection starts: an unplugged port is visible to the controller as
            // soon as it closes, which may be before `inject` (waiting on the devices' lock) returns.
            let monotonic_ns = crate::realtime::monotonic_ns();
            inject(&emulators, f.fault);
            let injected = InjectedFault { fault: f.fault, session_s, monotonic_ns };
            on_fault(&injected);
            end.injected.push(injected);
            next_fault += 1;
        }
        if let Err(e) = sim.step() {
            end.error = Some(e.to_string());
            break;
        }
        feeds.publish();
        let lag = crate::realtime::monotonic_ns().saturating_sub(deadline + 1_000_000);
        end.max_lag_s = end.max_lag_s.max(lag as f64 * 1e-9);
        k += 1;
        steps.store(k, Ordering::Relaxed);
    }
    drop(emulators);
    finish(end, &sim)
}

fn finish(mut end: SimEnd, sim: &Simulator) -> SimEnd {
    let truth = sim.truth();
    end.sim_time_s = truth.time;
    end.true_v = truth.fatigue;
    end.energy_j = truth.actuator.supply_energy;
    end
}

fn imu_index(role: ImuRole) -> usize {
    match role {
        ImuRole::Thigh => 0,
        ImuRole::Calf => 1,
        ImuRole::RearShoe => 2,
        ImuRole::FrontShoe => 3,
    }
}

fn wrench_index(role: WrenchRole) -> usize {
    match role {
        WrenchRole::Front => 0,
        WrenchRole::Rear => 1,
    }
}

fn inject(emulators: &Devices, fault: EmulatedFault) {
    emulators.with(|e| match fault {
        EmulatedFault::ImuUnplug(r) => e.imus[imu_index(r)].unplug(),
        EmulatedFault::ImuSilent(r) => e.imus[imu_index(r)].faults.silent = true,
        EmulatedFault::ImuBadChecksums(r) => e.imus[imu_index(r)].faults.bad_checksums = true,
        EmulatedFault::ImuGarbage(r) => e.imus[imu_index(r)].faults.garbage_per_message = 64,
        EmulatedFault::WrenchLoss(r) => e.netft[wrench_index(r)].faults.drop_every = Some(1),
        EmulatedFault::WrenchStatus(r) => {
            e.netft[wrench_index(r)].faults.status = RdtStatus::ERROR | RdtStatus::SATURATION;
        }
        EmulatedFault::MotorError => e.bus_side.drive.drive.error = MOTOR_ERROR_CODE,
        EmulatedFault::DriveSilent => e.bus_side.drive.drive.silent = true,
        EmulatedFault::BusOff => {
            e.bus_side.adapter.faults.bus_off = true;
            e.bus.set_bus_off(true);
        }
        EmulatedFault::AdapterUnplug => e.bus_side.adapter.unplug(),
        EmulatedFault::LoadCellUnplug => e.load_cell.unplug(),
        EmulatedFault::LoadCellGarbage => e.load_cell.faults.garbage_per_line = 32,
    });
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn faults_read_back_as_written() {
        for text in [
            "imu-calf:unplug",
            "imu-rear-shoe:bad-checksums",
            "imu-front-shoe:garbage",
            "imu-thigh:silent",
            "wrench-front:loss",
            "wrench-rear:status",
            "drive:error",
            "drive:silent",
            "bus:off",
            "adapter:unplug",
            "load-cell:unplug",
            "load-cell:garbage",
        ] {
            let fault: EmulatedFault = text.parse().unwrap();
            assert_eq!(fault.to_string(), text);
        }
        let s: ScheduledFault = "imu-calf:unplug@5.5".parse().unwrap();
        assert_eq!(s, ScheduledFault { at_s: 5.5, fault: EmulatedFault::ImuUnplug(ImuRole::Calf) });
    }

    #[test]
    fn bad_fault_specs_say_what_is_allowed() {
        assert!("imu-knee:unplug@1".parse::<ScheduledFault>().unwrap_err().contains("imu-{thigh"));
        assert!("drive:error".parse::<ScheduledFault>().unwrap_err().contains("DEVICE:KIND@SECONDS"));
        assert!("drive:error@-1".parse::<ScheduledFault>().unwrap_err().contains("[0, 86400]"));
        assert!("drive:error@nan".parse::<ScheduledFault>().unwrap_err().contains("[0, 86400]"));
        assert!("drive:error@soon".parse::<ScheduledFault>().unwrap_err().contains("not a time"));
    }
}
