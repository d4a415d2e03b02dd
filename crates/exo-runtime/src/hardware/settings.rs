//! `[hardware]`: where each real device is and how it is read, typed once at the edge. A closed
//! set is an enum (checksum, bit rate, model, firmware, direction, byte order); "one of two"
//! (the actuator's SLCAN adapter or SocketCAN interface, the load cell's serial line or CAN
//! field) is an enum built while the file is read, so no later code checks which key was given.
//! [`HardwareSettings::validate`] checks every number and name, naming the dotted key; the
//! cross-section rule (the drum's travel against `[force_loop]`) is `Config::validate`'s.

use std::net::{IpAddr, SocketAddr};

use exo_drivers::ak::{AkConfig, AkFirmware, AkModel, Direction};
use exo_drivers::can::slcan::Bitrate;
use exo_drivers::loadcell::{CanField, Endian, LineFormat, MAX_UNIT_LEN, Scaling};
use exo_drivers::netft::{NetFtScale, RDT_PORT};
use exo_drivers::vn100::ChecksumMode;
use serde::Deserialize;

/// The line speeds a serial port takes (termios' standard rates from 1200 up; the VN-100
/// takes 9600 to 921600 of them).
pub const SERIAL_BAUDS: [u32; 11] =
    [1200, 2400, 4800, 9600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800, 921_600];
/// The VN-100's binary output rate is 800 Hz / an integer divisor.
pub const VN100_BASE_RATE_HZ: u32 = 800;
/// Bytes of one packet of the driver's default binary output (sync, group, fields, CRC).
pub const VN100_PACKET_BYTES: u32 = 50;

/// A `[hardware]` value that cannot be used; `key` is the dotted key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum HardwareSettingsError {
    /// A number outside its allowed range.
    #[error("{key} = {value} is outside {allowed}")]
    OutOfRange {
        /// The dotted key.
        key: String,
        /// The value.
        value: f64,
        /// The allowed range and why.
        allowed: String,
    },
    /// A text value (or a number of a closed set) that is not allowed.
    #[error("{key} = {value} is not allowed: {allowed}")]
    Invalid {
        /// The dotted key.
        key: String,
        /// The value as written.
        value: String,
        /// What is allowed.
        allowed: String,
    },
}

fn invalid(key: String, value: impl std::fmt::Display, allowed: impl Into<String>) -> HardwareSettingsError {
    HardwareSettingsError::Invalid { key, value: value.to_string(), allowed: allowed.into() }
}

fn check_port(key: String, port: &str) -> Result<(), HardwareSettingsError> {
    if port.trim().is_empty() || port.contains('\0') {
        return Err(invalid(key, format!("{port:?}"), "a serial port path, e.g. \"/dev/ttyUSB0\""));
    }
    Ok(())
}

fn check_baud(key: String, baud: u32) -> Result<(), HardwareSettingsError> {
    if SERIAL_BAUDS.contains(&baud) {
        return Ok(());
    }
    let set: Vec<String> = SERIAL_BAUDS.iter().map(u32::to_string).collect();
    Err(invalid(key, baud, format!("one of {}", set.join(", "))))
}

fn check_positive(key: String, value: f64) -> Result<(), HardwareSettingsError> {
    if value.is_finite() && value > 0.0 {
        return Ok(());
    }
    Err(HardwareSettingsError::OutOfRange { key, value, allowed: "(0, inf): finite and positive".into() })
}

/// The whole `[hardware]` section: the devices of `device.backend = "hardware"`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HardwareSettings {
    /// `[hardware.imus.*]`: the four VN-100s.
    pub imus: ImuSet,
    /// `[hardware.wrench.*]`: the two Net F/T sensors of the shoe.
    pub wrench: WrenchSet,
    /// `[hardware.actuator]`: the AK drive turning the drum.
    pub actuator: ActuatorSettings,
    /// `[hardware.load_cell]`: the cable tension.
    pub load_cell: LoadCellSettings,
}

