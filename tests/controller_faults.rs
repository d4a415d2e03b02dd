//! Every fault kind of the simulator's fault injection ends in the safe state within one
//! control period of its detection, with the force ramped to the pretension within the limits
//! (F_min <= F <= F_max, |dF| <= dF_max per tick) and then the motor disabled; the fault stays
//! latched without a reset, a reset is refused while the fault persists and accepted after it.
//! Emergency stops (IPC command, SIGINT to the binary) disable the motor at once.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use controller_support::{Tick, config_text, controller, run_until, t};
use exo_ipc::{Command, Reply};
use exo_record::{SupervisorCode, fault};

const START: f64 = 3.0;

/// Runs the MFAC squat with one fault from `START` for `duration` (None: to the end), and
/// checks the safe-state sequence; returns the ticks and the index of the detection tick.
fn check_fault(target: &str, kind: &str, extra: &str, duration: Option<f64>, within: f64, bits: u32) -> (Vec<Tick>, usize) {
    let dur = duration.map(|d| format!("duration_s = {d}\n")).unwrap_or_default();
    let text = config_text(&[], &format!("[[sim.faults]]\ntarget = \"{target}\"\nkind = \"{kind}\"\nstart_s = {START}\n{dur}{extra}"));
    let mut ctl = controller(&text);
    let ticks = run_until(&mut ctl, START + 1.5);
    let case = format!("{target}/{kind}");
    let i = ticks.iter().position(|k| k.r.faults != 0).unwrap_or_else(|| panic!("{case}: never detected"));
    let at = t(&ticks[i].r);
    assert!(at >= START - 1e-9 && at <= START + within + 1e-9, "{case}: detected at {at} s");
    assert_ne!(ticks[i].r.faults & bits, 0, "{case}: bits {:#x}", ticks[i].r.faults);
    assert_eq!(ticks[i - 1].r.supervisor, SupervisorCode::Assisting as u8, "{case}: was assisting");
    // Safe state from the tick of detection: the supervisor is in fault on that very tick.
    assert_eq!(ticks[i].r.supervisor, SupervisorCode::Fault as u8, "{case}");
    let f0 = ticks[i - 1].r.force_ref;
    let ramp_ticks = ((f0 - 5.0) / 10.0).ceil() as usize + 1;
    let mut prev = f0;
    let mut disabled_at = None;
    for (n, k) in ticks[i..].iter().enumerate() {
        assert_eq!(k.r.supervisor, SupervisorCode::Fault as u8, "{case}: latched");
        assert!((5.0..=180.0).contains(&k.r.force_ref), "{case}");
        if k.motor {
            assert!((k.r.force_ref - prev).abs() <= 10.0 + 1e-9, "{case}: {prev} -> {}", k.r.force_ref);
            assert!(k.r.force_ref <= prev + 1e-12, "{case}: ramps down");
            prev = k.r.force_ref;
        } else {
            disabled_at.get_or_insert(n);
        }
        if disabled_at.is_some() {
            assert!(!k.motor, "{case}: stays disabled");
        }
    }
    let n = disabled_at.unwrap_or_else(|| panic!("{case}: motor never disabled"));
    assert!(n <= ramp_ticks, "{case}: disabled after {n} ticks, ramp from {f0} N needs {ramp_ticks}");
    (ticks, i)
}

#[test]
fn sensor_faults_of_every_kind_end_in_the_safe_state() {
    let lost = fault::SENSOR_LOST;
    let bad = fault::IMPLAUSIBLE_SENSOR;
    let stale = fault::STALE_SENSOR;
    check_fault("imu.thigh", "timeout", "", None, 0.02, lost);
    check_fault("imu.calf", "disconnected", "", None, 0.02, lost);
    check_fault("wrench.front", "nan", "", None, 0.02, bad);
    check_fault("imu.front_shoe", "freeze_timestamp", "", None, 0.04, stale);
    check_fault("imu.rear_shoe", "freeze_value", "", None, 0.07, bad);
    check_fault("imu.thigh", "spike", "magnitude = 90.0\n", Some(0.02), 0.02, bad);
    check_fault("wrench.rear", "spike", "magnitude = 800.0\n", Some(0.02), 0.02, bad);
    check_fault("wrench.front", "late", "delay_ms = 60.0\n", None, 0.02, stale);
    check_fault("load_cell", "nan", "", None, 0.02, bad);
    check_fault("load_cell", "timeout", "", None, 0.02, lost);
    check_fault("load_cell", "spike", "magnitude = 150.0\n", Some(0.005), 0.02, bad);
    check_fault("load_cell", "freeze_value", "", None, 0.3, bad);
}

