//! The replay backend: the raw sensor readings of each recorded tick (IMU
//! Euler angles, shoe wrenches, load cell, drive state, their timestamps and device statuses,
//! the force loop's fault bits and the outside request, all in [`TickRecord`]) are fed through
//! the same [`ControlTick`] again, so a session can be re-run offline with other settings.
//! With the recorded settings the outputs are reproduced bit for bit (timing fields aside:
//! wake-up latency, compute and solver time, overruns, dropped records; the electrical power
//! is a measurement and is copied). IPC law and w_r changes are not in the record, so a
//! session with such commands replays with the configured law throughout. No equation of its
//! own.
//!
//! From an MCAP log ([`replay_file`]): the raw readings are on `/exo/sensors`, the wrenches,
//! load cell and drive state on `/exo/wrenches` and `/exo/actuator`, and
//! [`exo_log::TickReader`] gives every field back bit for bit, non-finite readings (a NaN
//! or infinite sensor value) included: JSON writes them as `null`, `/exo/sensors.non_finite`
//! keeps their bits. Logs written before `TickRecord` v3 have no `/exo/sensors` and are
//! refused.

use std::path::Path;

use exo_core::imu::EulerYpr;
use exo_hal::{ActuatorState, FaultFlags};

use crate::checks::{Reading, SensorFrame, error_of_status};
use crate::config::Config;
use crate::sides::{ControllerError, leg_model, load_gpr};
use exo_record::{TickRecord, sensor};
use crate::supervisor::Request;
use crate::tick::ControlTick;

/// The inputs of a recorded tick: its sensor frame, the force loop's fault bits, the request.
pub fn inputs_of(r: &TickRecord) -> (SensorFrame, u32, Request) {
    let ns = core::time::Duration::from_nanos;
    let mut frame = SensorFrame { now: ns(r.time_ns), ..SensorFrame::default() };
    for (k, imu) in frame.imus.iter_mut().enumerate() {
        let e = &r.imu_euler_deg[3 * k..3 * k + 3];
        *imu = Reading {
            value: EulerYpr::new(e[0], e[1], e[2]),
            timestamp: ns(r.sensor_time_ns[sensor::IMU0 + k]),
            error: error_of_status(r.sensor_status[sensor::IMU0 + k]),
        };
    }
    frame.wrench_front = Reading { value: r.wrench_front, timestamp: ns(r.sensor_time_ns[sensor::WRENCH_FRONT]), error: error_of_status(r.sensor_status[sensor::WRENCH_FRONT]) };
    frame.wrench_rear = Reading { value: r.wrench_rear, timestamp: ns(r.sensor_time_ns[sensor::WRENCH_REAR]), error: error_of_status(r.sensor_status[sensor::WRENCH_REAR]) };
    frame.load_cell = Reading { value: r.force_measured, timestamp: ns(r.sensor_time_ns[sensor::LOAD_CELL]), error: error_of_status(r.sensor_status[sensor::LOAD_CELL]) };
    let faults = FaultFlags::from_bits(u16::try_from(r.actuator_faults).unwrap_or(u16::MAX)).unwrap_or(FaultFlags::DRIVE);
    frame.actuator = Reading {
        value: ActuatorState { position: r.motor_position, velocity: r.motor_velocity, current: r.motor_current, faults },
        timestamp: ns(r.time_ns),
        error: error_of_status(r.sensor_status[sensor::ACTUATOR]),
    };
    let request = Request::from_code(r.request);
    (frame, r.force_loop_faults, request)
}

/// `a` with the timing fields of `b` (the fields a replay does not reproduce).
fn with_timing_of(a: &TickRecord, b: &TickRecord) -> TickRecord {
    TickRecord {
        wake_latency: b.wake_latency,
        compute_time: b.compute_time,
        solver_time: b.solver_time,
        overruns: b.overruns,
        force_overruns: b.force_overruns,
        dropped_records: b.dropped_records,
        power: b.power,
        ..*a
    }
}

/// Whether `replayed` reproduces `recorded` bit for bit, timing fields aside (Rust prints
/// every f64 with its shortest exact representation, so equal texts mean equal bits; NaN
/// matches NaN).
pub fn same_outputs(replayed: &TickRecord, recorded: &TickRecord) -> bool {
    format!("{:?}", with_timing_of(replayed, recorded)) == format!("{recorded:?}")
}

/// Re-runs recorded ticks through a fresh control tick.
#[derive(Debug)]
pub struct Replay {
    tick: ControlTick,
}

impl Replay {
    /// The tick of a validated `config` (its subject model and GPR model).
    pub fn new(config: &Config, embedded: Option<&str>) -> Result<Self, ControllerError> {
        let model = leg_model(config)?;
        let gpr = load_gpr(config, embedded)?;
        Ok(Self { tick: ControlTick::new(&config.tick_settings()?, model, gpr)? })
    }

    /// Feeds one recorded tick; returns the replayed record.
    pub fn feed(&mut self, recorded: &TickRecord) -> &TickRecord {
        let (frame, faults, request) = inputs_of(recorded);
        self.tick.run_once(&frame, faults, request);
        let r = self.tick.record_mut();
        r.power = recorded.power;
        self.tick.record()
    }
}

/// What a replay of a log found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    /// Ticks replayed.
    pub ticks: u64,
    /// Ticks whose outputs differ from the recorded ones.
    pub differing: u64,
    /// The first differing tick.
    pub first_difference: Option<u64>,
    /// Force reference of the last tick, recorded and replayed, N.
    pub last_force: (f64, f64),
    /// Fatigue at the end, recorded and replayed.
    pub last_fatigue: (f64, f64),
}

/// Replays the ticks of the MCAP log at `path` with `config` and compares every tick.
pub fn replay_file(config: &Config, path: &Path, embedded: Option<&str>) -> Result<ReplayReport, ControllerError> {
    let reader = exo_log::TickReader::open(path)?;
    if !reader.has_raw_sensors() {
        return Err(ControllerError::File {
            path: path.to_path_buf(),
            reason: format!(
                "the log has no {} channel (the raw sensor readings; logs written before TickRecord v3 lack it), so it cannot be replayed",
                exo_log::channels::SENSORS.topic
            ),
        });
    }
    let mut replay = Replay::new(config, embedded)?;
    let mut report = ReplayReport::default();
    for record in reader {
        let recorded = record?;
        let replayed = *replay.feed(&recorded);
        if !same_outputs(&replayed, &recorded) {
            report.differing += 1;
            report.first_difference.get_or_insert(recorded.tick);
        }
        report.ticks += 1;
        report.last_force = (recorded.force_ref, replayed.force_ref);
        report.last_fatigue = (recorded.fatigue, replayed.fatigue);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    #[test]
    fn a_log_without_raw_sensor_readings_is_refused_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let (new, old) = (dir.path().join("new.mcap"), dir.path().join("old.mcap"));
        exo_log::demo::write_demo(&new, 0.5, false, |_| {}).unwrap();
        exo_log::copy_without_channel(&new, &old, exo_log::channels::SENSORS.topic);
        let config = Config::bundled_default().unwrap();
        let err = replay_file(&config, &old, None).unwrap_err().to_string();
        assert!(err.contains("no /exo/sensors channel") && err.contains("cannot be replayed"), "{err}");
    }
}
