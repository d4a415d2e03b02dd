//! Every fault kind of the simulator's fault injection ends in the safe state within one
//! control period of its detection, with the force ramped to the pretension within the limits
//! (F_min <= F <= F_max, |dF| <= dF_max per tick) and then the motor disabled; the fault stays
//! latched without a reset, a reset is refused while the fault persists and accepted after it.
//! Emergency stops (IPC command, SIGINT to the binary) disable the motor at once.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use controller_support::{Tick, config_text, controller, run_until, t};
use exo_ipc::{Command, RefusalReason, Reply};
use exo_runtime::Request;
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
    check_fault("load_cell", "freeze_value", "", None, 1.05, bad);
}

#[test]
fn actuator_faults_end_in_the_safe_state() {
    for kind in ["unresponsive", "over_current", "over_temperature", "following_error", "position_limit", "under_voltage", "drive"] {
        check_fault("actuator", kind, "", None, 0.02, fault::ACTUATOR);
    }
}

#[test]
fn a_fault_needs_an_explicit_reset_once_it_is_gone() {
    // A 50 ms NaN burst while the wearer stands: latched after it ends; the reset restarts
    // calibration (a reset recalibrates, so the wearer stands: see the posture test below).
    let text = config_text(
        &[("motion = \"static_squat\"", "motion = \"stand\"")],
        &format!("[[sim.faults]]\ntarget = \"load_cell\"\nkind = \"nan\"\nstart_s = {START}\nduration_s = 0.05\n"),
    );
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
    // The drive is off: the cable goes slack. While the knee still flexes (the squat's descent
    // ends near 4.9 s) it drags the free drum through its friction, a few newtons with stick-slip;
    // once the squat is held, the tension falls to under half the pretension.
    let held = run_until(&mut ctl, 5.5);
    assert!(held.iter().all(|k| !k.motor));
    assert!(ctl.sim().truth().actuator.tension < 2.5, "tension {}", ctl.sim().truth().actuator.tension);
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
    // An e-stopped session says so in its exit code.
    assert_eq!(out.status.code(), Some(4), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("supervisor: stopped (faults 0x20)"), "{stdout}");
    assert!(stdout.contains("session: emergency stop (exit code 4)"), "{stdout}");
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
fn reset_recalibrates_only_when_the_wearer_stands_and_an_emergency_stop_is_latched() {
    // A reset zeroes the IMUs on the wearer's posture. Found on main: `exo cmd reset` at 90 deg
    // of knee flexion zeroed them on the squat (estimated flexion 0 deg, tau_kf -22 N m instead
    // of +73 N m), and an e-stop followed 20 ms later by a reset assisted again 0.9 s later.
    let mut ctl = controller(&config_text(&[], ""));
    let before = run_until(&mut ctl, 60.0);
    assert!(before.last().unwrap().r.force_measured > 100.0, "high tension: {}", before.last().unwrap().r.force_measured);
    assert_eq!(ctl.apply_command(Command::EmergencyStop), Reply::Accepted);
    let stopped = run_until(&mut ctl, 61.0);
    assert!(stopped.iter().all(|k| !k.motor) && ctl.sim().truth().actuator.tension < 5.0);
    // Squatting: refused, with the knee angle and its bound.
    let Reply::Refused(r) = ctl.apply_command(Command::Reset) else { panic!("a reset on the squat was accepted") };
    assert_eq!(r.reason, RefusalReason::NotStandingStill);
    assert!(r.value > 45.0 && r.upper == 15.0, "{r}");
    assert!(r.to_string().starts_with("the wearer must stand still and upright"), "{r}");
    // A local reset on the squat is dropped too.
    ctl.request(Request::Reset);
    assert!(run_until(&mut ctl, 61.5).iter().all(|k| k.r.supervisor == SupervisorCode::Stopped as u8));
    // Standing up, still e-stopped: over IPC the stop stays latched (the default policy) ...
    ctl.sim_mut().request_stop();
    run_until(&mut ctl, 66.0);
    assert!(ctl.sim().truth().posture.knee_flexion.abs() < 0.1, "standing: {}", ctl.sim().truth().posture.knee_flexion);
    let Reply::Refused(r) = ctl.apply_command(Command::Reset) else { panic!("an IPC reset ended a latched e-stop") };
    assert_eq!(r.reason, RefusalReason::EmergencyStopLatched, "{r}: {r:?}");
    // ... and a reset at the device recalibrates on the upright stance.
    ctl.request(Request::Reset);
    let after = run_until(&mut ctl, 68.0);
    assert_eq!(after[0].r.supervisor, SupervisorCode::Calibrating as u8);
    let calibrating = after.iter().take_while(|k| k.r.supervisor == SupervisorCode::Calibrating as u8).count();
    assert!(calibrating >= 80 && after[..calibrating].iter().all(|k| k.r.faults == 0), "a clean calibration");
    let assisting = &after[calibrating..];
    assert!(!assisting.is_empty() && assisting.iter().all(|k| k.r.supervisor == SupervisorCode::Assisting as u8 && k.r.faults == 0));
    assert!(assisting.iter().all(|k| k.r.knee_flexion.abs() < 0.1), "the IMUs were zeroed upright");
}

#[test]
fn an_ipc_reset_ends_an_emergency_stop_when_the_policy_allows_it() {
    let mut ctl = controller(&config_text(&[("motion = \"static_squat\"", "motion = \"stand\"")], "[ipc]\nreset_after_estop = true\n"));
    run_until(&mut ctl, 3.0);
    assert_eq!(ctl.apply_command(Command::EmergencyStop), Reply::Accepted);
    run_until(&mut ctl, 4.0);
    assert_eq!(ctl.state(), SupervisorCode::Stopped);
    assert_eq!(ctl.apply_command(Command::Reset), Reply::Accepted);
    let after = run_until(&mut ctl, 4.1);
    assert_eq!(after[0].r.supervisor, SupervisorCode::Calibrating as u8);
}

#[test]
fn faulted_and_e_stopped_runs_do_not_exit_0() {
    // A drive fault 3 s in: the device makes itself safe and the session ends in fault; the
    // binary's exit code says so (3), as an emergency stop's does (4, the SIGINT test above).
    let dir = tempfile::tempdir().unwrap();
    let model = controller_support::repo().join("models/s1-default.gpr.json");
    let text = controller_support::config_text(
        &[
            ("duration_s = 300.0", "duration_s = 6.0"),
            ("gpr_model = \"../models/s1-default.gpr.json\"", &format!("gpr_model = {:?}", controller_support::path_str(&model))),
        ],
        "[[sim.faults]]\ntarget = \"actuator\"\nkind = \"over_temperature\"\nstart_s = 3.0\n",
    );
    let config = dir.path().join("faulty.toml");
    std::fs::write(&config, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_exo-controller")).arg("--config").arg(&config).arg("--no-log").output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("session: faulted (exit code 3)"), "{stdout}");
}

#[test]
fn a_dead_logger_faults_the_run_unless_told_to_continue() {
    // Found on main: with the disk full the log's writer thread died 4 s into a session; the
    // controller went on actuating 17 s with no log and no event, then exited 2 without its
    // summary. A file-size limit (bash's `ulimit -f`, in KiB) fails the log's writes the same way;
    // the session is long enough (to V = 0.8, about 85 s) that its log passes the limit early
    // in it, however fast the loop runs.
    let dir = tempfile::tempdir().unwrap();
    let model = controller_support::repo().join("models/s1-default.gpr.json");
    for (policy, code, said) in [("fault", 3, "faulting the session"), ("continue", 0, "ASSISTING ON WITHOUT A LOG")] {
        let text = controller_support::config_text(
            &[
                ("gpr_model = \"../models/s1-default.gpr.json\"", &format!("gpr_model = {:?}", controller_support::path_str(&model))),
                // Chunks written every 10 ms of wall time: the writer meets the limit while the
                // session runs, however fast the machine runs it.
                (
                    "path = \"exo-session.mcap\"",
                    &format!("path = \"exo-session.mcap\"\non_log_failure = {policy:?}\nflush_period_s = 0.01"),
                ),
            ],
            "",
        );
        let config = dir.path().join(format!("{policy}.toml"));
        std::fs::write(&config, text).unwrap();
        let log = dir.path().join(format!("{policy}.mcap"));
        let out = std::process::Command::new("bash")
            .args(["-c", "ulimit -f 200; exec \"$0\" --config \"$1\" --log \"$2\""])
            .arg(env!("CARGO_BIN_EXE_exo-controller"))
            .arg(&config)
            .arg(&log)
            .output()
            .unwrap();
        let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert_eq!(out.status.code(), Some(code), "{policy}: {stdout}\n{stderr}");
        assert!(stderr.contains("the session log stopped being written at") && stderr.contains(said), "{policy}: {stderr}");
        assert!(stdout.contains("warning: the session log stopped being written"), "{policy}: {stdout}");
        if policy == "fault" {
            assert!(stdout.contains("supervisor: fault (faults 0x100)"), "{stdout}");
            assert!(stdout.contains("session: faulted (exit code 3)"), "{stdout}");
        } else {
            assert!(stdout.contains("session: completed (exit code 0)"), "{stdout}");
        }
    }
}
