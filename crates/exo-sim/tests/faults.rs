//! Each injected fault shows up through the device traits as the right error kind, or as a
//! reading that the checks of `exo_hal::check` flag as stale or invalid. (How the controller
//! acts on each is tested through the deployed controller in the workspace's
//! `tests/controller_faults.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use core::time::Duration;

use exo_hal::check::{JumpDetector, StuckDetector};
use exo_sim::faults::{ActuatorFault, FaultSchedule, ImuSite, SensorFault, SensorId};
use exo_sim::{MotionKind, Preset, SimConfig, Simulator};
use exo_hal::{Clock, Error, ErrorKind, FaultFlags, LoadCell, OrientationSensor, TendonActuator, WrenchSensor};

const MAX_AGE: Duration = Duration::from_millis(20);

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// A run with faults: squatting without the device, or standing with it (no force loop runs in
/// these tests, so a moving knee would stretch the held tendon).
fn faulty(schedule: FaultSchedule, worn: bool) -> Simulator {
    let motion = if worn { MotionKind::Stand } else { MotionKind::PeriodicSquat };
    let mut c: SimConfig = common::config(Preset::S2, motion, 3);
    c.faults = schedule;
    c.device_worn = worn;
    Simulator::new(c).unwrap()
}

#[test]
fn a_sensor_that_stops_answering_times_out_or_disconnects() {
    let imu = SensorId::Imu(ImuSite::Calf);
    let s = FaultSchedule::new()
        .sensor(imu, SensorFault::Timeout, ms(1000), Some(ms(500)))
        .sensor(SensorId::WrenchRear, SensorFault::Disconnected, ms(1200), Some(ms(300)))
        .sensor(SensorId::LoadCell, SensorFault::Timeout, ms(1300), Some(ms(100)));
    let mut sim = faulty(s, true);
    let mut d = sim.devices();
    sim.run_until(0.9).unwrap();
    assert!(d.imus[1].read_orientation().is_ok());
    sim.run_until(1.25).unwrap();
    let e = d.imus[1].read_orientation().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert_eq!(e.to_string(), "simulated calf IMU: timeout");
    // Only the faulty device fails.
    assert!(d.imus[0].read_orientation().is_ok() && d.wrench_front.read_wrench().is_ok());
    assert_eq!(d.wrench_rear.read_wrench().unwrap_err().kind(), ErrorKind::Disconnected);
    sim.run_until(1.35).unwrap();
    assert_eq!(d.load_cell.read_force().unwrap_err().kind(), ErrorKind::Timeout);
    let now = d.clock.now();
    assert_eq!(d.load_cell.read_fresh(now, MAX_AGE).unwrap_err().kind(), ErrorKind::Timeout);
    sim.run_until(1.6).unwrap();
    // Recovered, with fresh timestamps.
    let now = d.clock.now();
    assert!(d.imus[1].read_fresh(now, MAX_AGE).is_ok());
    assert!(d.wrench_rear.read_fresh(now, MAX_AGE).is_ok());
    assert!(d.load_cell.read_fresh(now, MAX_AGE).is_ok());
}

#[test]
fn nan_readings_are_invalid() {
    let s = FaultSchedule::new()
        .sensor(SensorId::WrenchFront, SensorFault::NotANumber, ms(1000), Some(ms(50)))
        .sensor(SensorId::Imu(ImuSite::Thigh), SensorFault::NotANumber, ms(1000), Some(ms(50)))
        .sensor(SensorId::LoadCell, SensorFault::NotANumber, ms(1000), Some(ms(50)));
    let mut sim = faulty(s, true);
    let mut d = sim.devices();
    sim.run_until(1.02).unwrap();
    let now = d.clock.now();
    // The trait returns the reading; the check flags it.
    assert!(d.wrench_front.read_wrench().unwrap().value[0].is_nan());
    let e = d.wrench_front.read_fresh(now, MAX_AGE).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::OutOfRange);
    assert_eq!(e.to_string(), "reading field wrench[0] is not finite (NaN)");
    let e = d.imus[0].read_fresh(now, MAX_AGE).unwrap_err();
    assert_eq!(e.to_string(), "reading field yaw_deg is not finite (NaN)");
    assert_eq!(d.load_cell.read_fresh(now, MAX_AGE).unwrap_err().kind(), ErrorKind::OutOfRange);
}