impl HardwareSettings {
    /// Checks every key; the first bad one is the error.
    pub fn validate(&self) -> Result<(), HardwareSettingsError> {
        for (role, imu) in self.imus.iter() {
            imu.validate(&format!("hardware.imus.{}", role.key()))?;
        }
        for (role, wrench) in self.wrench.iter() {
            wrench.validate(&format!("hardware.wrench.{}", role.key()))?;
        }
        self.actuator.validate()?;
        self.load_cell.validate()?;
        Ok(())
    }
}

/// The segment an IMU is on (the order of the control tick's IMU array).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImuRole {
    /// The thigh.
    Thigh,
    /// The calf.
    Calf,
    /// The shoe's rear part.
    RearShoe,
    /// The shoe's front part.
    FrontShoe,
}

impl ImuRole {
    /// Its key in `[hardware.imus]`.
    pub fn key(self) -> &'static str {
        match self {
            Self::Thigh => "thigh",
            Self::Calf => "calf",
            Self::RearShoe => "rear_shoe",
            Self::FrontShoe => "front_shoe",
        }
    }
}

/// `[hardware.imus]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSet {
    /// `[hardware.imus.thigh]`.
    pub thigh: ImuSettings,
    /// `[hardware.imus.calf]`.
    pub calf: ImuSettings,
    /// `[hardware.imus.rear_shoe]`.
    pub rear_shoe: ImuSettings,
    /// `[hardware.imus.front_shoe]`.
    pub front_shoe: ImuSettings,
}

impl ImuSet {
    /// Each IMU with its role, in the control tick's order.
    pub fn iter(&self) -> [(ImuRole, &ImuSettings); 4] {
        [
            (ImuRole::Thigh, &self.thigh),
            (ImuRole::Calf, &self.calf),
            (ImuRole::RearShoe, &self.rear_shoe),
            (ImuRole::FrontShoe, &self.front_shoe),
        ]
    }
}

/// The checksum of the VN-100's serial protocol (its SerialChecksum setting).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuChecksum {
    /// 8-bit XOR, the device's default.
    #[default]
    Xor8,
    /// CRC-16.
    Crc16,
    /// None (lines without a checksum are accepted).
    Off,
}

impl ImuChecksum {
    /// The driver's mode.
    pub fn mode(self) -> ChecksumMode {
        match self {
            Self::Xor8 => ChecksumMode::Xor8,
            Self::Crc16 => ChecksumMode::Crc16,
            Self::Off => ChecksumMode::Off,
        }
    }
}

/// `[hardware.imus.<role>]`: one VN-100.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSettings {
    /// The serial port (`/dev/ttyUSB0`, or a stable `/dev/serial/by-id/...` path).
    pub port: String,
    /// Line speed, bit/s. Default 115200 (the VN-100's factory setting).
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Binary output rate, Hz: 800 / an integer. Default 100 (the control tick's).
    #[serde(default = "default_imu_rate")]
    pub rate_hz: u32,
    /// The device's serial checksum: `xor8`, `crc16` or `off`. Default `xor8`.
    #[serde(default)]
    pub checksum: ImuChecksum,
}

fn default_baud() -> u32 {
    115_200
}
fn default_imu_rate() -> u32 {
    100
}

impl ImuSettings {
    fn validate(&self, at: &str) -> Result<(), HardwareSettingsError> {
        check_port(format!("{at}.port"), &self.port)?;
        check_baud(format!("{at}.baud"), self.baud)?;
        let rate = self.rate_hz;
        if rate == 0 || rate > VN100_BASE_RATE_HZ || !VN100_BASE_RATE_HZ.is_multiple_of(rate) {
            return Err(invalid(
                format!("{at}.rate_hz"),
                rate,
                "800 Hz divided by an integer (800, 400, 200, 160, 100, 80, 50, 40, 25, 20, 16, 10, ...)",
            ));
        }
        // 8N1: ten bits per byte on the line.
        let needed = u64::from(rate) * u64::from(VN100_PACKET_BYTES) * 10;
        if needed > u64::from(self.baud) {
            return Err(invalid(
                format!("{at}.rate_hz"),
                rate,
                format!(
                    "at most {} Hz at {at}.baud = {}: {VN100_PACKET_BYTES}-byte packets at {rate} Hz need {needed} bit/s",
                    u64::from(self.baud) / (u64::from(VN100_PACKET_BYTES) * 10),
                    self.baud
                ),
            ));
        }
        Ok(())
    }

