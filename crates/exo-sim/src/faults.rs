//! Fault injection, scheduled by simulated time: what a supervisor must survive on the real
//! device. A sensor can stop answering (the trait returns a [`Timeout`](ErrorKind::Timeout) or
//! [`Disconnected`](ErrorKind::Disconnected) error), return NaN, freeze (its timestamp stops:
//! readings go stale; or its value sticks while the timestamp runs on), spike (one or more
//! readings offset by a large amount), or arrive late (each reading is one sampled `delay`
//! earlier, with that older timestamp). The actuator can stop responding (commands and state
//! reads time out, the drive keeps its last command) or report fault flags (and disable its
//! output while they are set).

use core::time::Duration;

use exo_hal::{ErrorKind, FaultFlags};

/// The simulator's IMUs, in [`exo_core::imu::ImuLayout::exo_muscle`] order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImuSite {
    /// On the thigh.
    Thigh = 0,
    /// On the calf.
    Calf = 1,
    /// On the rear part of the shoe.
    RearShoe = 2,
    /// On the front part of the shoe.
    FrontShoe = 3,
}

impl ImuSite {
    /// All sites, in layout order.
    pub const ALL: [Self; 4] = [Self::Thigh, Self::Calf, Self::RearShoe, Self::FrontShoe];

    /// Name used in errors.
    pub fn name(self) -> &'static str {
        match self {
            Self::Thigh => "thigh IMU",
            Self::Calf => "calf IMU",
            Self::RearShoe => "rear shoe IMU",
            Self::FrontShoe => "front shoe IMU",
        }
    }
}

/// A sensor of the simulated device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SensorId {
    /// One of the four IMUs.
    Imu(ImuSite),
    /// The front FT sensor of the shoe.
    WrenchFront,
    /// The rear FT sensor of the shoe.
    WrenchRear,
    /// The tendon's load cell.
    LoadCell,
}

impl SensorId {
    /// Name used in errors.
    pub fn name(self) -> &'static str {
        match self {
            Self::Imu(site) => site.name(),
            Self::WrenchFront => "front FT sensor",
            Self::WrenchRear => "rear FT sensor",
            Self::LoadCell => "load cell",
        }
    }
}

/// How a sensor misbehaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// Reads fail with [`ErrorKind::Timeout`].
    Timeout,
    /// Reads fail with [`ErrorKind::Disconnected`].
    Disconnected,
    /// Readings are NaN.
    NotANumber,
    /// No new readings: the last one (and its timestamp) is returned, going stale.
    FreezeTimestamp,
    /// The value sticks at the last good one; timestamps keep advancing.
    FreezeValue,
    /// Readings are offset by `magnitude` (degrees of yaw for an IMU, N of `f_z` for an FT
    /// sensor, N for the load cell).
    Spike {
        /// The offset.
        magnitude: f64,
    },
    /// Each reading is the one sampled `delay` earlier, with its older timestamp.
    Late {
        /// The delay (at most [`MAX_DELAY`]).
        delay: Duration,
    },
}

/// How the actuator misbehaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActuatorFault {
    /// Commands and state reads fail with [`ErrorKind::Timeout`]; the drive keeps its last
    /// command.
    Unresponsive,
    /// The drive reports these flags and disables its output while they are set.
    Flags(FaultFlags),
}

/// What a scheduled fault hits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultTarget {
    /// A sensor fault.
    Sensor(SensorId, SensorFault),
    /// An actuator fault.
    Actuator(ActuatorFault),
}

/// One fault over a time window. In a configuration file it is a `[[sim.faults]]` entry
/// ([`FaultEntry`]), converted once, at load.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(try_from = "FaultEntry")]
pub struct ScheduledFault {
    /// What happens.
    pub target: FaultTarget,
    /// When it starts (simulated time).
    pub start: Duration,
    /// How long it lasts; `None`: until the end of the run.
    pub duration: Option<Duration>,
}

impl ScheduledFault {
    fn active(&self, t: Duration) -> bool {
        t >= self.start && self.duration.is_none_or(|d| t < self.start.saturating_add(d))
    }
}

