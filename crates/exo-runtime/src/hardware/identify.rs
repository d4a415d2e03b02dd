//! Opening the devices of a `[hardware]` configuration through their drivers, each asked who
//! it is within a bounded time: [`open`] keeps them for a session ([`HardwareDevices`]),
//! [`identify`] (`exo-controller --check-config`) closes them again.
//!
//! ```text
//! imu <role>    serial port --> Vn100::start ($VNASY,0; registers 1, 3, 4; output; $VNASY,1)
//!               --> model, serial number, firmware
//! wrench <role> UDP --> NetFt::connect (RDT start) --> one record within DEVICE_WAIT --> stop
//! actuator      serial port --> SLCAN open (or SocketCAN) --> "exit motor mode" to motor_id
//!               --> its reply within DEVICE_WAIT: id, position, temperature, error code
//! load cell     serial text lines, or its CAN field on the actuator's bus (kept open for it)
//!               --> one reading within DEVICE_WAIT
//! ```
//!
//! Nothing here can move the drum: the one frame the drive receives is "exit motor mode",
//! which turns its bridge off (the frame `exo hw probe ak` sends, for the same reason); a
//! session's first force-loop command enters motor mode. A load cell on the actuator's bus gets
//! its frames through [`split`], so neither driver swallows the other's. The
//! VN-100's output is configured in its volatile registers only. Every device is tried, so one
//! start-up names every device that does not answer; each error names the device's role, its
//! port or address and what to check.

use std::net::{SocketAddr, ToSocketAddrs};
use std::time::{Duration, Instant};

use exo_drivers::SerialPort;
use exo_drivers::ak::{self, AkActuator, AkConfig, AkError, AkErrorCode, MitReply};
use exo_drivers::can::slcan::{SlcanBus, SlcanError, SlcanSettings};
use exo_drivers::can::split::{BusPort, SplitRule, split};
use exo_drivers::can::{CanBus, CanError};
use exo_drivers::loadcell::{CanLoadCell, CanLoadCellConfig, LoadCellError, SerialLoadCell, SerialLoadCellConfig};
use exo_drivers::netft::{NetFt, NetFtConfig, NetFtError, RdtStatus};
use exo_drivers::serial::SerialError;
use exo_drivers::vn100::{AsyncMode, BinaryOutput, CommonFields, OutputSettings, Vn100, Vn100Error, Vn100Settings};
use exo_hal::{Error as _, ErrorKind, ErrorType, LoadCell, MonotonicClock};

use super::settings::{
    ActuatorBus, ActuatorSettings, HardwareSettings, ImuRole, ImuSettings, LoadCellSettings, LoadCellSource,
    WrenchAddress, WrenchRole, WrenchSettings,
};

/// The longest wait for a Net F/T record, the drive's reply or a load-cell reading. The
/// VN-100's start-up is bounded by its driver (200 ms per reply, three attempts per command).
pub const DEVICE_WAIT: Duration = Duration::from_secs(1);
/// Staleness limit of the load cell while it is identified.
const LOAD_CELL_STALE: Duration = Duration::from_millis(200);

/// Which device of the exoskeleton.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceRole {
    /// A VN-100 on a segment.
    Imu(ImuRole),
    /// A Net F/T under the shoe.
    Wrench(WrenchRole),
    /// The AK drive.
    Actuator,
    /// The cable's load cell.
    LoadCell,
}

impl std::fmt::Display for DeviceRole {
    /// `imu thigh`, `wrench front`, `actuator`, `load cell`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Imu(role) => write!(f, "imu {}", role.key()),
            Self::Wrench(role) => write!(f, "wrench {}", role.key()),
            Self::Actuator => f.write_str("actuator"),
            Self::LoadCell => f.write_str("load cell"),
        }
    }
}

/// A device that answered.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceReport {
    /// Which device.
    pub role: DeviceRole,
    /// What it said about itself (`VN-100T serial 100012345 firmware 2.1.0.0`).
    pub identity: String,
    /// Where it is (port, address, bus).
    pub at: String,
}

impl std::fmt::Display for DeviceReport {
    /// `imu thigh: VN-100T serial 100012345 firmware 2.1.0.0 on /dev/ttyUSB0`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} on {}", self.role, self.identity, self.at)
    }
}

