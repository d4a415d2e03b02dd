//! The device traits as a runtime uses them: generic code over any backend, `&mut` handles,
//! provided conveniences, error kinds; and every bad simulator setting is refused with its name.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use core::time::Duration;

use exo_core::imu::EulerYpr;
use exo_sim::{MotionKind, Physiology, Preset, Simulator, SubjectSpec};
use exo_hal::{
    CheckError, Clock, CommandMode, Error, ErrorKind, ErrorType, LoadCell, OrientationSensor, Stamped, TendonActuator,
    WrenchSensor,
};

/// Generic code written against the traits only, as the runtime will be.
fn read_all<I: OrientationSensor, W: WrenchSensor>(imus: &mut [I], ft: &mut W, now: Duration) -> Result<f64, ErrorKind> {
    let mut sum = 0.0;
    for imu in imus {
        sum += imu.read_fresh(now, Duration::from_millis(10)).map_err(|e| e.kind())?.value.pitch_deg;
    }
    Ok(sum + ft.read_fresh(now, Duration::from_millis(10)).map_err(|e| e.kind())?.value[2])
}

fn through_mut_ref<L: LoadCell>(mut cell: L) -> Result<Stamped<f64>, L::Error> {
    cell.read_force()
}

#[test]
fn generic_code_runs_on_the_simulated_devices() {
    let mut sim = common::sim(Preset::S1, MotionKind::M1StandToSquat, 1);
    let mut d = sim.devices();
    sim.run_until(0.5).unwrap();
    let now = d.clock.now();
    assert_eq!(now, Duration::from_millis(500));
    let v = read_all(&mut d.imus, &mut d.wrench_front, now).unwrap();
    assert!(v.is_finite());
    // &mut T is a device too.
    let mut imu = &mut d.imus[0];
    assert!((&mut imu).read_orientation().is_ok());
    // Not worn: the load cell and drive are disconnected.
    assert_eq!(through_mut_ref(&mut d.load_cell).unwrap_err().kind(), ErrorKind::Disconnected);
    assert_eq!(d.actuator.state().unwrap_err().kind(), ErrorKind::Disconnected);
    // A stale reading fails the freshness check with the Timeout kind.
    let later = now + Duration::from_millis(50);
    assert_eq!(read_all(&mut d.imus, &mut d.wrench_front, later).unwrap_err(), ErrorKind::Timeout);
}

#[test]
fn provided_actuator_methods_validate_commands() {
    let mut c = common::config(Preset::S2, MotionKind::Stand, 1);
    c.device_worn = true;
    let mut sim = Simulator::new(c).unwrap();
    let mut d = sim.devices();
    let e = d.actuator.set_force(f64::NAN).unwrap_err();
    assert!(matches!(e, CheckError::InvalidCommand { field: "force", .. }));
    assert_eq!(e.kind(), ErrorKind::OutOfRange);
    assert_eq!(e.to_string(), "command force must be finite, got NaN");
    let e = d.actuator.set_position(f64::INFINITY).unwrap_err();
    assert_eq!(e.to_string(), "command position must be finite, got inf");
    // Force mode: the drive's torque mode pulls with the commanded force at the drum.
    d.actuator.set_force(60.0).unwrap();
    // The knee settles at 2 s (Stand); at rest the smoothed Coulomb friction vanishes.
    sim.run_until(3.0).unwrap();
    let t = sim.truth().actuator;
    assert!((t.motor_force - 60.0).abs() < 1e-9, "{}", t.motor_force);
    assert!((t.tension - 60.0).abs() < 8.0, "{}", t.tension);
    d.actuator.disable().unwrap();
    sim.run_until(4.0).unwrap();
    assert_eq!(sim.truth().actuator.current, 0.0);
    assert!(sim.truth().actuator.tension < 1.0, "{}", sim.truth().actuator.tension);
    let _ = CommandMode::Disabled;
}

fn error_of(f: impl FnOnce(&mut exo_sim::SimConfig)) -> String {
    let mut c = common::config(Preset::S1, MotionKind::Stand, 0);
    f(&mut c);
    Simulator::new(c).unwrap_err().to_string()
}

#[test]
fn bad_settings_are_named() {
    assert_eq!(
        error_of(|c| c.subject.body.height_m = 3.0),
        "subject height_m = 3 is outside [1, 2.5] m"
    );
    assert_eq!(error_of(|c| c.subject.body.mass_kg = f64::NAN), "subject mass_kg = NaN is outside [20, 250] kg");
    assert_eq!(
        error_of(|c| c.subject.physiology.c_f = -1.0),
        "subject physiology c_f must be in [0.1, 10000] s, got -1"
    );
    assert_eq!(
        error_of(|c| c.subject.physiology.activation_exponent = 0.5),
        "subject physiology activation_exponent must be in [1, 3], got 0.5"
    );
    assert_eq!(error_of(|c| c.subject.id = "a b".into()), "subject id \"a b\" must be 1-32 characters of [A-Za-z0-9_-]");
    assert_eq!(error_of(|c| c.sensor_divisor = 0), "simulator setting sensor_divisor must be in 1..=100 base periods, got 0");
    assert_eq!(
        error_of(|c| c.imu_noise.noise_deg = -0.1),
        "simulator setting imu_noise.noise_deg must be finite and >= 0, got -0.1"
    );
    assert_eq!(
        error_of(|c| c.wrench.force_resolution = f64::INFINITY),
        "simulator setting wrench.force_resolution must be finite and >= 0, got inf"
    );
    assert_eq!(
        error_of(|c| c.actuator.stiffness = 0.0),
        "simulator setting stiffness must be finite and positive, got 0"
    );
    assert_eq!(error_of(|c| c.template_urdf = "<robot".into()).split(':').next(), Some("template URDF"));
    let e = error_of(|c| c.template_urdf = c.template_urdf.replace("knee_device", "kd"));
    assert!(e.contains("link 'knee_device'"), "{e}");
}

#[test]
fn custom_subjects_of_any_size() {
    for (h, m, seed) in [(1.55, 52.0, 1), (2.02, 115.0, 2)] {
        let spec = SubjectSpec::custom("custom-1", exo_core::scaling::SubjectBody::new(h, m), seed);
        spec.physiology.validate().unwrap();
        let mut c = exo_sim::SimConfig::new(spec, common::template(), MotionKind::M1StandToSquat);
        c.seed = seed;
        let mut sim = Simulator::new(c).unwrap();
        sim.run_until(10.0).unwrap();
        assert!(sim.truth().activation.is_finite());
    }
    assert_ne!(Physiology::from_seed(&Preset::S1.body(), 1), Physiology::from_seed(&Preset::S1.body(), 2));
    let _ = EulerYpr::default();
    let _: Option<<exo_sim::SimImu as ErrorType>::Error> = None;
}
