//! The simulated devices: handles that implement the device traits on the simulator's output
//! registers. The simulator writes each sensor's latest sample (or its fault) into a port after
//! every step, and reads the actuator's pending command before the next; the handles read and
//! write those ports through [`Register`]s, without allocation. Handles share the ports through
//! an `Arc` and are `Send`, so a runtime can move them to different threads as it would real
//! drivers: the IMUs and shoe sensors to the 100 Hz control thread, the load cell and the drive
//! to the 1 kHz force-loop thread, while the simulator advances on its own schedule.

use core::time::Duration;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use exo_core::imu::EulerYpr;
use exo_core::kinematics::Wrench;

use crate::faults::{ImuSite, SensorId};
use exo_hal::{
    ActuatorCommand, ActuatorState, Clock, ErrorKind, ErrorType, LoadCell, OrientationSensor, Stamped,
    TendonActuator, WrenchSensor,
};

/// A failure of a simulated device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("simulated {device}: {kind}")]
pub struct SimDeviceError {
    /// Which device.
    pub device: &'static str,
    /// What kind of failure.
    pub kind: ErrorKind,
}

impl exo_hal::Error for SimDeviceError {
    fn kind(&self) -> ErrorKind {
        self.kind
    }
}

/// One value shared between the simulator and a device handle: a `Copy` value behind a mutex
/// held only for the copy (uncontended in lock-step use; never held across a call). A poisoned
/// lock is still read: the value is plain data and always whole.
#[derive(Debug)]
pub(crate) struct Register<T: Copy>(Mutex<T>);

impl<T: Copy> Register<T> {
    pub(crate) const fn new(value: T) -> Self {
        Self(Mutex::new(value))
    }

    fn lock(&self) -> MutexGuard<'_, T> {
        self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    pub(crate) fn get(&self) -> T {
        *self.lock()
    }

    pub(crate) fn set(&self, value: T) {
        *self.lock() = value;
    }

    /// Changes the value in place under one lock.
    fn update(&self, change: impl FnOnce(&mut T)) {
        change(&mut self.lock());
    }
}

impl<T: Copy> Register<Option<T>> {
    pub(crate) fn take(&self) -> Option<T> {
        self.lock().take()
    }
}

/// What a sensor shows: its latest sample and its current error.
#[derive(Debug, Clone, Copy)]
struct Output<T: Copy> {
    latest: Option<Stamped<T>>,
    error: Option<ErrorKind>,
}

/// One sensor's output register: the sample and the error in one register, so that a reading
/// and a publication each take one lock.
#[derive(Debug)]
pub(crate) struct SensorPort<T: Copy>(Register<Output<T>>);

impl<T: Copy> SensorPort<T> {
    fn new() -> Self {
        Self(Register::new(Output { latest: None, error: None }))
    }

    /// The device fails with `kind` until it answers again; its last sample is kept.
    pub(crate) fn fail(&self, kind: ErrorKind) {
        self.0.update(|o| o.error = Some(kind));
    }

    /// The device answers: no error, and `sample`, if any, is its latest.
    pub(crate) fn answer(&self, sample: Option<Stamped<T>>) {
        self.0.update(|o| {
            o.error = None;
            if sample.is_some() {
                o.latest = sample;
            }
        });
    }

    /// The current error, if any.
    fn error(&self) -> Option<ErrorKind> {
        self.0.get().error
    }

    fn read(&self, device: &'static str) -> Result<Stamped<T>, SimDeviceError> {
        let Output { latest, error } = self.0.get();
        if let Some(kind) = error {
            return Err(SimDeviceError { device, kind });
        }
        // Nothing sampled yet: the device has not answered.
        latest.ok_or(SimDeviceError { device, kind: ErrorKind::Timeout })
    }
}

/// The actuator's registers.
#[derive(Debug)]
pub(crate) struct ActuatorPort {
    pub(crate) pending: Register<Option<ActuatorCommand>>,
    pub(crate) state: SensorPort<ActuatorState>,
}

/// All registers of the simulated device.
#[derive(Debug)]
pub(crate) struct Ports {
    /// The simulated time of the last step, ns: read by every clock query, so an atomic.
    pub(crate) time_ns: AtomicU64,
    pub(crate) imus: [SensorPort<EulerYpr>; 4],
    pub(crate) wrench_front: SensorPort<Wrench>,
    pub(crate) wrench_rear: SensorPort<Wrench>,
    pub(crate) load_cell: SensorPort<f64>,
    pub(crate) actuator: ActuatorPort,
}

