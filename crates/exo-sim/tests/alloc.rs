//! Stepping the simulator allocates nothing: a counting global allocator over a simulated minute
//! with the device worn, the drive commanded through the traits every step and faults firing.
//! (The whole lock-step controller on the simulator is counted in the workspace's
//! `tests/controller_alloc.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use exo_sim::faults::{FaultSchedule, ImuSite, SensorFault, SensorId};
use exo_hal::{LoadCell, OrientationSensor, TendonActuator, WrenchSensor};
use exo_sim::{MotionKind, Preset, Simulator};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator and only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_simulated_minute_allocates_nothing() {
    let mut c = common::config(Preset::S1, MotionKind::PeriodicSquat, 8);
    c.device_worn = true;
    c.faults = FaultSchedule::new()
        .sensor(SensorId::Imu(ImuSite::Calf), SensorFault::Timeout, Duration::from_secs(20), Some(Duration::from_secs(1)))
        .sensor(SensorId::WrenchFront, SensorFault::Late { delay: Duration::from_millis(40) }, Duration::from_secs(30), Some(Duration::from_secs(1)))
        .sensor(SensorId::LoadCell, SensorFault::NotANumber, Duration::from_secs(40), Some(Duration::from_millis(100)));
    let mut sim = Simulator::new(c).unwrap();
    let mut d = sim.devices();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let (mut sum, mut errors) = (0.0, 0u32);
    for k in 0..60_000u32 {
        let t = f64::from(k) * 1e-3;
        // A slow reel in and out, 0.5-1.5 mm, through the trait.
        let _ = d.actuator.set_position(-0.001 - 0.0005 * (0.5 * t).sin());
        sum += sim.step().unwrap().actuator.tension;
        if k % 5 == 0 {
            for imu in &mut d.imus {
                errors += u32::from(imu.read_orientation().is_err());
            }
            errors += u32::from(d.wrench_front.read_wrench().is_err()) + u32::from(d.wrench_rear.read_wrench().is_err());
        }
        sum += d.load_cell.read_force().map_or(0.0, |r| r.value);
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(sum.is_nan() || sum.is_finite());
    assert!(errors > 100, "{errors} sensor errors: the timeout should have fired");
    assert_eq!(after - before, 0, "{} allocations in 60000 steps", after - before);
}
