//! The real devices of `device.backend = "hardware"`: their typed `[hardware]` settings and
//! the start-up identification that opens each one through its exo-drivers driver and asks it
//! who it is (issue "Real device backends", item 6). The hardware executor, which runs the
//! control tick and the force loop on these devices, comes next; until then a hardware
//! configuration is checked and identified (`exo-controller --check-config`), not run.
//!
//! ```text
//! [hardware] --serde--> HardwareSettings --validate--> (Config::validate: + drum travel)
//!                                        --identify--> one DeviceReport / IdentifyError per device
//! ```
//!
//! Implements no equation; the devices feed eqs 1-6 of the MFAC paper (IMUs: eq 1, wrench
//! sensors: eq 2, load cell: eq 6) and receive eq 30's force through the force loop.

pub mod emulate;
mod identify;
mod settings;

pub use identify::{
    DEVICE_WAIT, DeviceReport, DeviceRole, DriveBus, HardwareBus, HardwareDevices, HardwareDrive, HardwareImu,
    HardwareLoadCell, HardwareWrench, IdentifyError, IdentifyProblem, identify, open,
};
pub use settings::{
    ActuatorBus, ActuatorFirmware, ActuatorModel, ActuatorSettings, ByteOrder, CanBitrate, CanFieldSettings,
    HardwareSettings, HardwareSettingsError, ImuChecksum, ImuRole, ImuSet, ImuSettings, LoadCellSettings,
    LoadCellSource, SERIAL_BAUDS, VN100_BASE_RATE_HZ, VN100_PACKET_BYTES, WindingDirection, WrenchAddress, WrenchRole,
    WrenchSet, WrenchSettings,
};
