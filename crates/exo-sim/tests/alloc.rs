//! Stepping the simulator allocates nothing: allocations on the test's thread over a simulated minute
//! with the device worn, the drive commanded through the traits every step and faults firing.
//! (The whole lock-step controller on the simulator is counted in the workspace's
//! `tests/controller_alloc.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::time::Duration;

use exo_hal::{LoadCell, OrientationSensor, TendonActuator, WrenchSensor};
use exo_sim::faults::{FaultSchedule, ImuSite, SensorFault, SensorId};
use exo_sim::{MotionKind, Preset, Simulator};

#[global_allocator]
static ALLOCATOR: exo_testkit::CountingAllocator = exo_testkit::CountingAllocator;

#[test]
fn a_simulated_minute_allocates_nothing() {
    let mut c = common::config(Preset::S1, MotionKind::PeriodicSquat, 8);
    c.device_worn = true;
    c.faults = FaultSchedule::new()
        .sensor(
            SensorId::Imu(ImuSite::Calf),
            SensorFault::Timeout,
            Duration::from_secs(20),
            Some(Duration::from_secs(1)),
        )
        .sensor(
            SensorId::WrenchFront,
            SensorFault::Late { delay: Duration::from_millis(40) },
            Duration::from_secs(30),
            Some(Duration::from_secs(1)),
        )
        .sensor(SensorId::LoadCell, SensorFault::NotANumber, Duration::from_secs(40), Some(Duration::from_millis(100)));
    let mut sim = Simulator::new(c).unwrap();
    let mut d = sim.devices();
    let (mut sum, mut errors) = (0.0, 0u32);
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..60_000u32 {
            let t = f64::from(k) * 1e-3;
            // A slow reel in and out, 0.5-1.5 mm, through the trait.
            let _ = d.actuator.set_position(-0.001 - 0.0005 * (0.5 * t).sin());
            sum += sim.step().unwrap().actuator.tension;
            if k % 5 == 0 {
                for imu in &mut d.imus {
                    errors += u32::from(imu.read_orientation().is_err());
                }
                errors +=
                    u32::from(d.wrench_front.read_wrench().is_err()) + u32::from(d.wrench_rear.read_wrench().is_err());
            }
            sum += d.load_cell.read_force().map_or(0.0, |r| r.value);
        }
    });
    assert!(sum.is_nan() || sum.is_finite());
    assert!(errors > 100, "{errors} sensor errors: the timeout should have fired");
    assert_eq!(allocations, 0, "{allocations} allocations in 60000 steps");
}
