//! The simulated backend of the runtime: builds the [`exo_hal::sim::Simulator`] that the
//! `[sim]` section of the configuration describes (subject, motion, seed, fault schedule). The
//! controller drives it only through the device traits (STYLE.md item 10: the simulator replaces
//! sensors and actuators, nothing else). No equation of its own.

use core::time::Duration;

use exo_core::scaling::SubjectBody;
use exo_hal::FaultFlags;
use exo_hal::sim::{ActuatorFault, FaultSchedule, ImuSite, MotionKind, Preset, SensorFault, SensorId, SimConfig, SubjectSpec};

use crate::config::{Config, FaultConfig};

/// The template leg URDF the simulated subjects are scaled from.
pub const TEMPLATE_URDF: &str = include_str!("../../../tests/fixtures/lower_limb.urdf");

/// Which key of a fault entry is wrong, with what is allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKeyError {
    /// `target`.
    Target(&'static str),
    /// `kind`.
    Kind(&'static str),
}

const TARGETS: &str = "one of imu.thigh, imu.calf, imu.rear_shoe, imu.front_shoe, wrench.front, wrench.rear, load_cell, actuator";
const SENSOR_KINDS: &str = "one of timeout, disconnected, nan, freeze_timestamp, freeze_value, spike, late";
const ACTUATOR_KINDS: &str =
    "one of unresponsive, over_current, over_temperature, following_error, position_limit, under_voltage, drive";

/// What a fault entry does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultTargetKind {
    /// A sensor fault.
    Sensor(SensorId, SensorFault),
    /// An actuator fault.
    Actuator(ActuatorFault),
}

/// Parses a `[[sim.faults]]` entry's target and kind.
pub fn fault_target(f: &FaultConfig) -> Result<FaultTargetKind, FaultKeyError> {
    let sensor = match f.target.as_str() {
        "imu.thigh" => Some(SensorId::Imu(ImuSite::Thigh)),
        "imu.calf" => Some(SensorId::Imu(ImuSite::Calf)),
        "imu.rear_shoe" => Some(SensorId::Imu(ImuSite::RearShoe)),
        "imu.front_shoe" => Some(SensorId::Imu(ImuSite::FrontShoe)),
        "wrench.front" => Some(SensorId::WrenchFront),
        "wrench.rear" => Some(SensorId::WrenchRear),
        "load_cell" => Some(SensorId::LoadCell),
        "actuator" => None,
        _ => return Err(FaultKeyError::Target(TARGETS)),
    };
    match sensor {
        Some(id) => {
            let fault = match f.kind.as_str() {
                "timeout" => SensorFault::Timeout,
                "disconnected" => SensorFault::Disconnected,
                "nan" => SensorFault::NotANumber,
                "freeze_timestamp" => SensorFault::FreezeTimestamp,
                "freeze_value" => SensorFault::FreezeValue,
                "spike" => SensorFault::Spike { magnitude: f.magnitude.unwrap_or(100.0) },
                "late" => SensorFault::Late { delay: Duration::from_secs_f64(f.delay_ms.unwrap_or(50.0) / 1e3) },
                _ => return Err(FaultKeyError::Kind(SENSOR_KINDS)),
            };
            Ok(FaultTargetKind::Sensor(id, fault))
        }
        None => {
            let fault = match f.kind.as_str() {
                "unresponsive" => ActuatorFault::Unresponsive,
                "over_current" => ActuatorFault::Flags(FaultFlags::OVER_CURRENT),
                "over_temperature" => ActuatorFault::Flags(FaultFlags::OVER_TEMPERATURE),
                "following_error" => ActuatorFault::Flags(FaultFlags::FOLLOWING_ERROR),
                "position_limit" => ActuatorFault::Flags(FaultFlags::POSITION_LIMIT),
                "under_voltage" => ActuatorFault::Flags(FaultFlags::UNDER_VOLTAGE),
                "drive" => ActuatorFault::Flags(FaultFlags::DRIVE),
                _ => return Err(FaultKeyError::Kind(ACTUATOR_KINDS)),
            };
            Ok(FaultTargetKind::Actuator(fault))
        }
    }
}

/// The simulator configuration of a validated `config` (device worn).
pub fn sim_config(config: &Config) -> Result<SimConfig, String> {
    let sim = config.sim.as_ref().ok_or("the configuration has no [sim] section")?;
    let spec = match Preset::parse(&sim.subject) {
        Some(p) => SubjectSpec::preset(p),
        None => SubjectSpec::custom("custom", SubjectBody::new(sim.height_m.unwrap_or(1.75), sim.mass_kg.unwrap_or(75.0)), sim.seed),
    };
    let motion = MotionKind::parse(&sim.motion).ok_or_else(|| format!("sim.motion {:?} is unknown", sim.motion))?;
    let mut sc = SimConfig::new(spec, TEMPLATE_URDF, motion);
    sc.seed = sim.seed;
    sc.device_worn = true;
    let mut schedule = FaultSchedule::new();
    for (i, f) in sim.faults.iter().enumerate() {
        let start = Duration::from_secs_f64(f.start_s);
        let duration = f.duration_s.map(Duration::from_secs_f64);
        schedule = match fault_target(f).map_err(|e| format!("sim.faults[{i}]: {e:?}"))? {
            FaultTargetKind::Sensor(id, fault) => schedule.sensor(id, fault, start, duration),
            FaultTargetKind::Actuator(fault) => schedule.actuator(fault, start, duration),
        };
    }
    sc.faults = schedule;
    Ok(sc)
}
