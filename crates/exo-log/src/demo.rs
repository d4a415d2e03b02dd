//! Synthetic sessions for the log tools: `exo log write-demo` and the log tests.
//!
//! [`synthetic_tick`] fills every field of a [`TickRecord`] with a smooth, deterministic signal
//! of the tick number (a 4 s squat cycle, slowly rising fatigue, a ten-step plan). It models
//! nothing; it exists so that logs can be written, killed, recovered and read back without a
//! controller, with values that differ field by field and tick by tick.

use std::f64::consts::TAU;
use std::path::Path;
use std::time::{Duration, Instant};

use crate::LogError;
use exo_record::{EventKind, EventRecord};
use crate::writer::{LogOptions, LogSummary, LogWriter};
use exo_record::{FatigueModeCode, LawCode, SupervisorCode, TickRecord, fault, sensor};

/// Joint names of the demo (those of the template leg, eq 1).
pub const DEMO_JOINT_NAMES: [&str; 5] = ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"];
/// Tick period, ns (100 Hz).
pub const TICK_NS: u64 = 10_000_000;
/// Horizon of the demo's plans.
pub const DEMO_HORIZON: usize = 10;

/// Options of a demo log: the demo's joint names and a small configuration snapshot.
pub fn demo_options() -> LogOptions {
    LogOptions {
        joint_names: DEMO_JOINT_NAMES.iter().map(|s| (*s).to_owned()).collect(),
        config: Some("# exo log write-demo\n[backend]\nkind = \"demo\"\n\n[assistance]\nlaw = \"mfac\"\n".to_owned()),
        session_metadata: [("source".to_owned(), "exo log write-demo (synthetic records)".to_owned())].into(),
        ..LogOptions::default()
    }
}

/// Tick `tick` of the synthetic session.
pub fn synthetic_tick(tick: u64) -> TickRecord {
    let t = tick as f64 * TICK_NS as f64 * 1e-9;
    let phase = TAU * t / 4.0;
    let flexion = 0.6 * (1.0 - phase.cos());
    let activation = 0.3 + 0.2 * phase.sin();
    let fatigue = 1.0 - (-t / 120.0).exp();
    let tau_kf = 45.0 * flexion.sin().powi(2) + 2.0;
    let p = 0.15 + 0.05 * (t / 10.0).sin();
    let tau_d = p * tau_kf;
    let mut r = TickRecord {
        tick,
        time_ns: tick * TICK_NS,
        n_joints: DEMO_JOINT_NAMES.len() as u32,
        supervisor: if tick < 50 { SupervisorCode::Calibrating } else { SupervisorCode::Assisting } as u8,
        law: LawCode::Mfac as u8,
        fatigue_mode: if activation >= 0.4 { FatigueModeCode::Fatigue } else { FatigueModeCode::Recovery } as u8,
        solver_status: (tick % 4 == 3) as u8,
        gravity_base: [9.80665 * flexion.sin(), 0.01 * phase.cos(), -9.80665 * flexion.cos()],
        knee_flexion: flexion,
        tau_kf,
        tau_d,
        tau_hat: tau_kf - tau_d,
        activation,
        activation_mean: activation + 0.01 * (3.0 * phase).sin(),
        activation_std: 0.04 + 0.01 * phase.cos(),
        fatigue,
        horizon: DEMO_HORIZON as u32,
        solver_iterations: 2 + (tick % 3) as u32,
        solver_time: 1.5e-5 + 1e-6 * (tick % 7) as f64,
        solver_cost: 10.0 + tau_kf / 3.0,
        force_ref: tau_d / 0.05,
        force_measured: tau_d / 0.05 - 0.5 * phase.sin(),
        motor_position: 3.0 * flexion,
        motor_velocity: 3.0 * 0.6 * phase.sin() * TAU / 4.0,
        motor_current: 0.02 * tau_d / 0.05,
        power: 4.0 + tau_d,
        actuator_faults: 0,
        faults: if tick % 1000 == 999 { fault::OVERRUN } else { 0 },
        wake_latency: 2e-5 + 1e-6 * (tick % 11) as f64,
        compute_time: 4e-5 + 1e-6 * (tick % 13) as f64,
        overruns: tick / 1000,
        dropped_records: 0,
        ..TickRecord::default()
    };
    // Raw readings: IMU angles consistent with the joints, readings 1-3 ms old, a lost load
    // cell reading every 500 ticks, a stop request at tick 1500.
    for k in 0..4 {
        let lag = k as f64 * 0.1;
        r.imu_euler_deg[3 * k..3 * k + 3].copy_from_slice(&[
            5.0 * k as f64 + (0.1 * phase).sin(),
            -flexion.to_degrees() * (1.0 - lag),
            2.0 * (phase + lag).cos(),
        ]);
        r.sensor_time_ns[sensor::IMU0 + k] = r.time_ns.saturating_sub(1_000_000 + 250_000 * k as u64);
    }
    for i in [sensor::WRENCH_FRONT, sensor::WRENCH_REAR, sensor::LOAD_CELL] {
        r.sensor_time_ns[i] = r.time_ns.saturating_sub(2_000_000 + (tick % 5) * 200_000);
    }
    if tick % 500 == 499 {
        r.sensor_status[sensor::LOAD_CELL] = 1;
        r.force_loop_faults = fault::SENSOR_LOST;
    }
    r.request = if tick == 1500 { 2 } else { 0 };
    r.solver_path = 2 + (tick % 3) as u8;
    r.q[..5].copy_from_slice(&[-flexion, 0.02 * phase.sin(), 0.35 * flexion, 0.01 * phase.cos(), 0.05 * flexion]);
    r.wrench_front = [2.0 * phase.sin(), 1.0, 120.0 + 40.0 * phase.sin(), 0.5, -3.0 * phase.cos(), 0.1];
    r.wrench_rear = [-1.0, 0.5 * phase.cos(), 250.0 - 40.0 * phase.sin(), -0.2, 2.0, 0.05 * phase.sin()];
    for i in 0..DEMO_HORIZON {
        let s = i as f64;
        r.plan_p[i] = p + 0.002 * s;
        r.plan_force[i] = r.force_ref + 0.5 * s;
        r.plan_fatigue[i] = fatigue + 1e-4 * s;
    }
    r
}

