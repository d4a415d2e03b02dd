//! Bad configurations are errors that name the key and the allowed range;
//! the bundled default and the commented example are valid.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use controller_support::{config_text, parse, repo};
use exo_runtime::Config;

fn error(text: &str) -> String {
    parse(text).err().map(|e| e.to_string()).unwrap_or_else(|| panic!("accepted:\n{text}"))
}

#[test]
fn bundled_default_and_example_are_valid() {
    let d = Config::bundled_default().unwrap();
    assert_eq!(d.law(), exo_record::Law::Mfac);
    assert_eq!(d.sim.as_ref().unwrap().subject, exo_sim::SubjectChoice::S1);
    assert_eq!(d.law.mfac.w_r, 0.95);
    let example = Config::load(repo().join("config/example.toml")).unwrap();
    assert_eq!(example.checks.max_age_ms, 20.0);
    assert_eq!(example.resolve(&example.subject.gpr_model), repo().join("config/../models/s1-default.gpr.json"));
}

#[test]
fn an_unknown_key_is_named() {
    let e = error(&config_text(&[("w_r = 0.95", "w_r = 0.95\nw_rr = 0.4")], ""));
    assert!(e.contains("unknown field `w_rr`"), "{e}");
    let e = error(&config_text(&[], "[bogus]\nx = 1\n"));
    assert!(e.contains("unknown field `bogus`"), "{e}");
}

#[test]
fn a_missing_key_is_named() {
    let e = error(&config_text(&[("f_max = 180.0\n", "")], ""));
    assert!(e.contains("missing field `f_max`"), "{e}");
    let e = error(&config_text(&[("c_f = 10.00\n", "")], ""));
    assert!(e.contains("missing field `c_f`"), "{e}");
    let e = error(&config_text(&[("kind = \"mfac\"", "kind = \"constant\"")], ""));
    assert!(e.contains("law.constant.fraction"), "{e}");
}

#[test]
fn an_out_of_range_value_names_the_key_and_the_range() {
    let e = error(&config_text(&[("w_r = 0.95", "w_r = 1.5")], ""));
    assert_eq!(e, "config: law.mfac.w_r = 1.5 is outside [0, 1]");
    let e = error(&config_text(&[("df_max = 10.0", "df_max = -1.0")], ""));
    assert_eq!(e, "config: limits.df_max = -1 is outside (0, 500]");
    let e = error(&config_text(&[("f_max = 180.0", "f_max = 4.0")], ""));
    assert_eq!(e, "config: limits.f_max = 4 is outside (limits.f_min = 5, 500]");
    let e = error(&config_text(&[("kind = \"mfac\"", "kind = \"constant\"")], "[law.constant]\nfraction = 2.0\n"));
    assert_eq!(e, "config: law.constant.fraction = 2 is outside [0, 1]");
    let e = error(&config_text(&[], "[realtime]\ncontrol_priority = 120\n"));
    assert_eq!(e, "config: realtime.control_priority = 120 is outside [1, 99]");
    // A fault entry is typed when it is read: the error names the entry, its line and the key.
    let e = error(&config_text(&[], "[[sim.faults]]\ntarget = \"load_cell\"\nkind = \"nan\"\nstart_s = -1.0\n"));
    assert!(e.starts_with("config: sim.faults[0]: ") && e.ends_with("start_s = -1 is outside [0, 86400]"), "{e}");
}

#[test]
fn bad_choices_say_what_is_allowed() {
    let e = error(&config_text(&[("backend = \"sim\"", "backend = \"can\"")], ""));
    assert!(e.contains("device.backend = \"can\" is not available yet"), "{e}");
    // Closed sets are enums: the error names the key, shows the line and lists the set.
    let e = error(&config_text(&[("kind = \"mfac\"", "kind = \"pid\"")], ""));
    assert!(e.starts_with("config: law.kind: ") && e.contains("kind = \"pid\""), "{e}");
    assert!(e.ends_with("unknown variant `pid`, expected one of `none`, `constant`, `mfac`"), "{e}");
    let e = error(&config_text(&[], "[[sim.faults]]\ntarget = \"knee\"\nkind = \"nan\"\nstart_s = 1.0\n"));
    assert!(e.starts_with("config: sim.faults[0].target: ") && e.contains("unknown variant `knee`, expected one of `imu.thigh`"), "{e}");
    let e = error(&config_text(&[], "[[sim.faults]]\ntarget = \"actuator\"\nkind = \"nan\"\nstart_s = 1.0\n"));
    assert!(e.starts_with("config: sim.faults[0]: ") && e.contains("the actuator takes unresponsive, over_current"), "{e}");
    let e = error(&config_text(&[("motion = \"static_squat\"", "motion = \"dance\"")], ""));
    assert!(e.starts_with("config: sim.motion: ") && e.contains("unknown variant `dance`, expected one of `m1`"), "{e}");
    let e = error(&config_text(&[("m_th = 0.08", "m_th = 0.08\ngpr_std = \"median\"")], ""));
    assert!(e.starts_with("config: subject.gpr_std: ") && e.contains("unknown variant `median`, expected `exact` or `mean_only`"), "{e}");
    let e = error(&config_text(&[("pace = \"fast\"", "pace = \"slow\"")], ""));
    assert!(e.starts_with("config: sim.pace: ") && e.contains("unknown variant `slow`"), "{e}");
    let e = error("not toml [");
    assert!(e.starts_with("config: TOML parse error"), "{e}");
}