    /// The divisor of the VN-100's 800 Hz output clock (validated settings: exact).
    pub fn rate_divisor(&self) -> u16 {
        u16::try_from(VN100_BASE_RATE_HZ / self.rate_hz.max(1)).unwrap_or(u16::MAX)
    }
}

/// The part of the shoe a wrench sensor is under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WrenchRole {
    /// Under the front part (frame `ft_front`).
    Front,
    /// Under the heel (frame `ft_rear`).
    Rear,
}

impl WrenchRole {
    /// Its key in `[hardware.wrench]`.
    pub fn key(self) -> &'static str {
        match self {
            Self::Front => "front",
            Self::Rear => "rear",
        }
    }
}

/// `[hardware.wrench]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchSet {
    /// `[hardware.wrench.front]`.
    pub front: WrenchSettings,
    /// `[hardware.wrench.rear]`.
    pub rear: WrenchSettings,
}

impl WrenchSet {
    /// Each sensor with its role.
    pub fn iter(&self) -> [(WrenchRole, &WrenchSettings); 2] {
        [(WrenchRole::Front, &self.front), (WrenchRole::Rear, &self.rear)]
    }
}

/// `[hardware.wrench.<role>]`: one ATI Net F/T.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchSettings {
    /// `host` or `host:port` (an IP address or a name; port default 49152, RDT's).
    pub address: String,
    /// Counts per force unit (`cfgcpf` of the sensor's calibration page). Required.
    pub counts_per_force: f64,
    /// Counts per torque unit (`cfgcpt`). Required.
    pub counts_per_torque: f64,
}

/// Where a Net F/T is: a socket address, or a name to resolve with its port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WrenchAddress {
    /// An IP address and port.
    Socket(SocketAddr),
    /// A host name and port, resolved when the sensor is opened.
    Host(String, u16),
}

impl std::fmt::Display for WrenchAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Socket(addr) => write!(f, "{addr}"),
            Self::Host(host, port) => write!(f, "{host}:{port}"),
        }
    }
}

impl WrenchSettings {
    /// The address, parsed; `None` when it is not one (refused by validation).
    pub fn parsed_address(&self) -> Option<WrenchAddress> {
        let text = self.address.trim();
        if let Ok(addr) = text.parse::<SocketAddr>() {
            return (addr.port() != 0).then_some(WrenchAddress::Socket(addr));
        }
        if let Ok(ip) = text.trim_start_matches('[').trim_end_matches(']').parse::<IpAddr>() {
            return Some(WrenchAddress::Socket(SocketAddr::new(ip, RDT_PORT)));
        }
        let (host, port) = match text.rsplit_once(':') {
            Some((host, port)) => (host, port.parse::<u16>().ok().filter(|p| *p != 0)?),
            None => (text, RDT_PORT),
        };
        let host_ok = !host.is_empty()
            && host.len() <= 253
            && host.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'.');
        host_ok.then(|| WrenchAddress::Host(host.to_owned(), port))
    }

    /// The driver's scale.
    pub fn scale(&self) -> NetFtScale {
        NetFtScale {
            counts_per_force: self.counts_per_force,
            counts_per_torque: self.counts_per_torque,
            ..NetFtScale::default()
        }
    }

    fn validate(&self, at: &str) -> Result<(), HardwareSettingsError> {
        if self.parsed_address().is_none() {
            return Err(invalid(
                format!("{at}.address"),
                format!("{:?}", self.address),
                "host or host:port, e.g. \"192.168.1.1\" or \"192.168.1.1:49152\" (port 1-65535)",
            ));
        }
        check_positive(format!("{at}.counts_per_force"), self.counts_per_force)?;
        check_positive(format!("{at}.counts_per_torque"), self.counts_per_torque)
    }
}

/// A CAN bit rate as written: `10k` ... `1M` (or bit/s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanBitrate(pub Bitrate);

impl Default for CanBitrate {
    fn default() -> Self {
        Self(Bitrate::M1)
    }
}