/// The events of the synthetic session at `tick`, if any.
pub fn synthetic_event(tick: u64) -> Option<EventRecord> {
    let time_ns = tick * TICK_NS;
    match tick {
        0 => Some(EventRecord::transition(
            0,
            time_ns,
            SupervisorCode::Startup,
            SupervisorCode::Calibrating,
            0,
            "devices open, calibrating",
        )),
        50 => {
            Some(EventRecord::transition(50, time_ns, SupervisorCode::Calibrating, SupervisorCode::Assisting, 0, "IMUs zeroed"))
        }
        t if t % 1000 == 999 => Some(EventRecord::new(EventKind::Warning, t, time_ns, "control loop overrun")),
        _ => None,
    }
}

/// Writes a synthetic session of `seconds` to `path`: at real-time pace (one tick every 10 ms)
/// when `realtime`, else as fast as the queue accepts without dropping. `on_tick` runs after
/// each tick is pushed (`exo log write-demo` prints progress from it).
pub fn write_demo(
    path: &Path,
    seconds: f64,
    realtime: bool,
    mut on_tick: impl FnMut(&TickRecord),
) -> Result<LogSummary, LogError> {
    if !(seconds.is_finite() && (0.0..=86_400.0).contains(&seconds)) {
        return Err(LogError::Option {
            field: "seconds",
            value: seconds.to_string(),
            reason: "must be within 0..=86400".to_owned(),
        });
    }
    let (logger, writer) = LogWriter::create(path, &demo_options())?;
    let ticks = (seconds * 1e9 / TICK_NS as f64).round() as u64;
    let start = Instant::now();
    for tick in 0..ticks {
        if realtime {
            let due = start + Duration::from_nanos(tick * TICK_NS);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        } else {
            // As fast as possible, but leave the writer room: a demo should not drop.
            while logger.queued() + 2 >= logger.capacity() {
                std::thread::sleep(Duration::from_micros(200));
            }
        }
        if let Some(event) = synthetic_event(tick) {
            logger.push_event(&event);
        }
        let mut record = synthetic_tick(tick);
        record.dropped_records = logger.dropped_records();
        logger.push(&record);
        on_tick(&record);
    }
    writer.finish()
}