#[test]
fn a_frozen_timestamp_goes_stale() {
    let s = FaultSchedule::new().sensor(SensorId::WrenchRear, SensorFault::FreezeTimestamp, ms(1000), Some(ms(400)));
    let mut sim = faulty(s, false);
    let mut d = sim.devices();
    sim.run_until(1.1).unwrap();
    let now = d.clock.now();
    let r = d.wrench_rear.read_wrench().unwrap();
    assert!(r.timestamp < ms(1000), "{:?}", r.timestamp);
    let e = d.wrench_rear.read_fresh(now, MAX_AGE).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert!(e.to_string().ends_with("ms old, at most 20.0 ms allowed"), "{e}");
    sim.run_until(1.5).unwrap();
    assert!(d.wrench_rear.read_fresh(d.clock.now(), MAX_AGE).is_ok());
}

#[test]
fn a_frozen_value_is_detected_as_stuck() {
    let s = FaultSchedule::new().sensor(SensorId::Imu(ImuSite::RearShoe), SensorFault::FreezeValue, ms(2000), Some(ms(1000)));
    let mut sim = faulty(s, false);
    let mut d = sim.devices();
    let mut stuck = StuckDetector::new(10);
    let (mut first_flag, mut flagged_after) = (None, false);
    while sim.truth().time < 3.5 {
        let t = *sim.step().unwrap();
        if !t.sensors_sampled {
            continue;
        }
        let r = d.imus[2].read_fresh(d.clock.now(), MAX_AGE).unwrap();
        // Timestamps keep coming: the reading is fresh, only its value sticks.
        assert_eq!(r.timestamp, d.clock.now());
        let is_stuck = stuck.update(r.value);
        if is_stuck && first_flag.is_none() {
            first_flag = Some(t.time);
        }
        if t.time > 3.1 && is_stuck {
            flagged_after = true;
        }
    }
    let first = first_flag.unwrap();
    // Noise makes real readings differ every sample: flagged 10 samples into the fault only.
    assert!((2.0..2.1).contains(&first), "{first}");
    assert!(!flagged_after);
}

#[test]
fn spikes_are_detected_as_jumps() {
    let s = FaultSchedule::new()
        .sensor(SensorId::WrenchFront, SensorFault::Spike { magnitude: 800.0 }, ms(2000), Some(ms(5)))
        .sensor(SensorId::Imu(ImuSite::Calf), SensorFault::Spike { magnitude: 45.0 }, ms(2500), Some(ms(5)))
        .sensor(SensorId::LoadCell, SensorFault::Spike { magnitude: -300.0 }, ms(3000), Some(ms(1)));
    let mut sim = faulty(s, true);
    let mut d = sim.devices();
    // Plausible steps per 5 ms sample: 50 N, 5 deg; per 1 ms: 20 N.
    let mut ft = JumpDetector::new(50.0);
    let mut imu = JumpDetector::new(5.0);
    let mut lc = JumpDetector::new(20.0);
    let (mut ft_hits, mut imu_hits, mut lc_hits) = (Vec::new(), Vec::new(), Vec::new());
    while sim.truth().time < 4.0 {
        let t = *sim.step().unwrap();
        if t.sensors_sampled {
            if ft.update(d.wrench_front.read_wrench().unwrap().value) {
                ft_hits.push(t.time);
            }
            if imu.update(d.imus[1].read_orientation().unwrap().value) {
                imu_hits.push(t.time);
            }
        }
        if t.time > 1.0 && lc.update(d.load_cell.read_force().unwrap().value) {
            lc_hits.push(t.time);
        }
    }
    assert_eq!(ft_hits, vec![2.0], "{ft_hits:?}");
    assert_eq!(imu_hits, vec![2.5], "{imu_hits:?}");
    assert_eq!(lc_hits, vec![3.0], "{lc_hits:?}");
}

