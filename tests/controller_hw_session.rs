//! A session of `exo-controller` on real protocols: `exo hw emulate` emulates the Exo-Muscle's
//! devices (four VN-100s on ptys, two Net F/T RDT servers on 127.0.0.1, an AK80-9 in MIT mode
//! behind an SLCAN adapter on a pty, a load cell printing lines on a pty), fed by the simulated
//! subject of the bundled configuration; `exo-controller --config` runs the hardware
//! configuration it writes, at real-time pace, through exo-drivers.
//!
//! - The MFAC static squat over the protocols reaches its fatigue stop within 2 % of the time
//!   the simulated backend (lock-step, same subject, same seed) takes. The stop is V = 0.15
//!   here (about 11 s of wall time); `scripts/hw_emulated_squat.sh` runs the full V = 0.8.
//! - Each emulated fault puts the supervisor in fault within one control period of the moment
//!   it can be seen (at once for a cable pulled or an error code; after the driver's or the
//!   checks' staleness limit for a device gone silent), and the force reference then ramps
//!   down to pretension at the rate limit, never outside the limits.
//!
//! The sessions run one at a time (real-time loops on a small machine). Every wait is bounded.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

/// One real-time session at a time.
static SERIAL: Mutex<()> = Mutex::new(());

mod controller_support;
use controller_support::{BinaryRun, run_binary};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled configuration with its model path made absolute and its fatigue stop at `stop`.
fn sim_config(dir: &Path, stop: f64) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("config/default.toml")).unwrap();
    let model = repo().join("models/s1-default.gpr.json");
    assert!(text.contains("gpr_model = \"../models/s1-default.gpr.json\""));
    assert!(text.contains("stop_at_fatigue = 0.8"));
    let text = text
        .replace(
            "gpr_model = \"../models/s1-default.gpr.json\"",
            &format!("gpr_model = {:?}", model.display().to_string()),
        )
        .replace("stop_at_fatigue = 0.8", &format!("stop_at_fatigue = {stop}"));
    let path = dir.join("sim.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A running `exo hw emulate` and the lines it printed.
struct Emulator {
    child: Child,
    lines: Receiver<String>,
    printed: Vec<String>,
}

impl Emulator {
    /// Starts `exo hw emulate --config CONFIG --write-config DIR/hw.toml ARGS` and waits for it
    /// to say it is ready.
    fn start(config: &Path, dir: &Path, args: &[&str]) -> (Self, PathBuf) {
        let hw = dir.join("hw.toml");
        let mut child = Command::new(env!("CARGO_BIN_EXE_exo"))
            .args(["hw", "emulate", "--config"])
            .arg(config)
            .arg("--write-config")
            .arg(&hw)
            .args(["--limit", "90"])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (send, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if send.send(line).is_err() {
                    break;
                }
            }
        });
        let mut emulator = Self { child, lines, printed: Vec::new() };
        emulator.wait_for("run: exo-controller", Duration::from_secs(30));
        (emulator, hw)
    }

    /// Waits for a line starting with `prefix`.
    fn wait_for(&mut self, prefix: &str, limit: Duration) -> String {
        let started = Instant::now();
        loop {
            if let Some(l) = self.printed.iter().find(|l| l.starts_with(prefix)) {
                return l.clone();
            }
            let left = limit.checked_sub(started.elapsed()).unwrap_or_else(|| {
                panic!("exo hw emulate did not print '{prefix}...' within {limit:?}; it printed {:#?}", self.printed)
            });
            match self.lines.recv_timeout(left) {
                Ok(line) => self.printed.push(line),
                Err(_) => panic!("exo hw emulate did not print '{prefix}...'; it printed {:#?}", self.printed),
            }
        }
    }

    /// Waits for it to end by itself (the controller's session is over), at most `limit`.
    fn finish(mut self, limit: Duration) -> Vec<String> {
        let started = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(status.success(), "exo hw emulate: {status}; {:#?}", self.printed);
                break;
            }
            if started.elapsed() > limit {
                self.child.kill().unwrap();
                self.child.wait().unwrap();
                panic!("exo hw emulate still running after the session: {:#?}", self.printed);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.printed.extend(self.lines.try_iter());
        std::mem::take(&mut self.printed)
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `exo-controller ARGS`, killing it after `limit`.
fn controller(args: &[&str], limit: Duration) -> BinaryRun {
    run_binary(env!("CARGO_BIN_EXE_exo-controller"), args, None, limit)
}

/// The `time to V = ...: T s` of a summary.
fn time_to_v(summary: &str) -> f64 {
    let line =
        summary.lines().find(|l| l.trim_start().starts_with("time to V =")).unwrap_or_else(|| panic!("{summary}"));
    let t = line.split(": ").nth(1).and_then(|r| r.split(" s").next()).unwrap();
    t.parse().unwrap()
}

/// The rows of one channel's CSV export of `log`, as maps of column to value.
fn csv_rows(log: &Path, channel: &str) -> Vec<BTreeMap<String, String>> {
    let dir = log.with_extension("csv");
    let report = exo_log::export_csv(log, Some(&dir), &[channel.to_owned()]).unwrap();
    let file = &report.files[0].path;
    let text = std::fs::read_to_string(file).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines.map(|l| header.iter().map(|h| h.to_string()).zip(l.split(',').map(str::to_owned)).collect()).collect()
}

/// The session metadata of `log`.
fn session_metadata(log: &Path) -> BTreeMap<String, String> {
    exo_log::info(log).unwrap().metadata("exo.session").unwrap().clone()
}

#[test]
fn an_mfac_squat_over_the_protocols_matches_the_simulated_backend() {
    let _serial = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let config = sim_config(dir.path(), 0.15);
    let config_arg = config.display().to_string();

    let sim = controller(&["--config", &config_arg, "--no-log", "--pace", "fast"], Duration::from_secs(120));
    assert_eq!(sim.code, Some(0), "{}\n{}", sim.stdout, sim.stderr);
    let t_sim = time_to_v(&sim.stdout);

    let (emulator, hw) = Emulator::start(&config, dir.path(), &[]);
    let log = dir.path().join("hw.mcap");
    let (hw_arg, log_arg) = (hw.display().to_string(), log.display().to_string());
    let run = controller(&["--config", &hw_arg, "--log", &log_arg, "--duration", "40"], Duration::from_secs(90));
    let printed = emulator.finish(Duration::from_secs(10));
    assert_eq!(run.code, Some(0), "stdout:\n{}\nstderr:\n{}\nemulator: {printed:#?}", run.stdout, run.stderr);
    assert!(run.stdout.contains("sim-s1 on its devices with MFAC (real-time pace)"), "{}", run.stdout);
    let t_hw = time_to_v(&run.stdout);
    eprintln!("time to V = 0.15: simulated backend {t_sim:.2} s, emulated devices {t_hw:.2} s");
    assert!(
        (t_hw - t_sim).abs() <= 0.02 * t_sim,
        "time to V = 0.15: {t_hw} s on the emulated devices, {t_sim} s simulated"
    );

    // The supervisor left start-up through calibration to assisting, and nothing faulted.
    let events = csv_rows(&log, "events");
    let transitions: Vec<(&str, &str)> = events
        .iter()
        .filter(|e| e["kind"] == "supervisor_transition")
        .map(|e| (e["from_state"].as_str(), e["to_state"].as_str()))
        .collect();
    assert_eq!(&transitions[..2], [("startup", "calibrating"), ("calibrating", "assisting")], "{events:#?}");
    assert!(events.iter().all(|e| e["kind"] != "fault"), "{events:#?}");
    // Every device's identity went into the log.
    let meta = session_metadata(&log);
    assert_eq!(meta["backend"], "hardware");
    for role in ["imu thigh", "imu calf", "imu rear_shoe", "imu front_shoe", "wrench front", "wrench rear"] {
        assert!(meta.contains_key(&format!("hardware.{role}")), "{role} in {meta:#?}");
    }
    assert!(meta["hardware.actuator"].starts_with("AK drive id 1 (ak80-9, cubemars firmware)"), "{meta:#?}");
    assert!(meta["hardware.load cell"].contains("(text lines) on "), "{meta:#?}");
    assert!(meta["clock_epoch_monotonic_ns"].parse::<u64>().is_ok());
    assert!(printed.iter().any(|l| l.starts_with("emulator: session of")), "{printed:#?}");
}

/// How long a fault may take to show as a supervisor fault: the time it needs to become
/// visible (`visible_after`), one control period, and scheduling slack on a shared machine.
fn detection_bound(visible_after: Duration) -> Duration {
    visible_after + Duration::from_millis(10) + Duration::from_millis(15)
}

/// Runs a session with `fault` injected 5 s in; returns how long the controller took to
/// fault after the injection, and checks the ramp-down.
fn fault_session(fault: &str, visible_after: Duration, want_bits: &[&str]) {
    let _serial = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let config = sim_config(dir.path(), 0.8);
    let spec = format!("{fault}@5");
    let (mut emulator, hw) = Emulator::start(&config, dir.path(), &["--fault", &spec]);
    let log = dir.path().join("fault.mcap");
    let (hw_arg, log_arg) = (hw.display().to_string(), log.display().to_string());
    let run = controller(&["--config", &hw_arg, "--log", &log_arg, "--duration", "7"], Duration::from_secs(60));
    let injected = emulator.wait_for(&format!("fault {fault} injected"), Duration::from_secs(5));
    drop(emulator);
    assert_eq!(run.code, Some(3), "{fault}: stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);

    let injected_ns: u64 = injected.split("CLOCK_MONOTONIC ").nth(1).unwrap().trim_end_matches(" ns)").parse().unwrap();
    let epoch_ns: u64 = session_metadata(&log)["clock_epoch_monotonic_ns"].parse().unwrap();
    let events = csv_rows(&log, "events");
    let first_fault = events.iter().find(|e| e["kind"] == "fault").unwrap_or_else(|| panic!("{fault}: {events:#?}"));
    let fault_ns = epoch_ns + (first_fault["time_s"].parse::<f64>().unwrap() * 1e9) as u64;
    let latency = Duration::from_nanos(fault_ns.saturating_sub(injected_ns));
    let names: Vec<&str> =
        first_fault.iter().filter(|(k, _)| k.starts_with("fault_names")).map(|(_, v)| v.as_str()).collect();
    eprintln!("{fault}: supervisor fault {latency:?} after the injection ({names:?})");
    assert!(fault_ns >= injected_ns, "{fault}: a fault before the injection: {first_fault:?}");
    assert!(latency <= detection_bound(visible_after), "{fault}: {latency:?} to fault");
    assert!(
        want_bits.iter().any(|b| names.contains(b)),
        "{fault}: fault bits {names:?}, expected one of {want_bits:?}"
    );

    // From the fault on: the reference falls by at most df_max per tick to f_min and stays in
    // [f_min, f_max]; it had been assisting.
    let ticks = csv_rows(&log, "actuator");
    let fault_tick: u64 = first_fault["tick"].parse().unwrap();
    let force: Vec<(u64, f64)> =
        ticks.iter().map(|r| (r["tick"].parse().unwrap(), r["force_ref"].parse().unwrap())).collect();
    let before = force.iter().filter(|(t, _)| *t < fault_tick).map(|(_, f)| *f).fold(0.0, f64::max);
    assert!(before > 5.5, "{fault}: the session was assisting before the fault (max F_ref {before} N)");
    let after: Vec<f64> = force.iter().filter(|(t, _)| *t >= fault_tick).map(|(_, f)| *f).collect();
    for w in after.windows(2) {
        assert!(
            w[1] <= w[0] + 1e-9 && w[0] - w[1] <= 10.0 + 1e-9,
            "{fault}: F_ref {} -> {} N after the fault",
            w[0],
            w[1]
        );
    }
    assert!(after.iter().all(|f| (5.0 - 1e-9..=180.0).contains(f)), "{fault}: {after:?}");
    assert!((after.last().unwrap() - 5.0).abs() < 1e-9, "{fault}: ends at {:?}", after.last());
}

#[test]
fn a_pulled_imu_cable_faults_within_a_period() {
    fault_session("imu-calf:unplug", Duration::ZERO, &["sensor_lost"]);
}

#[test]
fn bad_imu_checksums_fault_once_the_imu_has_no_valid_sample_for_its_silence_limit() {
    // The VN-100 driver's silence limit (50 ms); the checks' staleness (20 ms) is shorter, so
    // whichever the last good sample crosses first.
    fault_session("imu-thigh:bad-checksums", Duration::from_millis(50), &["stale_sensor", "sensor_lost"]);
}

#[test]
fn lost_rdt_datagrams_fault_after_the_staleness_limit() {
    fault_session("wrench-front:loss", Duration::from_millis(20), &["stale_sensor", "sensor_lost"]);
}

#[test]
fn a_drive_error_code_faults_within_a_period() {
    fault_session("drive:error", Duration::ZERO, &["actuator"]);
}

#[test]
fn bus_off_faults_within_a_period() {
    fault_session("bus:off", Duration::from_millis(5), &["actuator", "sensor_lost"]);
}

#[test]
fn a_pulled_load_cell_cable_faults_within_a_period() {
    fault_session("load-cell:unplug", Duration::ZERO, &["sensor_lost", "stale_sensor", "actuator"]);
}