#[test]
fn actuator_faults_end_in_the_safe_state() {
    for kind in ["unresponsive", "over_current", "over_temperature", "following_error", "position_limit", "under_voltage", "drive"] {
        check_fault("actuator", kind, "", None, 0.02, fault::ACTUATOR);
    }
}

#[test]
fn a_fault_needs_an_explicit_reset_once_it_is_gone() {
    // A 50 ms NaN burst: latched after it ends; the reset restarts calibration.
    let text = config_text(&[], &format!("[[sim.faults]]\ntarget = \"load_cell\"\nkind = \"nan\"\nstart_s = {START}\nduration_s = 0.05\n"));
    let mut ctl = controller(&text);
    run_until(&mut ctl, START + 0.02);
    assert_eq!(ctl.state(), SupervisorCode::Fault);
    assert!(matches!(ctl.apply_command(Command::Reset), Reply::Refused(_)), "refused while the fault is present");
    run_until(&mut ctl, START + 1.0);
    assert_eq!(ctl.state(), SupervisorCode::Fault, "no recovery without a reset");
    assert_eq!(ctl.apply_command(Command::Reset), Reply::Accepted);
    let after = run_until(&mut ctl, START + 1.05);
    assert_eq!(after[0].r.supervisor, SupervisorCode::Calibrating as u8);
    assert_eq!(after[0].r.faults, 0);
    assert!(matches!(ctl.apply_command(Command::Reset), Reply::Refused(_)), "nothing to reset while calibrating");
}

#[test]
fn an_emergency_stop_command_disables_the_motor_at_once() {
    let mut ctl = controller(&config_text(&[], ""));
    let before = run_until(&mut ctl, 4.0);
    assert!(before.last().unwrap().motor);
    assert_eq!(ctl.apply_command(Command::EmergencyStop), Reply::Accepted);
    let after = run_until(&mut ctl, 4.5);
    assert_eq!(after[0].r.supervisor, SupervisorCode::Stopped as u8, "on the next tick");
    assert!(after.iter().all(|k| !k.motor));
    assert_ne!(after[0].r.faults & fault::EMERGENCY_STOP, 0);
    // The drive is off: the cable goes slack.
    assert!(ctl.sim().truth().actuator.tension < 5.0, "tension {}", ctl.sim().truth().actuator.tension);
}

#[test]
fn bad_commands_are_refused_and_change_nothing() {
    let mut ctl = controller(&config_text(&[], ""));
    run_until(&mut ctl, 2.0);
    let w = ctl.tick().w_r();
    assert!(matches!(ctl.apply_command(Command::SetSuppression(1.5)), Reply::Refused(_)));
    assert_eq!(ctl.tick().w_r(), w);
    assert!(matches!(ctl.apply_command(Command::SetLaw(exo_record::Law::Constant { fraction: -0.1 })), Reply::Refused(_)));
    assert_eq!(ctl.tick().law(), exo_record::Law::Mfac);
    assert_eq!(ctl.apply_command(Command::SetSuppression(0.8)), Reply::Accepted);
    assert_eq!(ctl.tick().w_r(), 0.8);
    assert_eq!(ctl.apply_command(Command::SetLaw(exo_record::Law::None)), Reply::Accepted);
    let ticks = run_until(&mut ctl, 3.5);
    assert!(ticks.iter().all(|k| k.r.faults == 0));
    assert_eq!(ticks.last().unwrap().r.force_ref, 5.0, "no assistance after the switch");
}