impl Ports {
    pub(crate) fn new() -> Self {
        Self {
            time_ns: AtomicU64::new(0),
            imus: [SensorPort::new(), SensorPort::new(), SensorPort::new(), SensorPort::new()],
            wrench_front: SensorPort::new(),
            wrench_rear: SensorPort::new(),
            load_cell: SensorPort::new(),
            actuator: ActuatorPort { pending: Register::new(None), state: SensorPort::new() },
        }
    }
}

/// The simulation's clock: the simulated time of the last step.
#[derive(Debug, Clone)]
pub struct SimClock {
    ports: Arc<Ports>,
}

impl Clock for SimClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.ports.time_ns.load(Ordering::Acquire))
    }
}

/// A simulated IMU.
#[derive(Debug, Clone)]
pub struct SimImu {
    ports: Arc<Ports>,
    site: ImuSite,
}

impl SimImu {
    /// Which IMU.
    pub fn site(&self) -> ImuSite {
        self.site
    }
}

impl ErrorType for SimImu {
    type Error = SimDeviceError;
}

impl OrientationSensor for SimImu {
    fn read_orientation(&mut self) -> Result<Stamped<EulerYpr>, Self::Error> {
        self.ports.imus[self.site as usize].read(self.site.name())
    }
}

/// A simulated 6-axis FT sensor.
#[derive(Debug, Clone)]
pub struct SimWrenchSensor {
    ports: Arc<Ports>,
    front: bool,
}

impl ErrorType for SimWrenchSensor {
    type Error = SimDeviceError;
}

impl WrenchSensor for SimWrenchSensor {
    fn read_wrench(&mut self) -> Result<Stamped<Wrench>, Self::Error> {
        if self.front {
            self.ports.wrench_front.read(SensorId::WrenchFront.name())
        } else {
            self.ports.wrench_rear.read(SensorId::WrenchRear.name())
        }
    }
}

/// The simulated load cell.
#[derive(Debug, Clone)]
pub struct SimLoadCell {
    ports: Arc<Ports>,
}

impl ErrorType for SimLoadCell {
    type Error = SimDeviceError;
}

impl LoadCell for SimLoadCell {
    fn read_force(&mut self) -> Result<Stamped<f64>, Self::Error> {
        self.ports.load_cell.read(SensorId::LoadCell.name())
    }
}

/// The simulated tendon actuator.
#[derive(Debug, Clone)]
pub struct SimActuator {
    ports: Arc<Ports>,
}

const ACTUATOR: &str = "tendon actuator";

impl ErrorType for SimActuator {
    type Error = SimDeviceError;
}

impl TendonActuator for SimActuator {
    fn command(&mut self, command: ActuatorCommand) -> Result<(), Self::Error> {
        let port = &self.ports.actuator;
        if let Some(kind) = port.state.error() {
            return Err(SimDeviceError { device: ACTUATOR, kind });
        }
        port.pending.set(Some(command));
        Ok(())
    }

    fn state(&mut self) -> Result<Stamped<ActuatorState>, Self::Error> {
        self.ports.actuator.state.read(ACTUATOR)
    }
}

/// Handles to every simulated device, for the code under test to own.
#[derive(Debug, Clone)]
pub struct SimDevices {
    /// The simulated time.
    pub clock: SimClock,
    /// The four IMUs, in [`exo_core::imu::ImuLayout::exo_muscle`] order.
    pub imus: [SimImu; 4],
    /// Front FT sensor.
    pub wrench_front: SimWrenchSensor,
    /// Rear FT sensor.
    pub wrench_rear: SimWrenchSensor,
    /// Tendon load cell.
    pub load_cell: SimLoadCell,
    /// Tendon actuator.
    pub actuator: SimActuator,
}

impl SimDevices {
    pub(crate) fn new(ports: &Arc<Ports>) -> Self {
        let imu = |site| SimImu { ports: Arc::clone(ports), site };
        Self {
            clock: SimClock { ports: Arc::clone(ports) },
            imus: ImuSite::ALL.map(imu),
            wrench_front: SimWrenchSensor { ports: Arc::clone(ports), front: true },
            wrench_rear: SimWrenchSensor { ports: Arc::clone(ports), front: false },
            load_cell: SimLoadCell { ports: Arc::clone(ports) },
            actuator: SimActuator { ports: Arc::clone(ports) },
        }
    }
}