impl<'de> Deserialize<'de> for CanBitrate {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        let lower = text.trim().to_ascii_lowercase();
        let bps = if let Some(k) = lower.strip_suffix('k') {
            k.parse::<u32>().ok().and_then(|k| k.checked_mul(1000))
        } else if let Some(m) = lower.strip_suffix('m') {
            m.parse::<u32>().ok().and_then(|m| m.checked_mul(1_000_000))
        } else {
            lower.parse::<u32>().ok()
        };
        bps.and_then(Bitrate::from_bits_per_second).map(Self).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "{text:?} is not a CAN bit rate: one of \"10k\", \"20k\", \"50k\", \"100k\", \"125k\", \"250k\", \"500k\", \"800k\", \"1M\""
            ))
        })
    }
}

impl std::fmt::Display for CanBitrate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let bps = self.0.bits_per_second();
        if bps >= 1_000_000 { write!(f, "{} Mbit/s", bps / 1_000_000) } else { write!(f, "{} kbit/s", bps / 1000) }
    }
}

/// The AK model, for its MIT ranges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ActuatorModel {
    /// AK80-9.
    #[serde(rename = "ak80-9")]
    Ak80_9,
    /// AK70-10.
    #[serde(rename = "ak70-10")]
    Ak70_10,
    /// AK60-6.
    #[serde(rename = "ak60-6")]
    Ak60_6,
    /// AK10-9.
    #[serde(rename = "ak10-9")]
    Ak10_9,
    /// AK80-6.
    #[serde(rename = "ak80-6")]
    Ak80_6,
    /// AK80-64.
    #[serde(rename = "ak80-64")]
    Ak80_64,
}

impl ActuatorModel {
    /// The driver's model.
    pub fn model(self) -> AkModel {
        match self {
            Self::Ak80_9 => AkModel::Ak80_9,
            Self::Ak70_10 => AkModel::Ak70_10,
            Self::Ak60_6 => AkModel::Ak60_6,
            Self::Ak10_9 => AkModel::Ak10_9,
            Self::Ak80_6 => AkModel::Ak80_6,
            Self::Ak80_64 => AkModel::Ak80_64,
        }
    }

    /// The name in the file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ak80_9 => "ak80-9",
            Self::Ak70_10 => "ak70-10",
            Self::Ak60_6 => "ak60-6",
            Self::Ak10_9 => "ak10-9",
            Self::Ak80_6 => "ak80-6",
            Self::Ak80_64 => "ak80-64",
        }
    }
}

/// The AK drive's firmware (reply length and ranges).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
pub enum ActuatorFirmware {
    /// CubeMars' current firmware: 8-byte replies with temperature and error code.
    #[default]
    #[serde(rename = "cubemars")]
    CubeMars,
    /// T-Motor V1.1: 6-byte replies.
    #[serde(rename = "tmotor-v1.1")]
    TMotorV1_1,
    /// T-Motor V2: 6-byte replies.
    #[serde(rename = "tmotor-v2")]
    TMotorV2,
}

impl ActuatorFirmware {
    /// The driver's firmware.
    pub fn firmware(self) -> AkFirmware {
        match self {
            Self::CubeMars => AkFirmware::CubeMars,
            Self::TMotorV1_1 => AkFirmware::TMotorV1_1,
            Self::TMotorV2 => AkFirmware::TMotorV2,
        }
    }

    /// The name in the file.
    pub fn name(self) -> &'static str {
        match self {
            Self::CubeMars => "cubemars",
            Self::TMotorV1_1 => "tmotor-v1.1",
            Self::TMotorV2 => "tmotor-v2",
        }
    }
}

/// Which way of the output shaft reels the cable in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WindingDirection {
    /// A growing output angle reels in.
    #[default]
    Positive,
    /// A growing output angle pays out.
    Negative,
}

/// The CAN bus the actuator (and a CAN load cell) is on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ActuatorBus {
    /// An SLCAN (Lawicel) adapter on a serial port.
    Slcan {
        /// The adapter's serial port.
        port: String,
        /// Its serial line speed (USB CDC adapters ignore it).
        serial_baud: u32,
    },
    /// A SocketCAN interface (builds with the `socketcan` feature).
    SocketCan {
        /// The interface (`can0`).
        interface: String,
    },
}