/// What went wrong with one device.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IdentifyProblem {
    /// The serial port could not be opened.
    #[error("cannot open the serial port: {0}")]
    Serial(#[source] SerialError),
    /// The VN-100's start-up failed.
    #[error("{0}")]
    Vn100(#[source] Vn100Error),
    /// The Net F/T's socket or stream failed.
    #[error("{0}")]
    NetFt(#[source] NetFtError),
    /// The Net F/T's host name does not resolve.
    #[error("cannot resolve the address: {0}")]
    Resolve(#[source] std::io::Error),
    /// The SLCAN adapter did not open its channel.
    #[error("the SLCAN adapter: {0}")]
    Slcan(#[source] SlcanError),
    /// The CAN bus failed.
    #[error("the CAN bus: {0}")]
    Can(#[source] CanError),
    /// The SocketCAN interface could not be opened.
    #[cfg(feature = "socketcan")]
    #[error("cannot open the SocketCAN interface: {0}")]
    SocketCan(#[source] exo_drivers::can::socketcan::SocketCanError),
    /// This build has no SocketCAN.
    #[error("SocketCAN is not built into this exo-runtime (build with `--features socketcan`)")]
    SocketCanNotBuilt,
    /// The load cell failed.
    #[error("{0}")]
    LoadCell(#[source] LoadCellError),
    /// The drive's driver refused its settings.
    #[error("{0}")]
    Drive(#[source] AkError),
    /// The device said nothing within the wait.
    #[error("{what} within {} ms", waited.as_millis())]
    Silent {
        /// How long it was waited for.
        waited: Duration,
        /// What was expected.
        what: &'static str,
    },
}

/// A device that did not answer: its role, where it was looked for, what happened and what to
/// check.
#[derive(Debug, thiserror::Error)]
#[error("{role} on {at}: {problem}; check {check}")]
pub struct IdentifyError {
    /// Which device.
    pub role: DeviceRole,
    /// Where it was looked for.
    pub at: String,
    /// What happened (boxed: the drivers' errors are large, the report is a list of results).
    #[source]
    pub problem: Box<IdentifyProblem>,
    /// What to check.
    pub check: String,
}

/// The CAN bus the actuator is on: an SLCAN adapter on a serial port, or a SocketCAN interface.
/// Dropping it closes an SLCAN adapter's channel (best effort).
#[derive(Debug)]
#[non_exhaustive]
pub enum HardwareBus {
    /// A Lawicel serial-line adapter.
    Slcan(SlcanBus<SerialPort>),
    /// A Linux SocketCAN interface.
    #[cfg(feature = "socketcan")]
    SocketCan(exo_drivers::can::socketcan::SocketCanBus),
}

impl CanBus for HardwareBus {
    fn send(&mut self, frame: &exo_drivers::can::CanFrame) -> Result<(), CanError> {
        match self {
            Self::Slcan(bus) => bus.send(frame),
            #[cfg(feature = "socketcan")]
            Self::SocketCan(bus) => bus.send(frame),
        }
    }

    fn try_recv(&mut self) -> Result<Option<exo_drivers::can::CanFrame>, CanError> {
        match self {
            Self::Slcan(bus) => bus.try_recv(),
            #[cfg(feature = "socketcan")]
            Self::SocketCan(bus) => bus.try_recv(),
        }
    }
}

impl Drop for HardwareBus {
    fn drop(&mut self) {
        #[allow(irrefutable_let_patterns)]
        if let Self::Slcan(bus) = self {
            // The adapter also closes the channel when its port closes.
            let _ = bus.close_channel();
        }
    }
}

/// The actuator's end of the bus (the load cell's, when it is on the same bus, is the other).
pub type DriveBus = BusPort<HardwareBus>;
/// A VN-100 on a serial port.
pub type HardwareImu = Vn100<SerialPort, MonotonicClock>;
/// A Net F/T under the shoe.
pub type HardwareWrench = NetFt<MonotonicClock>;
/// The AK drive in MIT mode.
pub type HardwareDrive = AkActuator<DriveBus, MonotonicClock>;

/// The cable's load cell: text lines on a serial port, or a field of a frame on the actuator's
/// bus.
#[derive(Debug)]
pub enum HardwareLoadCell {
    /// An amplifier printing lines.
    Serial(SerialLoadCell<SerialPort, MonotonicClock>),
    /// An amplifier on the actuator's CAN bus.
    Can(CanLoadCell<DriveBus, MonotonicClock>),
}

impl ErrorType for HardwareLoadCell {
    type Error = LoadCellError;
}

impl LoadCell for HardwareLoadCell {
    fn read_force(&mut self) -> Result<exo_hal::Stamped<f64>, LoadCellError> {
        match self {
            Self::Serial(cell) => cell.read_force(),
            Self::Can(cell) => cell.read_force(),
        }
    }
}

/// Every device of a `[hardware]` configuration, open and answering: what a session runs on.
#[derive(Debug)]
pub struct HardwareDevices {
    /// The four VN-100s, thigh, calf, rear shoe, front shoe (the IMU layout's order).
    pub imus: [HardwareImu; 4],
    /// The wrench sensor under the shoe's front part (streaming).
    pub wrench_front: HardwareWrench,
    /// The wrench sensor under the shoe's rear part (streaming).
    pub wrench_rear: HardwareWrench,
    /// The drive (not in motor mode yet: its first command enters it).
    pub drive: HardwareDrive,
    /// The load cell.
    pub load_cell: HardwareLoadCell,
    /// What each device said about itself, in the order of [`identify`].
    pub reports: Vec<DeviceReport>,
}

/// Opens every device of `hardware` for a session, each stamping its samples with `clock`:
/// the IMUs configured and streaming, the Net F/Ts streaming (a first record received), the
/// drive asked for its state (one "exit motor mode" frame) and left out of motor mode, a first
/// load-cell reading. `Err` lists every device that did not answer (the others are closed).
pub fn open(hardware: &HardwareSettings, clock: MonotonicClock) -> Result<HardwareDevices, Vec<IdentifyError>> {
    let (results, devices) = open_all(hardware, clock, LoadCellTimeout::Session);
    match devices {
        Some(devices) => Ok(devices),
        None => Err(results.into_iter().filter_map(Result::err).collect()),
    }
}

/// Identifies every device of `hardware`, in the order IMUs (thigh, calf, rear shoe, front
/// shoe), wrench sensors (front, rear), actuator, load cell; one result per device. Every
/// device is closed again (the Net F/T streams stopped).
pub fn identify(hardware: &HardwareSettings) -> Vec<Result<DeviceReport, IdentifyError>> {
    let (mut results, devices) = open_all(hardware, MonotonicClock::new(), LoadCellTimeout::Identify);
    if let Some(mut devices) = devices {
        for (role, netft) in
            [(WrenchRole::Front, &mut devices.wrench_front), (WrenchRole::Rear, &mut devices.wrench_rear)]
        {
            if let Err(e) = netft.stop() {
                let at = netft.config().sensor.to_string();
                let index = results.iter().position(|r| r.as_ref().is_ok_and(|d| d.role == DeviceRole::Wrench(role)));
                if let Some(i) = index {
                    results[i] = Err(IdentifyError {
                        role: DeviceRole::Wrench(role),
                        at,
                        problem: Box::new(IdentifyProblem::NetFt(e)),
                        check: "that the sensor's RDT server accepts the stop request".into(),
                    });
                }
            }
        }
    }
    results
}

/// The staleness limit of the load cell: generous while it is identified (the first line may
/// take a while), the driver's default in a session (the tick's checks judge age anyway).
#[derive(Debug, Clone, Copy)]
enum LoadCellTimeout {
    Identify,
    Session,
}

impl LoadCellTimeout {
    fn duration(self) -> Duration {
        match self {
            Self::Identify => LOAD_CELL_STALE,
            Self::Session => SESSION_LOAD_CELL_STALE,
        }
    }
}

/// Staleness limit of the load cell in a session.
const SESSION_LOAD_CELL_STALE: Duration = Duration::from_millis(20);

/// One result per device and, when all answered, the devices.
fn open_all(
    hardware: &HardwareSettings,
    clock: MonotonicClock,
    cell_timeout: LoadCellTimeout,
) -> (Vec<Result<DeviceReport, IdentifyError>>, Option<HardwareDevices>) {
    let mut results = Vec::with_capacity(8);
    let mut imus = Vec::with_capacity(4);
    for (role, imu) in hardware.imus.iter() {
        results.push(open_imu(role, imu, clock).map(|(device, report)| {
            imus.push(device);
            report
        }));
    }
    let mut wrenches = Vec::with_capacity(2);
    for (role, wrench) in hardware.wrench.iter() {
        results.push(open_wrench(role, wrench, clock).map(|(device, report)| {
            wrenches.push(device);
            report
        }));
    }
    let (drive, cell) = open_bus(&hardware.actuator, &hardware.load_cell, clock, cell_timeout);
    let cell = match (&hardware.load_cell.source, cell) {
        (_, Some(cell)) => cell,
        (LoadCellSource::Serial { port, baud, format: _ }, None) => {
            open_serial_load_cell(&hardware.load_cell, port, *baud, clock, cell_timeout)
        }
        (LoadCellSource::Can(_), None) => Err(IdentifyError {
            role: DeviceRole::LoadCell,
            at: "the actuator's bus".into(),
            problem: Box::new(IdentifyProblem::Silent { waited: Duration::ZERO, what: "the bus did not open" }),
            check: "the actuator's bus".into(),
        }),
    };
    let (drive, drive_report) = match drive {
        Ok((d, r)) => (Some(d), Ok(r)),
        Err(e) => (None, Err(e)),
    };
    results.push(drive_report);
    let (cell, cell_report) = match cell {
        Ok((c, r)) => (Some(c), Ok(r)),
        Err(e) => (None, Err(e)),
    };
    results.push(cell_report);
    let devices = match (<[HardwareImu; 4]>::try_from(imus), <[HardwareWrench; 2]>::try_from(wrenches), drive, cell) {
        (Ok(imus), Ok([wrench_front, wrench_rear]), Some(drive), Some(load_cell)) => Some(HardwareDevices {
            imus,
            wrench_front,
            wrench_rear,
            drive,
            load_cell,
            reports: results.iter().filter_map(|r| r.as_ref().ok().cloned()).collect(),
        }),
        _ => None,
    };
    (results, devices)
}

fn open_imu(
    role: ImuRole,
    imu: &ImuSettings,
    clock: MonotonicClock,
) -> Result<(HardwareImu, DeviceReport), IdentifyError> {
    let key = format!("hardware.imus.{}", role.key());
    let fail = |problem| IdentifyError {
        role: DeviceRole::Imu(role),
        at: imu.port.clone(),
        problem: Box::new(problem),
        check: format!(
            "the cable and power, the port ({key}.port; `exo hw probe ports`), {key}.baud = {} (the VN-100's \
             factory setting is 115200) and {key}.checksum",
            imu.baud
        ),
    };
    let port = SerialPort::open(&imu.port, imu.baud).map_err(|e| fail(IdentifyProblem::Serial(e)))?;
    let mut settings = Vn100Settings::new(role.key(), imu.port.as_str());
    settings.output = OutputSettings::Binary(BinaryOutput {
        mode: AsyncMode::Port1,
        rate_divisor: imu.rate_divisor(),
        fields: CommonFields::TIME_STARTUP
            .union(CommonFields::YAW_PITCH_ROLL)
            .union(CommonFields::ANGULAR_RATE)
            .union(CommonFields::ACCEL),
    });
    settings.checksum = imu.checksum.mode();
    let device = Vn100::start(port, clock, settings).map_err(|e| fail(IdentifyProblem::Vn100(e)))?;
    let Some(info) = device.info() else {
        return Err(fail(IdentifyProblem::Silent {
            waited: Duration::ZERO,
            what: "no model, serial number and firmware",
        }));
    };
    let report = DeviceReport {
        role: DeviceRole::Imu(role),
        identity: format!("{} serial {} firmware {}", info.model, info.serial_number, info.firmware),
        at: imu.port.clone(),
    };
    Ok((device, report))
}

fn open_wrench(
    role: WrenchRole,
    wrench: &WrenchSettings,
    clock: MonotonicClock,
) -> Result<(HardwareWrench, DeviceReport), IdentifyError> {
    let address = wrench.parsed_address();
    let at = address.as_ref().map_or_else(|| wrench.address.clone(), ToString::to_string);
    let port = match &address {
        Some(WrenchAddress::Socket(a)) => a.port(),
        Some(WrenchAddress::Host(_, p)) => *p,
        None => 0,
    };
    let key = format!("hardware.wrench.{}", role.key());
    let fail = |problem| IdentifyError {
        role: DeviceRole::Wrench(role),
        at: at.clone(),
        problem: Box::new(problem),
        check: format!(
            "{key}.address (ATI's factory default is 192.168.1.1), that this machine has an address on the \
             sensor's subnet, that RDT is enabled on the sensor's web page, and that no firewall drops UDP port {port}"
        ),
    };
    let sensor: SocketAddr = match address {
        Some(WrenchAddress::Socket(addr)) => addr,
        Some(WrenchAddress::Host(host, port)) => {
            (host.as_str(), port).to_socket_addrs().map_err(|e| fail(IdentifyProblem::Resolve(e)))?.next().ok_or_else(
                || fail(IdentifyProblem::Resolve(std::io::Error::other("the name resolves to no address"))),
            )?
        }
        None => {
            let e = std::io::Error::other("not host or host:port");
            return Err(fail(IdentifyProblem::Resolve(e)));
        }
    };
    let mut config = NetFtConfig::new(sensor);
    config.scale = wrench.scale();
    config.local = match (sensor.is_ipv6(), sensor.ip().is_loopback()) {
        (false, true) => SocketAddr::from(([127, 0, 0, 1], 0)),
        (false, false) => SocketAddr::from(([0, 0, 0, 0], 0)),
        (true, true) => SocketAddr::from((std::net::Ipv6Addr::LOCALHOST, 0)),
        (true, false) => SocketAddr::from((std::net::Ipv6Addr::UNSPECIFIED, 0)),
    };
    let mut netft = NetFt::connect(config, clock).map_err(|e| fail(IdentifyProblem::NetFt(e)))?;
    let started = Instant::now();
    let record = loop {
        netft.poll().map_err(|e| fail(IdentifyProblem::NetFt(e)))?;
        if let Some(record) = netft.latest_record() {
            break record.value;
        }
        if started.elapsed() > DEVICE_WAIT {
            // Dropping the driver asks the sensor to stop (best effort: it may be there and
            // merely slow).
            return Err(fail(IdentifyProblem::Silent {
                waited: DEVICE_WAIT,
                what: "RDT start sent, no record came back",
            }));
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let w = netft.config().scale.wrench(&record);
    let status = RdtStatus(record.status);
    let severity = status.summary();
    let report = DeviceReport {
        role: DeviceRole::Wrench(role),
        identity: format!(
            "Net F/T streaming, force {:.3} {:.3} {:.3} N, torque {:.4} {:.4} {:.4} N m, status {:#010x} ({severity})",
            w[0], w[1], w[2], w[3], w[4], w[5], record.status
        ),
        at,
    };
    Ok((netft, report))
}

type Opened<T> = Result<(T, DeviceReport), IdentifyError>;

/// The actuator, and the load cell when it is a field on the actuator's bus (`Some` then).
fn open_bus(
    actuator: &ActuatorSettings,
    cell: &LoadCellSettings,
    clock: MonotonicClock,
    cell_timeout: LoadCellTimeout,
) -> (Opened<HardwareDrive>, Option<Opened<HardwareLoadCell>>) {
    let at = match &actuator.bus {
        ActuatorBus::Slcan { port, .. } => format!("{port} (SLCAN, CAN at {})", actuator.bitrate),
        ActuatorBus::SocketCan { interface } => format!("SocketCAN {interface}"),
    };
    let bus_check = "the adapter's port or interface (hardware.actuator.slcan / socketcan; an SLCAN adapter \
                     speaks Lawicel: candleLight firmware is a SocketCAN device) and hardware.actuator.bitrate";
    let on_can = matches!(cell.source, LoadCellSource::Can(_));
    // Both devices are refused alike when the bus itself does not open.
    let bus_failed = |problem: IdentifyProblem| {
        let cell_error = on_can.then(|| {
            Err(IdentifyError {
                role: DeviceRole::LoadCell,
                at: format!("the actuator's bus, {at}"),
                problem: Box::new(IdentifyProblem::Silent { waited: Duration::ZERO, what: "the bus did not open" }),
                check: bus_check.to_owned(),
            })
        });
        let error = IdentifyError {
            role: DeviceRole::Actuator,
            at: at.clone(),
            problem: Box::new(problem),
            check: bus_check.to_owned(),
        };
        (Err(error), cell_error)
    };
    let bus = match &actuator.bus {
        ActuatorBus::Slcan { port, serial_baud } => {
            let serial = match SerialPort::open(port, *serial_baud) {
                Ok(serial) => serial,
                Err(e) => return bus_failed(IdentifyProblem::Serial(e)),
            };
            let settings = SlcanSettings::new(actuator.bitrate.0).named(port.as_str());
            match SlcanBus::open_with(serial, settings) {
                Ok(bus) => HardwareBus::Slcan(bus),
                Err(e) => return bus_failed(IdentifyProblem::Slcan(e)),
            }
        }
        ActuatorBus::SocketCan { interface } => {
            #[cfg(feature = "socketcan")]
            {
                match exo_drivers::can::socketcan::SocketCanBus::open(interface) {
                    Ok(bus) => HardwareBus::SocketCan(bus),
                    Err(e) => return bus_failed(IdentifyProblem::SocketCan(e)),
                }
            }
            #[cfg(not(feature = "socketcan"))]
            {
                let _ = interface;
                return bus_failed(IdentifyProblem::SocketCanNotBuilt);
            }
        }
    };
    on_bus(bus, &at, actuator, cell, clock, cell_timeout)
}

fn on_bus(
    mut bus: HardwareBus,
    at: &str,
    actuator: &ActuatorSettings,
    cell: &LoadCellSettings,
    clock: MonotonicClock,
    cell_timeout: LoadCellTimeout,
) -> (Opened<HardwareDrive>, Option<Opened<HardwareLoadCell>>) {
    let drive_fail = |problem| IdentifyError {
        role: DeviceRole::Actuator,
        at: at.to_owned(),
        problem: Box::new(problem),
        check: format!(
            "the drive's power and CAN id (hardware.actuator.motor_id = {}), CAN-H/CAN-L wiring, 120 ohm \
             termination at both ends, hardware.actuator.bitrate and hardware.actuator.firmware",
            actuator.motor_id
        ),
    };
    let config = actuator.ak_config();
    let report = match &config {
        Some(config) => {
            ask_drive(&mut bus, config).map(|reply| drive_report(&reply, actuator, config, at)).map_err(drive_fail)
        }
        None => {
            Err(drive_fail(IdentifyProblem::Silent { waited: Duration::ZERO, what: "no MIT ranges for the model" }))
        }
    };
    let rule = match &cell.source {
        LoadCellSource::Can(field) => Some(SplitRule { id: field.id, extended: field.extended }),
        LoadCellSource::Serial { .. } => None,
    };
    let (drive_port, cell_port) = split(bus, rule);
    let drive = report.and_then(|report| {
        let config = config.ok_or_else(|| {
            drive_fail(IdentifyProblem::Silent { waited: Duration::ZERO, what: "no MIT ranges for the model" })
        })?;
        let drive = AkActuator::new(drive_port, clock, config).map_err(|e| drive_fail(IdentifyProblem::Drive(e)))?;
        Ok((drive, report))
    });
    let cell = match &cell.source {
        LoadCellSource::Can(field) => {
            let at = format!("the actuator's bus, {at}");
            let check = format!(
                "the amplifier's power, hardware.load_cell.can (id {:#x}, offset {}, width {}) and that the \
                 amplifier is on the actuator's bus at hardware.actuator.bitrate",
                field.id, field.offset, field.width
            );
            let config =
                CanLoadCellConfig { field: field.field(), scaling: cell.scaling(), timeout: cell_timeout.duration() };
            let opened =
                CanLoadCell::new(cell_port, clock, config).map_err(IdentifyProblem::LoadCell).and_then(|mut c| {
                    let newtons = first_reading(&mut c)?;
                    Ok((HardwareLoadCell::Can(c), newtons))
                });
            Some(match opened {
                Ok((c, newtons)) => Ok((
                    c,
                    DeviceReport {
                        role: DeviceRole::LoadCell,
                        identity: format!("{newtons:.3} N (CAN id {:#x})", field.id),
                        at,
                    },
                )),
                Err(problem) => {
                    Err(IdentifyError { role: DeviceRole::LoadCell, at, problem: Box::new(problem), check })
                }
            })
        }
        LoadCellSource::Serial { .. } => None,
    };
    (drive, cell)
}

fn drive_report(reply: &MitReply, actuator: &ActuatorSettings, config: &AkConfig, at: &str) -> DeviceReport {
    let temperature = match reply.temperature_raw {
        Some(raw) => format!("{:.0} degC", f64::from(raw) + config.temperature_offset),
        None => "not reported".to_owned(),
    };
    let error = match reply.error {
        Some(code) => format!("{code} ({:?})", AkErrorCode::from_code(code)),
        None => "not reported".to_owned(),
    };
    DeviceReport {
        role: DeviceRole::Actuator,
        identity: format!(
            "AK drive id {} ({}, {} firmware) position {:.4} rad temperature {temperature} error {error}, at rest",
            reply.motor_id,
            actuator.model.name(),
            actuator.firmware.name(),
            reply.position
        ),
        at: at.to_owned(),
    }
}

/// "Exit motor mode" to the drive, and its reply within [`DEVICE_WAIT`] ([`ak::ask_state`]).
fn ask_drive(bus: &mut impl CanBus, config: &AkConfig) -> Result<MitReply, IdentifyProblem> {
    ak::ask_state(bus, config.motor_id, &config.limits, DEVICE_WAIT)
        .map_err(IdentifyProblem::Can)?
        .ok_or(IdentifyProblem::Silent { waited: DEVICE_WAIT, what: "no reply to \"exit motor mode\"" })
}

fn open_serial_load_cell(
    cell: &LoadCellSettings,
    port: &str,
    baud: u32,
    clock: MonotonicClock,
    cell_timeout: LoadCellTimeout,
) -> Opened<HardwareLoadCell> {
    let fail = |problem| IdentifyError {
        role: DeviceRole::LoadCell,
        at: port.to_owned(),
        problem: Box::new(problem),
        check: format!(
            "the amplifier's power and cable, the port (hardware.load_cell.serial), hardware.load_cell.baud = {baud} \
             and the line format (hardware.load_cell.unit, unit_required)"
        ),
    };
    let LoadCellSource::Serial { format, .. } = &cell.source else {
        return Err(fail(IdentifyProblem::Silent { waited: Duration::ZERO, what: "not a serial load cell" }));
    };
    let stream = SerialPort::open(port, baud).map_err(|e| fail(IdentifyProblem::Serial(e)))?;
    let config =
        SerialLoadCellConfig { format: format.clone(), scaling: cell.scaling(), timeout: cell_timeout.duration() };
    let mut reader = SerialLoadCell::new(stream, clock, config).map_err(|e| fail(IdentifyProblem::LoadCell(e)))?;
    let newtons = first_reading(&mut reader).map_err(fail)?;
    let report = DeviceReport {
        role: DeviceRole::LoadCell,
        identity: format!("{newtons:.3} N (text lines)"),
        at: port.to_owned(),
    };
    Ok((HardwareLoadCell::Serial(reader), report))
}

/// The first reading within [`DEVICE_WAIT`], N; an error other than "nothing yet" (or stale:
/// the first line may come late) ends the wait.
fn first_reading(cell: &mut impl LoadCell<Error = LoadCellError>) -> Result<f64, IdentifyProblem> {
    let started = Instant::now();
    while started.elapsed() < DEVICE_WAIT {
        match cell.read_force() {
            Ok(reading) => return Ok(reading.value),
            Err(e) if e.kind() == ErrorKind::Timeout => {}
            Err(e) => return Err(IdentifyProblem::LoadCell(e)),
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Err(IdentifyProblem::Silent { waited: DEVICE_WAIT, what: "no reading" })
}
