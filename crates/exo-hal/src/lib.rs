#![doc = include_str!("../README.md")]

use core::fmt::Debug;
use core::time::Duration;

pub mod actuator;
pub mod check;
pub mod sensors;
mod stamped;

pub use actuator::{ActuatorCommand, ActuatorState, CommandMode, FaultFlags, TendonActuator};
pub use check::CheckError;
pub use sensors::{LoadCell, OrientationSensor, WrenchSensor};
pub use stamped::Stamped;

/// What kind of failure a device error is, for the supervisor to act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// The device did not answer in time.
    Timeout,
    /// The link to the device is gone (cable, port, bus).
    Disconnected,
    /// The device answered with a value outside its physical or configured range.
    OutOfRange,
    /// The device answered with a frame that does not parse (checksum, length, framing).
    Protocol,
    /// The bus is off (CAN error-passive to bus-off).
    BusOff,
    /// Anything else.
    Other,
}

impl core::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Timeout => "timeout",
            Self::Disconnected => "disconnected",
            Self::OutOfRange => "out of range",
            Self::Protocol => "protocol",
            Self::BusOff => "bus off",
            Self::Other => "other",
        })
    }
}

/// The error contract every device family shares: a backend's error, whatever it carries,
/// says what kind of failure it is.
pub trait Error: Debug {
    /// The kind of this failure.
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

/// The error type of a device, shared by all the device traits it implements (embedded-hal's
/// `ErrorType`): a CAN drive that is both a [`LoadCell`] and a [`TendonActuator`] has one error.
pub trait ErrorType {
    /// The backend's error, which says its [`ErrorKind`].
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// A monotonic time source. The runtime asks it for the time instead of the OS, so a simulated
/// device can run faster than real time and tests are repeatable.
pub trait Clock {
    /// Time since this clock's epoch (start-up for a device, zero for a simulation).
    fn now(&self) -> Duration;
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now(&self) -> Duration {
        (**self).now()
    }
}

impl<C: Clock + ?Sized> Clock for &mut C {
    fn now(&self) -> Duration {
        (**self).now()
    }
}

/// The operating system's monotonic clock, with its epoch at construction.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    epoch: std::time::Instant,
}

impl MonotonicClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        Self { epoch: std::time::Instant::now() }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }
}

/// A clock that moves only when told to: the time base of simulations and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ManualClock {
    now: Duration,
}

impl ManualClock {
    /// A clock at time zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Moves the clock forward by `dt`.
    pub fn advance(&mut self, dt: Duration) {
        self.now = self.now.saturating_add(dt);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        self.now
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_moves_only_when_advanced() {
        let mut clock = ManualClock::new();
        assert_eq!(clock.now(), Duration::ZERO);
        clock.advance(Duration::from_millis(10));
        clock.advance(Duration::from_millis(1));
        assert_eq!(clock.now(), Duration::from_millis(11));
    }

    #[test]
    fn monotonic_clock_does_not_go_back() {
        let clock = MonotonicClock::new();
        let a = clock.now();
        assert!(clock.now() >= a);
    }

    #[test]
    fn error_kinds_read_as_words() {
        assert_eq!(ErrorKind::BusOff.to_string(), "bus off");
        assert_eq!(ErrorKind::Timeout.kind(), ErrorKind::Timeout);
    }
}