impl std::fmt::Display for ActuatorBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Slcan { port, .. } => f.write_str(port),
            Self::SocketCan { interface } => write!(f, "SocketCAN {interface}"),
        }
    }
}

/// `[hardware.actuator]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuatorSection {
    slcan: Option<String>,
    serial_baud: Option<u32>,
    socketcan: Option<String>,
    #[serde(default)]
    bitrate: CanBitrate,
    motor_id: u32,
    model: ActuatorModel,
    #[serde(default)]
    firmware: ActuatorFirmware,
    drum_radius_m: f64,
    #[serde(default = "default_gear_ratio")]
    gear_ratio: f64,
    #[serde(default)]
    direction: WindingDirection,
    #[serde(default = "default_temperature_offset")]
    temperature_offset: f64,
    #[serde(default = "default_reply_timeout_ms")]
    reply_timeout_ms: f64,
}

fn default_gear_ratio() -> f64 {
    1.0
}
fn default_reply_timeout_ms() -> f64 {
    5.0
}
fn default_temperature_offset() -> f64 {
    -40.0
}

/// `[hardware.actuator]`: one AK drive in MIT mode.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "ActuatorSection")]
pub struct ActuatorSettings {
    /// `slcan = "<port>"` (with `serial_baud`, default 115200) or `socketcan = "<iface>"`:
    /// exactly one.
    pub bus: ActuatorBus,
    /// CAN bit rate. Default 1M (the drives' default).
    pub bitrate: CanBitrate,
    /// The drive's CAN id, 1-254.
    pub motor_id: u32,
    /// The model, for its MIT ranges.
    pub model: ActuatorModel,
    /// The firmware. Default `cubemars`.
    pub firmware: ActuatorFirmware,
    /// Drum radius, m.
    pub drum_radius_m: f64,
    /// Output-shaft turns per drum turn. Default 1 (drum on the flange).
    pub gear_ratio: f64,
    /// Which way reels in. Default `positive`.
    pub direction: WindingDirection,
    /// deg C = temperature byte + this. Default -40 (CubeMars' sample code).
    pub temperature_offset: f64,
    /// A drive reply older than this is stale (the force loop then turns the motor off), ms.
    /// Default 5 (the drive answers each 1 kHz command within a fraction of a millisecond).
    pub reply_timeout_ms: f64,
}

impl TryFrom<ActuatorSection> for ActuatorSettings {
    type Error = String;

    fn try_from(s: ActuatorSection) -> Result<Self, Self::Error> {
        let bus = match (s.slcan, s.socketcan) {
            (Some(port), None) => ActuatorBus::Slcan { port, serial_baud: s.serial_baud.unwrap_or_else(default_baud) },
            (None, Some(interface)) => {
                if s.serial_baud.is_some() {
                    return Err("serial_baud is the SLCAN adapter's line speed: remove it with socketcan".into());
                }
                ActuatorBus::SocketCan { interface }
            }
            (Some(_), Some(_)) => {
                return Err("give one of slcan = \"<port>\" or socketcan = \"<iface>\", not both".into());
            }
            (None, None) => {
                return Err("missing key slcan = \"<port>\" or socketcan = \"<iface>\" (exactly one)".into());
            }
        };
        Ok(Self {
            bus,
            bitrate: s.bitrate,
            motor_id: s.motor_id,
            model: s.model,
            firmware: s.firmware,
            drum_radius_m: s.drum_radius_m,
            gear_ratio: s.gear_ratio,
            direction: s.direction,
            temperature_offset: s.temperature_offset,
            reply_timeout_ms: s.reply_timeout_ms,
        })
    }
}

impl ActuatorSettings {
    /// The driver's configuration; `None` when the model has no published ranges under the
    /// firmware (refused by validation).
    pub fn ak_config(&self) -> Option<AkConfig> {
        let id = u8::try_from(self.motor_id).ok()?;
        let mut config = AkConfig::new(id, self.model.model(), self.firmware.firmware())?;
        config.drum_radius = self.drum_radius_m;
        config.gear_ratio = self.gear_ratio;
        config.direction = match self.direction {
            WindingDirection::Positive => Direction::Positive,
            WindingDirection::Negative => Direction::Negative,
        };
        config.temperature_offset = self.temperature_offset;
        config.reply_timeout = std::time::Duration::from_secs_f64(self.reply_timeout_ms.clamp(1.0, 100.0) / 1e3);
        Some(config)
    }