/// The longest delay a [`SensorFault::Late`] can impose.
pub const MAX_DELAY: Duration = Duration::from_millis(250);

/// A bad fault schedule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultError {
    /// A spike magnitude that is not finite.
    #[error("fault {index}: spike magnitude must be finite, got {value}")]
    SpikeMagnitude {
        /// Index in the schedule.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A delay that is zero or too long.
    #[error("fault {index}: delay must be in (0, {max_ms}] ms, got {delay_ms} ms")]
    Delay {
        /// Index in the schedule.
        index: usize,
        /// The delay, ms.
        delay_ms: f64,
        /// The largest allowed, ms.
        max_ms: f64,
    },
    /// A zero-length window.
    #[error("fault {index}: duration must be > 0 when given")]
    EmptyWindow {
        /// Index in the schedule.
        index: usize,
    },
}

/// Faults by time. Looked up every tick without allocation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultSchedule {
    faults: Vec<ScheduledFault>,
}

impl FaultSchedule {
    /// No faults.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a sensor fault from `start` for `duration` (`None`: to the end).
    #[must_use]
    pub fn sensor(mut self, sensor: SensorId, fault: SensorFault, start: Duration, duration: Option<Duration>) -> Self {
        self.faults.push(ScheduledFault { target: FaultTarget::Sensor(sensor, fault), start, duration });
        self
    }

    /// Adds an actuator fault from `start` for `duration` (`None`: to the end).
    #[must_use]
    pub fn actuator(mut self, fault: ActuatorFault, start: Duration, duration: Option<Duration>) -> Self {
        self.faults.push(ScheduledFault { target: FaultTarget::Actuator(fault), start, duration });
        self
    }

    /// The scheduled faults.
    pub fn faults(&self) -> &[ScheduledFault] {
        &self.faults
    }