#[test]
fn sigint_stops_the_binary_with_an_emergency_stop() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("s.mcap");
    let bin = env!("CARGO_BIN_EXE_exo-controller");
    let child = std::process::Command::new(bin)
        .args(["--pace", "realtime", "--duration", "60", "--log"])
        .arg(&log)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(4000));
    let status = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("supervisor: stopped (faults 0x20)"), "{stdout}");
    assert!(log.exists());
}

#[test]
fn the_force_loop_ramps_down_and_stops_the_motor_when_the_control_tick_falls_silent() {
    // The force side's watchdog: the control side stops publishing (a hung or dead control
    // thread); the force loop and the plant go on.
    let mut ctl = controller(&config_text(&[], ""));
    let ticks = run_until(&mut ctl, 60.0);
    let f0 = ticks.last().unwrap().r.force_ref;
    assert!(f0 > 100.0, "MFAC assists: {f0} N");
    let (_control, mut force, mut sim, link) = ctl.into_parts();
    let mut faults = 0;
    let mut tension = Vec::new();
    for _ in 0..400 {
        force.step(&link);
        exo_runtime::step_plant(&mut sim, &link).unwrap();
        faults |= link.take_faults();
        tension.push(sim.truth().actuator.tension);
    }
    let watchdog = exo_runtime::CONTROL_WATCHDOG.as_millis() as usize;
    assert_eq!(faults & fault::OVERRUN, fault::OVERRUN, "reported to the supervisor");
    // Until the watchdog the cable holds the last reference; then it ramps down at the rate
    // limit (10 N per 10 ms) and the motor is off once at pretension.
    assert!((tension[watchdog - 5] - f0).abs() < 10.0, "held {} vs {f0} N", tension[watchdog - 5]);
    let ramp_ms = ((f0 - 5.0) / 1.0).ceil() as usize;
    assert!(tension[watchdog + ramp_ms / 2] < f0 - 0.3 * (f0 - 5.0), "ramping: {} N", tension[watchdog + ramp_ms / 2]);
    for w in tension[watchdog..].windows(10) {
        assert!(w[0] - w[9] < 10.0 + 3.0, "no faster than the rate limit: {} -> {}", w[0], w[9]);
    }
    assert!(*tension.last().unwrap() < 15.0, "slack at the end: {} N", tension.last().unwrap());
}

#[test]
fn a_reset_is_taken_after_an_emergency_stop_at_high_force() {
    // The cable goes slack by over 100 N within a tick or two: no sign of a broken load cell,
    // so nothing keeps refusing the reset.
    let mut ctl = controller(&config_text(&[], ""));
    let before = run_until(&mut ctl, 60.0);
    assert!(before.last().unwrap().r.force_measured > 100.0, "high tension: {}", before.last().unwrap().r.force_measured);
    assert_eq!(ctl.apply_command(Command::EmergencyStop), Reply::Accepted);
    let stopped = run_until(&mut ctl, 61.0);
    assert!(stopped.iter().all(|k| !k.motor) && ctl.sim().truth().actuator.tension < 5.0);
    assert_eq!(ctl.apply_command(Command::Reset), Reply::Accepted);
    let after = run_until(&mut ctl, 62.5);
    assert_eq!(after[0].r.supervisor, SupervisorCode::Calibrating as u8);
    let calibrating: Vec<&Tick> = after.iter().take_while(|k| k.r.supervisor == SupervisorCode::Calibrating as u8).collect();
    assert!(calibrating.len() >= 80 && calibrating.iter().all(|k| k.r.faults == 0), "a clean calibration");
    // The simulated subject is still squatting, so the IMUs were zeroed on the squat: the knee
    // then reads ~0 deg under 70+ N m, outside the GPR's training data, which faults at once
    // (the calibration itself does not check that the user stands: see the closing note).
    let first = after[calibrating.len()..].iter().find(|k| k.r.faults != 0).expect("the squat pose is caught").r;
    assert!(t(&first) - t(&after[calibrating.len()].r) < 0.2, "soon after the calibration");
    assert_eq!((first.supervisor, first.faults), (SupervisorCode::Fault as u8, fault::OUTSIDE_TRAINING_DATA));
}