    fn validate(&self) -> Result<(), HardwareSettingsError> {
        match &self.bus {
            ActuatorBus::Slcan { port, serial_baud } => {
                check_port("hardware.actuator.slcan".into(), port)?;
                check_baud("hardware.actuator.serial_baud".into(), *serial_baud)?;
            }
            ActuatorBus::SocketCan { interface } => {
                // Linux interface names: 1-15 bytes, no '/', no whitespace.
                let ok = !interface.is_empty()
                    && interface.len() <= 15
                    && !interface.bytes().any(|b| b == b'/' || b == b'\0' || b.is_ascii_whitespace());
                if !ok {
                    return Err(invalid(
                        "hardware.actuator.socketcan".into(),
                        format!("{interface:?}"),
                        "a network interface name of 1-15 characters, e.g. \"can0\"",
                    ));
                }
            }
        }
        if !(1..=254).contains(&self.motor_id) {
            return Err(HardwareSettingsError::OutOfRange {
                key: "hardware.actuator.motor_id".into(),
                value: f64::from(self.motor_id),
                allowed: "[1, 254]".into(),
            });
        }
        check_positive("hardware.actuator.drum_radius_m".into(), self.drum_radius_m)?;
        check_positive("hardware.actuator.gear_ratio".into(), self.gear_ratio)?;
        let t = self.temperature_offset;
        if !(t.is_finite() && (-100.0..=100.0).contains(&t)) {
            return Err(HardwareSettingsError::OutOfRange {
                key: "hardware.actuator.temperature_offset".into(),
                value: t,
                allowed: "[-100, 100]".into(),
            });
        }
        let r = self.reply_timeout_ms;
        if !(r.is_finite() && (1.0..=100.0).contains(&r)) {
            return Err(HardwareSettingsError::OutOfRange {
                key: "hardware.actuator.reply_timeout_ms".into(),
                value: r,
                allowed: "[1, 100] ms".into(),
            });
        }
        if self.ak_config().is_none() {
            return Err(invalid(
                "hardware.actuator.firmware".into(),
                format!("{:?}", self.firmware.name()),
                format!("no published MIT ranges for {} under this firmware", self.model.name()),
            ));
        }
        Ok(())
    }
}

/// Byte order of a CAN field as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ByteOrder {
    /// Most significant byte first.
    #[default]
    Big,
    /// Least significant byte first.
    Little,
}

/// `[hardware.load_cell.can]`: where a CAN frame carries the reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanFieldSettings {
    /// The frame's id.
    pub id: u32,
    /// A 29-bit id. Default false.
    #[serde(default)]
    pub extended: bool,
    /// Index of the field's first byte. Default 0.
    #[serde(default)]
    pub offset: u8,
    /// Width, bytes, 1-4.
    pub width: u8,
    /// Two's complement. Default false.
    #[serde(default)]
    pub signed: bool,
    /// `big` or `little`. Default `big`.
    #[serde(default)]
    pub endian: ByteOrder,
}

impl CanFieldSettings {
    /// The driver's field.
    pub fn field(&self) -> CanField {
        CanField {
            id: self.id,
            extended: self.extended,
            offset: self.offset,
            width: self.width,
            signed: self.signed,
            endian: match self.endian {
                ByteOrder::Big => Endian::Big,
                ByteOrder::Little => Endian::Little,
            },
        }
    }
}

/// Where the load cell's readings come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LoadCellSource {
    /// Text lines on a serial port.
    Serial {
        /// The port.
        port: String,
        /// Its line speed.
        baud: u32,
        /// The line's unit.
        format: LineFormat,
    },
    /// A field of a CAN frame on the actuator's bus.
    Can(CanFieldSettings),
}

/// `[hardware.load_cell]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct LoadCellSection {
    serial: Option<String>,
    baud: Option<u32>,
    unit: Option<String>,
    unit_required: Option<bool>,
    can: Option<CanFieldSettings>,
    scale: f64,
    #[serde(default)]
    offset: f64,
}