#[test]
fn the_binary_checks_a_config_and_refuses_a_bad_one() {
    let bin = env!("CARGO_BIN_EXE_exo-controller");
    let ok = std::process::Command::new(bin).args(["--check-config"]).output().unwrap();
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(String::from_utf8_lossy(&ok.stdout).contains("config OK"));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, config_text(&[("w_r = 0.95", "w_r = 1.5")], "")).unwrap();
    let bad = std::process::Command::new(bin).arg("--config").arg(&path).arg("--check-config").output().unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("law.mfac.w_r = 1.5 is outside [0, 1]"), "{err}");
}

#[test]
fn limits_that_contradict_each_other_are_refused_by_name() {
    // The plausible load-cell range must exceed the over-tension fault (1.2 x f_max = 216 N).
    let e = error(&config_text(&[], "[checks]\nload_cell_max_n = 200.0\n"));
    assert!(e.starts_with("config: checks.load_cell_max_n = 200 is outside (216, 10000]"), "{e}");
    // A commanded step of dF_max must not look like a broken load cell.
    let e = error(&config_text(&[], "[checks]\nload_cell_jump_n = 5.0\n"));
    assert!(e.starts_with("config: checks.load_cell_jump_n = 5 is outside [10, 10000]"), "{e}");
    // Under SCHED_FIFO the two loops need a CPU each.
    let e = error(&config_text(&[], "[realtime]\ncontrol_cpu = 1\nforce_cpu = 1\n"));
    assert!(e.contains("realtime.force_cpu") && e.contains("other than realtime.control_cpu"), "{e}");
    // A crash must lose at most about a flush period.
    let e = error(&config_text(&[("path = \"exo-session.mcap\"", "path = \"exo-session.mcap\"\nflush_period_s = 30.0")], ""));
    assert_eq!(e, "config: logging.flush_period_s = 30 is outside [0.01, 5]");
}

#[test]
fn a_config_path_of_dev_zero_or_a_fifo_is_refused_before_reading() {
    // /dev/zero would read until memory runs out, a FIFO would block start-up.
    let e = Config::load("/dev/zero").unwrap_err().to_string();
    assert_eq!(e, "config /dev/zero: not a regular file (a character device)");
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("config.fifo");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let e = Config::load(&fifo).unwrap_err().to_string();
    assert!(e.ends_with("not a regular file (a FIFO)"), "{e}");
    let e = Config::load(dir.path()).unwrap_err().to_string();
    assert!(e.ends_with("not a regular file (a directory)"), "{e}");
    // A file above the cap, even if it were TOML.
    let big = dir.path().join("big.toml");
    std::fs::write(&big, vec![b'#'; exo_runtime::MAX_CONFIG_BYTES as usize + 1]).unwrap();
    let e = Config::load(&big).unwrap_err().to_string();
    assert!(e.ends_with("1048577 bytes, more than the 1048576 a configuration may have"), "{e}");
    // The binary says the same and exits non-zero, without hanging.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_exo-controller")).arg("--config").arg(&fifo).arg("--check-config").output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a regular file (a FIFO)"));
}

#[test]
fn a_log_path_that_is_a_directory_fails_check_config() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_exo-controller");
    let check = |log: &std::path::Path| std::process::Command::new(bin).arg("--check-config").arg("--log").arg(log).output().unwrap();
    let out = check(dir.path());
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is a directory"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = check(&dir.path().join("missing/session.mcap"));
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = check(&dir.path().join("session.mcap"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
