//! One seed, one run: two simulations with the same seed and the same drive commands are
//! identical bit for bit (truth and every reading through the traits); another seed gives
//! another run. (The whole controller on the simulator is compared bit for bit in the
//! workspace's replay and `exo sim run` tests.)
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use exo_hal::{LoadCell, OrientationSensor, TendonActuator, WrenchSensor};
use exo_sim::{MotionKind, Preset, Simulator};

/// A fingerprint of every bit of a run's truth and readings.
fn fingerprint(seed: u64) -> Vec<u64> {
    let mut c = common::config(Preset::S3, MotionKind::PeriodicSquat, seed);
    c.device_worn = true;
    let mut sim = Simulator::new(c).unwrap();
    let mut d = sim.devices();
    let mut out = Vec::new();
    while sim.truth().time < 12.0 {
        d.actuator.set_position(-0.001 - 0.0005 * (2.0 * sim.truth().time).sin()).unwrap();
        let t = *sim.step().unwrap();
        out.extend([t.activation, t.fatigue, t.emg_uv, t.knee.tau_hat, t.actuator.tension, t.actuator.supply_power].map(f64::to_bits));
        if t.sensors_sampled {
            for imu in &mut d.imus {
                let r = imu.read_orientation().unwrap().value;
                out.extend([r.yaw_deg, r.pitch_deg, r.roll_deg].map(f64::to_bits));
            }
            out.extend(d.wrench_front.read_wrench().unwrap().value.iter().map(|v| v.to_bits()));
            out.extend(d.wrench_rear.read_wrench().unwrap().value.iter().map(|v| v.to_bits()));
            out.push(d.load_cell.read_force().unwrap().value.to_bits());
        }
    }
    out
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let a = fingerprint(42);
    let b = fingerprint(42);
    assert!(a.len() > 100_000);
    assert!(a == b, "runs with seed 42 differ");
}

#[test]
fn another_seed_another_run() {
    let a = fingerprint(42);
    let c = fingerprint(43);
    let differing = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(differing > a.len() / 2, "{differing} of {}", a.len());
}