/// `[hardware.load_cell]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "LoadCellSection")]
pub struct LoadCellSettings {
    /// `serial = "<port>"` (with `baud`, `unit`, `unit_required`) or `can = { ... }`: exactly
    /// one.
    pub source: LoadCellSource,
    /// Newtons per raw unit (positive pulling).
    pub scale: f64,
    /// Newtons added after scaling. Default 0.
    pub offset: f64,
}

impl TryFrom<LoadCellSection> for LoadCellSettings {
    type Error = String;

    fn try_from(s: LoadCellSection) -> Result<Self, Self::Error> {
        let source = match (s.serial, s.can) {
            (Some(port), None) => LoadCellSource::Serial {
                port,
                baud: s.baud.unwrap_or_else(default_baud),
                format: LineFormat { unit: s.unit, unit_required: s.unit_required.unwrap_or(false) },
            },
            (None, Some(field)) => {
                if s.baud.is_some() || s.unit.is_some() || s.unit_required.is_some() {
                    return Err("baud, unit and unit_required are the serial line's: remove them with can".into());
                }
                LoadCellSource::Can(field)
            }
            (Some(_), Some(_)) => return Err("give one of serial = \"<port>\" or can = { ... }, not both".into()),
            (None, None) => {
                return Err("missing key serial = \"<port>\" or can = { id, width, ... } (exactly one)".into());
            }
        };
        Ok(Self { source, scale: s.scale, offset: s.offset })
    }
}

impl LoadCellSettings {
    /// Raw value to newtons.
    pub fn scaling(&self) -> Scaling {
        Scaling { scale: self.scale, offset: self.offset }
    }

    fn validate(&self) -> Result<(), HardwareSettingsError> {
        match &self.source {
            LoadCellSource::Serial { port, baud, format } => {
                check_port("hardware.load_cell.serial".into(), port)?;
                check_baud("hardware.load_cell.baud".into(), *baud)?;
                match &format.unit {
                    Some(unit) => {
                        let ok = !unit.is_empty()
                            && unit.len() <= MAX_UNIT_LEN
                            && unit.bytes().all(|b| b.is_ascii_alphabetic() || b == b'/' || b == b'%');
                        if !ok {
                            return Err(invalid(
                                "hardware.load_cell.unit".into(),
                                format!("{unit:?}"),
                                "1 to 8 ASCII letters, '/' or '%'",
                            ));
                        }
                    }
                    None if format.unit_required => {
                        return Err(invalid(
                            "hardware.load_cell.unit_required".into(),
                            true,
                            "false when no hardware.load_cell.unit is given",
                        ));
                    }
                    None => {}
                }
            }
            LoadCellSource::Can(field) => {
                let id_max: u32 = if field.extended { 1 << 29 } else { 1 << 11 };
                if field.id >= id_max {
                    return Err(HardwareSettingsError::OutOfRange {
                        key: "hardware.load_cell.can.id".into(),
                        value: f64::from(field.id),
                        allowed: format!("[0, {}]", id_max - 1),
                    });
                }
                if !(1..=4).contains(&field.width) {
                    return Err(HardwareSettingsError::OutOfRange {
                        key: "hardware.load_cell.can.width".into(),
                        value: f64::from(field.width),
                        allowed: "[1, 4] bytes".into(),
                    });
                }
                if usize::from(field.offset) + usize::from(field.width) > 8 {
                    return Err(HardwareSettingsError::OutOfRange {
                        key: "hardware.load_cell.can.offset".into(),
                        value: f64::from(field.offset),
                        allowed: format!("[0, {}]: offset + width within the 8 data bytes", 8 - field.width),
                    });
                }
            }
        }
        if !(self.scale.is_finite() && self.scale != 0.0) {
            return Err(HardwareSettingsError::OutOfRange {
                key: "hardware.load_cell.scale".into(),
                value: self.scale,
                allowed: "finite and non-zero".into(),
            });
        }
        if !self.offset.is_finite() || self.offset.abs() > 1e4 {
            return Err(HardwareSettingsError::OutOfRange {
                key: "hardware.load_cell.offset".into(),
                value: self.offset,
                allowed: "[-10000, 10000] N".into(),
            });
        }
        Ok(())
    }
}