    /// Checks every entry; the error names the first bad one by index.
    pub fn validate(&self) -> Result<(), FaultError> {
        for (index, f) in self.faults.iter().enumerate() {
            if f.duration == Some(Duration::ZERO) {
                return Err(FaultError::EmptyWindow { index });
            }
            match f.target {
                FaultTarget::Sensor(_, SensorFault::Spike { magnitude }) if !magnitude.is_finite() => {
                    return Err(FaultError::SpikeMagnitude { index, value: magnitude });
                }
                FaultTarget::Sensor(_, SensorFault::Late { delay }) if delay.is_zero() || delay > MAX_DELAY => {
                    return Err(FaultError::Delay {
                        index,
                        delay_ms: delay.as_secs_f64() * 1e3,
                        max_ms: MAX_DELAY.as_secs_f64() * 1e3,
                    });
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// The first fault of `sensor` active at `t`.
    pub fn sensor_fault(&self, sensor: SensorId, t: Duration) -> Option<SensorFault> {
        self.faults.iter().find_map(|f| match f.target {
            FaultTarget::Sensor(s, fault) if s == sensor && f.active(t) => Some(fault),
            _ => None,
        })
    }

    /// Whether the actuator is unresponsive at `t`, and the union of its active fault flags.
    pub fn actuator_faults(&self, t: Duration) -> (bool, FaultFlags) {
        let mut unresponsive = false;
        let mut flags = FaultFlags::NONE;
        for f in self.faults.iter().filter(|f| f.active(t)) {
            match f.target {
                FaultTarget::Actuator(ActuatorFault::Unresponsive) => unresponsive = true,
                FaultTarget::Actuator(ActuatorFault::Flags(fl)) => flags = flags.union(fl),
                FaultTarget::Sensor(..) => {}
            }
        }
        (unresponsive, flags)
    }
}

impl SensorFault {
    /// The read error this fault produces, if it is one.
    pub fn error_kind(&self) -> Option<ErrorKind> {
        match self {
            Self::Timeout => Some(ErrorKind::Timeout),
            Self::Disconnected => Some(ErrorKind::Disconnected),
            _ => None,
        }
    }
}

/// The device a `[[sim.faults]]` entry strikes, as the configuration names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
pub enum FaultSite {
    /// `imu.thigh`.
    #[serde(rename = "imu.thigh")]
    ImuThigh,
    /// `imu.calf`.
    #[serde(rename = "imu.calf")]
    ImuCalf,
    /// `imu.rear_shoe`.
    #[serde(rename = "imu.rear_shoe")]
    ImuRearShoe,
    /// `imu.front_shoe`.
    #[serde(rename = "imu.front_shoe")]
    ImuFrontShoe,
    /// `wrench.front`.
    #[serde(rename = "wrench.front")]
    WrenchFront,
    /// `wrench.rear`.
    #[serde(rename = "wrench.rear")]
    WrenchRear,
    /// `load_cell`.
    #[serde(rename = "load_cell")]
    LoadCell,
    /// `actuator`.
    #[serde(rename = "actuator")]
    Actuator,
}

impl FaultSite {
    /// The sensor, or `None` for the actuator.
    pub fn sensor(self) -> Option<SensorId> {
        Some(match self {
            Self::ImuThigh => SensorId::Imu(ImuSite::Thigh),
            Self::ImuCalf => SensorId::Imu(ImuSite::Calf),
            Self::ImuRearShoe => SensorId::Imu(ImuSite::RearShoe),
            Self::ImuFrontShoe => SensorId::Imu(ImuSite::FrontShoe),
            Self::WrenchFront => SensorId::WrenchFront,
            Self::WrenchRear => SensorId::WrenchRear,
            Self::LoadCell => SensorId::LoadCell,
            Self::Actuator => return None,
        })
    }
}

/// What a `[[sim.faults]]` entry does, as the configuration names it: a sensor fault
/// ([`SensorFault`]) or an actuator fault ([`ActuatorFault`], a drive flag by its name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Sensor: [`SensorFault::Timeout`].
    Timeout,
    /// Sensor: [`SensorFault::Disconnected`].
    Disconnected,
    /// Sensor: [`SensorFault::NotANumber`].
    Nan,
    /// Sensor: [`SensorFault::FreezeTimestamp`].
    FreezeTimestamp,
    /// Sensor: [`SensorFault::FreezeValue`].
    FreezeValue,
    /// Sensor: [`SensorFault::Spike`] by `magnitude`.
    Spike,
    /// Sensor: [`SensorFault::Late`] by `delay_ms`.
    Late,
    /// Actuator: [`ActuatorFault::Unresponsive`].
    Unresponsive,
    /// Actuator: [`FaultFlags::OVER_CURRENT`].
    OverCurrent,
    /// Actuator: [`FaultFlags::OVER_TEMPERATURE`].
    OverTemperature,
    /// Actuator: [`FaultFlags::FOLLOWING_ERROR`].
    FollowingError,
    /// Actuator: [`FaultFlags::POSITION_LIMIT`].
    PositionLimit,
    /// Actuator: [`FaultFlags::UNDER_VOLTAGE`].
    UnderVoltage,
    /// Actuator: [`FaultFlags::DRIVE`].
    Drive,
}

/// Spike magnitude unless configured (deg of yaw, N).
pub const DEFAULT_SPIKE: f64 = 100.0;
/// Delay of a late sensor unless configured, ms.
pub const DEFAULT_DELAY_MS: f64 = 50.0;

/// A `[[sim.faults]]` entry as written in the file; [`ScheduledFault`] is what it means.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEntry {
    /// The device.
    pub target: FaultSite,
    /// What it does.
    pub kind: FaultKind,
    /// Start, s of simulated time, in [0, 86400].
    pub start_s: f64,
    /// Length, s, in (0, 86400]; absent: to the end.
    pub duration_s: Option<f64>,
    /// Spike magnitude (deg of yaw, N), in [-1e4, 1e4]. Default [`DEFAULT_SPIKE`].
    pub magnitude: Option<f64>,
    /// Late delay, ms, in (0, 250]. Default [`DEFAULT_DELAY_MS`].
    pub delay_ms: Option<f64>,
}

/// Why a `[[sim.faults]]` entry means nothing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultEntryError {
    /// A number out of its range.
    #[error("{key} = {value} is outside {allowed}")]
    OutOfRange {
        /// The key of the entry.
        key: &'static str,
        /// The value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// A kind that does not apply to the target.
    #[error("kind {kind:?} does not apply to {target:?}: {allowed}")]
    KindForTarget {
        /// The kind.
        kind: FaultKind,
        /// The target.
        target: FaultSite,
        /// The kinds that do.
        allowed: &'static str,
    },
}

const SENSOR_KINDS: &str = "a sensor takes timeout, disconnected, nan, freeze_timestamp, freeze_value, spike or late";
const ACTUATOR_KINDS: &str =
    "the actuator takes unresponsive, over_current, over_temperature, following_error, position_limit, under_voltage or drive";

fn within(key: &'static str, value: f64, lo: f64, hi: f64, open_low: bool, allowed: &'static str) -> Result<f64, FaultEntryError> {
    let above = if open_low { value > lo } else { value >= lo };
    if value.is_finite() && above && value <= hi { Ok(value) } else { Err(FaultEntryError::OutOfRange { key, value, allowed }) }
}

impl TryFrom<FaultEntry> for ScheduledFault {
    type Error = FaultEntryError;

    fn try_from(e: FaultEntry) -> Result<Self, Self::Error> {
        let start = Duration::from_secs_f64(within("start_s", e.start_s, 0.0, 86_400.0, false, "[0, 86400]")?);
        let duration = match e.duration_s {
            Some(d) => Some(Duration::from_secs_f64(within("duration_s", d, 0.0, 86_400.0, true, "(0, 86400]")?)),
            None => None,
        };
        let magnitude = within("magnitude", e.magnitude.unwrap_or(DEFAULT_SPIKE), -1e4, 1e4, false, "[-10000, 10000]")?;
        let delay_ms = within("delay_ms", e.delay_ms.unwrap_or(DEFAULT_DELAY_MS), 0.0, 250.0, true, "(0, 250]")?;
        let wrong = |allowed| FaultEntryError::KindForTarget { kind: e.kind, target: e.target, allowed };
        let target = match e.target.sensor() {
            Some(id) => FaultTarget::Sensor(
                id,
                match e.kind {
                    FaultKind::Timeout => SensorFault::Timeout,
                    FaultKind::Disconnected => SensorFault::Disconnected,
                    FaultKind::Nan => SensorFault::NotANumber,
                    FaultKind::FreezeTimestamp => SensorFault::FreezeTimestamp,
                    FaultKind::FreezeValue => SensorFault::FreezeValue,
                    FaultKind::Spike => SensorFault::Spike { magnitude },
                    FaultKind::Late => SensorFault::Late { delay: Duration::from_secs_f64(delay_ms / 1e3) },
                    _ => return Err(wrong(SENSOR_KINDS)),
                },
            ),
            None => FaultTarget::Actuator(match e.kind {
                FaultKind::Unresponsive => ActuatorFault::Unresponsive,
                FaultKind::OverCurrent => ActuatorFault::Flags(FaultFlags::OVER_CURRENT),
                FaultKind::OverTemperature => ActuatorFault::Flags(FaultFlags::OVER_TEMPERATURE),
                FaultKind::FollowingError => ActuatorFault::Flags(FaultFlags::FOLLOWING_ERROR),
                FaultKind::PositionLimit => ActuatorFault::Flags(FaultFlags::POSITION_LIMIT),
                FaultKind::UnderVoltage => ActuatorFault::Flags(FaultFlags::UNDER_VOLTAGE),
                FaultKind::Drive => ActuatorFault::Flags(FaultFlags::DRIVE),
                _ => return Err(wrong(ACTUATOR_KINDS)),
            }),
        };
        Ok(Self { target, start, duration })
    }
}

impl FromIterator<ScheduledFault> for FaultSchedule {
    fn from_iter<I: IntoIterator<Item = ScheduledFault>>(faults: I) -> Self {
        Self { faults: faults.into_iter().collect() }
    }
}
