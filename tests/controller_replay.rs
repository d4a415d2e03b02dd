//! Replay: the raw sensor readings of a recorded run, fed through the same
//! control tick, reproduce the recorded outputs bit for bit (timing fields aside), from memory
//! and from the MCAP log, NaN and infinite readings included; with other settings the same
//! readings give other outputs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use std::path::Path;
use std::process::{Command, Output};

use controller_support::{config_text, controller, parse, repo, run_ticks};
use exo_log::{LogOptions, LogWriter, TickReader};
use exo_record::{TickRecord, fault};
use exo_runtime::{Replay, replay_file, same_outputs};

#[test]
fn replaying_a_run_with_its_settings_reproduces_every_tick_exactly() {
    // A fault burst and an emergency stop are part of the run, so their inputs replay too.
    let text = config_text(&[], "[[sim.faults]]\ntarget = \"imu.calf\"\nkind = \"spike\"\nstart_s = 5.0\nduration_s = 0.01\nmagnitude = 90.0\n");
    let mut ctl = controller(&text);
    let recorded = run_ticks(&mut ctl, 700);
    assert!(recorded.iter().any(|r| r.faults != 0), "the run has a fault");
    assert!(recorded.iter().any(|r| r.solver_status != 0 && r.law == 2), "MFAC ran");
    let mut replay = Replay::new(&parse(&text).unwrap(), None).unwrap();
    for r in &recorded {
        let out = *replay.feed(r);
        assert!(same_outputs(&out, r), "tick {} differs:\nreplayed {out:?}\nrecorded {r:?}", r.tick);
    }
}

#[test]
fn replaying_with_another_law_changes_the_outputs() {
    let text = config_text(&[], "");
    let mut ctl = controller(&text);
    let recorded = run_ticks(&mut ctl, 500);
    let other = config_text(&[("kind = \"mfac\"", "kind = \"constant\"")], "[law.constant]\nfraction = 0.15\n");
    let mut replay = Replay::new(&parse(&other).unwrap(), None).unwrap();
    let mut differ = 0;
    for r in &recorded {
        let out = *replay.feed(r);
        assert_eq!(out.q, r.q, "the sensing is the same");
        if out.force_ref != r.force_ref {
            differ += 1;
            assert!(out.force_ref > r.force_ref, "15 % assists more than MFAC early on");
        }
    }
    assert!(differ > 100, "{differ} ticks with another force");
}

/// Runs `exo-controller` with `args`; fails the test with its output unless the session ran
/// (exit code 0, or 3 for a session that ended in fault, as those with scheduled faults do).
fn exo_controller(args: &[&std::ffi::OsStr]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_exo-controller")).args(args).output().unwrap();
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "exo-controller {args:?}:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Writes `text` as a configuration file in `dir`, the bundled GPR model by absolute path.
fn write_config(dir: &Path, text: &str) -> std::path::PathBuf {
    let model = repo().join("models/s1-default.gpr.json");
    let text = text.replacen("gpr_model = \"../models/s1-default.gpr.json\"", &format!("gpr_model = {:?}", model.display().to_string()), 1);
    let path = dir.join("device.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs `exo-controller` for 5 simulated seconds with `config` (the bundled default if
/// `None`), logging to `log`, then replays the log with the same configuration; returns the
/// replay's report line.
fn run_and_replay(config: Option<&Path>, log: &Path) -> String {
    let config_args: Vec<&std::ffi::OsStr> = config.map(|c| vec!["--config".as_ref(), c.as_os_str()]).unwrap_or_default();
    let mut run = config_args.clone();
    run.extend(["--duration".as_ref(), "5".as_ref(), "--log".as_ref(), log.as_os_str()]);
    exo_controller(&run);
    let mut replay = config_args;
    replay.extend(["--replay".as_ref(), log.as_os_str()]);
    String::from_utf8_lossy(&exo_controller(&replay).stdout).into_owned()
}

#[test]
fn replaying_an_mcap_log_reproduces_it() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let out = run_and_replay(None, &log);
    assert!(out.contains(" 0 differ"), "{out}");
    let ticks = TickReader::open(&log).unwrap().count();
    assert!(out.contains(&format!("replayed {ticks} ticks")) && ticks >= 500, "{ticks} ticks in the log: {out}");
}

#[test]
fn a_log_with_nan_sensor_faults_replays_exactly() {
    let faults = "[[sim.faults]]\ntarget = \"imu.calf\"\nkind = \"nan\"\nstart_s = 2.0\nduration_s = 0.05\n\n\
                  [[sim.faults]]\ntarget = \"load_cell\"\nkind = \"nan\"\nstart_s = 2.0\nduration_s = 0.05\n";
    // Both at once: the first fault ends the run (ramp to pretension, then stop).
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path(), &config_text(&[], faults));
    let log = dir.path().join("nan.mcap");
    let out = run_and_replay(Some(&config), &log);
    assert!(out.contains(" 0 differ"), "{out}");
    // The log holds the NaN readings themselves, and the faults they raised.
    let ticks: Vec<TickRecord> = TickReader::open(&log).unwrap().map(Result::unwrap).collect();
    assert!(ticks.iter().any(|r| r.imu_euler_deg[3..6].iter().all(|x| x.is_nan())), "a NaN calf IMU reading");
    assert!(ticks.iter().any(|r| r.force_measured.is_nan()), "a NaN load cell reading");
    assert!(ticks.iter().any(|r| r.faults & fault::IMPLAUSIBLE_SENSOR != 0), "the NaN was detected");
}

#[test]
fn infinite_and_odd_nan_readings_in_a_log_replay_exactly() {
    // Sensor inputs no simulated fault produces: infinities and a NaN with a payload.
    let text = config_text(&[], "");
    let config = parse(&text).unwrap();
    let mut ctl = controller(&text);
    let mut inputs = run_ticks(&mut ctl, 500);
    let odd_nan = f64::from_bits(0xfff8_0000_dead_beef);
    inputs[300].imu_euler_deg[4] = f64::INFINITY;
    inputs[310].wrench_front[2] = f64::NEG_INFINITY;
    inputs[320].force_measured = odd_nan;
    inputs[330].motor_velocity = f64::INFINITY;
    // What the tick makes of them: the recording.
    let mut tick = Replay::new(&config, None).unwrap();
    let recorded: Vec<TickRecord> = inputs.iter().map(|r| *tick.feed(r)).collect();
    assert!(recorded[300].faults & fault::IMPLAUSIBLE_SENSOR != 0, "the infinite reading is a fault");

    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("inf.mcap");
    let (logger, writer) = LogWriter::create(&log, &LogOptions { queue_capacity: 1024, ..LogOptions::default() }).unwrap();
    for r in &recorded {
        assert!(logger.push(r));
    }
    writer.finish().unwrap();

    let back: Vec<TickRecord> = TickReader::open(&log).unwrap().map(Result::unwrap).collect();
    assert_eq!(back.len(), recorded.len());
    for (b, r) in back.iter().zip(&recorded) {
        assert_eq!(format!("{b:?}"), format!("{r:?}"), "tick {} reads back as written", r.tick);
    }
    assert_eq!(back[320].force_measured.to_bits(), odd_nan.to_bits());
    assert_eq!(back[300].imu_euler_deg[4], f64::INFINITY);
    let report = replay_file(&config, &log, None).unwrap();
    assert_eq!((report.ticks, report.differing), (500, 0), "{report:?}");
}
