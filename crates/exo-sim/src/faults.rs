//! Fault injection, scheduled by simulated time: what a supervisor must survive on the real
//! device. A sensor can stop answering (the trait returns a [`Timeout`](ErrorKind::Timeout) or
//! [`Disconnected`](ErrorKind::Disconnected) error), return NaN, freeze (its timestamp stops:
//! readings go stale; or its value sticks while the timestamp runs on), spike (one or more
//! readings offset by a large amount), or arrive late (each reading is one sampled `delay`
//! earlier, with that older timestamp). The actuator can stop responding (commands and state
//! reads time out, the drive keeps its last command) or report fault flags (and disable its
//! output while they are set).

use core::time::Duration;

use crate::{ErrorKind, FaultFlags};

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

/// One fault over a time window.
#[derive(Debug, Clone, Copy, PartialEq)]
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