#[test]
fn late_readings_carry_their_old_timestamp_and_go_stale() {
    let s = FaultSchedule::new().sensor(SensorId::Imu(ImuSite::Thigh), SensorFault::Late { delay: ms(60) }, ms(2000), Some(ms(500)));
    let mut sim = faulty(s, false);
    let mut d = sim.devices();
    sim.run_until(2.2).unwrap();
    let now = d.clock.now();
    let r = d.imus[0].read_orientation().unwrap();
    assert_eq!(now - r.timestamp, ms(60));
    assert_eq!(d.imus[0].read_fresh(now, MAX_AGE).unwrap_err().kind(), ErrorKind::Timeout);
    // The value is the one sampled then: equal to an on-time reading of that instant.
    let mut c = common::config(Preset::S2, MotionKind::PeriodicSquat, 3);
    c.faults = FaultSchedule::new();
    let mut clean = Simulator::new(c).unwrap();
    let mut dc = clean.devices();
    clean.run_until(2.14).unwrap();
    assert_eq!(dc.imus[0].read_orientation().unwrap(), r);
}

#[test]
fn an_unresponsive_actuator_times_out_and_holds_its_command() {
    let s = FaultSchedule::new().actuator(ActuatorFault::Unresponsive, ms(2000), Some(ms(300)));
    let mut sim = faulty(s, true);
    let mut d = sim.devices();
    sim.run_until(1.5).unwrap();
    d.actuator.set_position(-0.001).unwrap();
    sim.run_until(2.1).unwrap();
    let held = sim.truth().actuator.position;
    let e = d.actuator.state().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert_eq!(e.to_string(), "simulated tendon actuator: timeout");
    let e = d.actuator.set_position(0.01).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    sim.run_until(2.25).unwrap();
    // The new command never arrived: the drive still holds -1 mm (less the position error
    // its loop needs to hold the tendon's tension, 0.3 mm at 80 N).
    assert!((sim.truth().actuator.position - held).abs() < 1e-5 && (held + 0.001).abs() < 5e-4, "{held}");
    sim.run_until(2.4).unwrap();
    assert!(d.actuator.state().is_ok());
    d.actuator.set_position(0.0).unwrap();
}

#[test]
fn a_drive_fault_is_reported_and_disables_the_output() {
    let flags = FaultFlags::OVER_TEMPERATURE.union(FaultFlags::DRIVE);
    let s = FaultSchedule::new().actuator(ActuatorFault::Flags(flags), ms(3000), None);
    let mut sim = faulty(s, true);
    let mut d = sim.devices();
    sim.run_until(1.5).unwrap();
    // Reel in to +1 mm: the tendon taut (how much is slack at the start depends
    // on the standing knee angle), its tension held by the drive's current.
    d.actuator.set_position(0.001).unwrap();
    sim.run_until(2.99).unwrap();
    assert!(sim.truth().actuator.tension > 20.0 && sim.truth().actuator.current.abs() > 0.1, "{:?}", sim.truth().actuator);
    assert!(d.actuator.state().unwrap().value.faults.is_empty());
    sim.run_until(3.5).unwrap();
    let state = d.actuator.state().unwrap().value;
    assert!(state.faults.contains(FaultFlags::DRIVE) && state.faults.contains(FaultFlags::OVER_TEMPERATURE));
    // Output disabled: no current, the tendon unloads towards slack whatever is commanded.
    d.actuator.set_position(-0.003).unwrap();
    sim.run_until(3.8).unwrap();
    assert_eq!(d.actuator.state().unwrap().value.current, 0.0);
    assert!(sim.truth().actuator.tension < 20.0, "{}", sim.truth().actuator.tension);
}

#[test]
fn bad_schedules_are_refused_with_the_entry() {
    let bad = |s: FaultSchedule| {
        let mut c = common::config(Preset::S1, MotionKind::Stand, 0);
        c.faults = s;
        Simulator::new(c).unwrap_err().to_string()
    };
    let imu = SensorId::Imu(ImuSite::Thigh);
    assert_eq!(
        bad(FaultSchedule::new().sensor(imu, SensorFault::Spike { magnitude: f64::NAN }, ms(1), None)),
        "fault 0: spike magnitude must be finite, got NaN"
    );
    assert_eq!(
        bad(FaultSchedule::new().sensor(imu, SensorFault::Timeout, ms(1), None).sensor(imu, SensorFault::Late { delay: ms(300) }, ms(1), None)),
        "fault 1: delay must be in (0, 250] ms, got 300 ms"
    );
    assert_eq!(
        bad(FaultSchedule::new().actuator(ActuatorFault::Unresponsive, ms(1), Some(Duration::ZERO))),
        "fault 0: duration must be > 0 when given"
    );
}
