//! Stepping the simulator and the closed loop allocates nothing: a counting global allocator
//! over a simulated minute with the device worn, the 1 kHz force loop and faults firing.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs, unsafe_code)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use exo_hal::sim::faults::{FaultSchedule, ImuSite, SensorFault, SensorId};
use exo_hal::sim::session::{Session, SessionSettings, constant_fraction};
use exo_hal::sim::{MotionKind, Preset, Simulator};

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
    let mut session = Session::new(Simulator::new(c).unwrap(), SessionSettings::default()).unwrap();
    let mut law = constant_fraction(0.15, 5.0, 180.0, 10.0);
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut sum = 0.0;
    for _ in 0..60_000 {
        sum += session.step(&mut law).unwrap().actuator.tension;
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert!(sum.is_finite());
    assert!(session.sensor_errors() > 100 && session.actuator_errors() > 50);
    assert_eq!(after - before, 0, "{} allocations in 60000 steps", after - before);
}
