//! Shared fixtures of the controller end-to-end tests: configurations built from the bundled
//! default with a few keys changed, and a lock-step run that collects every tick's record.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use exo_record::TickRecord;
use exo_runtime::Config;
use exo_runtime::{SimController, load_gpr};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled default's text.
pub fn default_text() -> String {
    std::fs::read_to_string(repo().join("config/default.toml")).unwrap()
}

/// The default with `replace` applied (pairs of exact line -> new text) and `append`ed TOML.
pub fn config_text(replace: &[(&str, &str)], append: &str) -> String {
    let mut text = default_text();
    for (from, to) in replace {
        assert!(text.contains(from), "default.toml has no line {from:?}");
        text = text.replacen(from, to, 1);
    }
    text.push('\n');
    text.push_str(append);
    text
}

/// Parses `text` as a config file of `config/` (so the bundled model path resolves).
pub fn parse(text: &str) -> Result<Config, exo_runtime::ConfigError> {
    Config::from_toml_str(text, &repo().join("config"))
}

/// A controller for `text`, logging off.
pub fn controller(text: &str) -> SimController {
    let config = parse(text).unwrap();
    let gpr = load_gpr(&config, None).unwrap();
    SimController::new(&config, gpr).unwrap()
}

/// Runs `ticks` control ticks, returning every record.
pub fn run_ticks(ctl: &mut SimController, ticks: usize) -> Vec<TickRecord> {
    (0..ticks).map(|_| *ctl.run_tick().unwrap()).collect()
}

/// One tick's record and whether the supervisor let the motor be driven.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    pub r: TickRecord,
    pub motor: bool,
}

/// Runs until simulated time `t` (s).
pub fn run_until(ctl: &mut SimController, t: f64) -> Vec<Tick> {
    let mut out = Vec::new();
    while ctl.sim().truth().time + 1e-9 < t {
        let r = *ctl.run_tick().unwrap();
        out.push(Tick { r, motor: ctl.output().motor_enabled });
    }
    out
}

/// The time of a record, s.
pub fn t(r: &TickRecord) -> f64 {
    r.time_ns as f64 * 1e-9
}

/// A law section.
pub fn law(kind: &str) -> Vec<(&'static str, String)> {
    vec![("kind = \"mfac\"", format!("kind = \"{kind}\""))]
}

pub fn path_str(p: &Path) -> String {
    p.display().to_string()
}

/// Writes into `dir` a config of the bundled default at real-time pace with IPC on under
/// `prefix`/`device` (the model path made absolute), `replace` applied too; returns its path.
pub fn realtime_ipc_config(dir: &Path, prefix: &str, device: &str, replace: &[(&str, &str)]) -> PathBuf {
    let model = repo().join("models/s1-default.gpr.json");
    let model_line = format!("gpr_model = {:?}", model.display().to_string());
    let mut pairs = vec![
        ("gpr_model = \"../models/s1-default.gpr.json\"", model_line.as_str()),
        ("pace = \"fast\"", "pace = \"realtime\""),
    ];
    pairs.extend_from_slice(replace);
    let toml = config_text(&pairs, &format!("[ipc]\nenabled = true\ndevice = \"{device}\"\nprefix = \"{prefix}\"\n"));
    let path = dir.join("device.toml");
    std::fs::write(&path, toml).unwrap();
    path
}

/// How a run of one of the built binaries ended.
pub struct BinaryRun {
    /// Its exit code (`None`: killed by a signal).
    pub code: Option<i32>,
    /// Its standard output.
    pub stdout: String,
    /// Its standard error.
    pub stderr: String,
    /// How long it ran.
    pub took: std::time::Duration,
}

/// Runs the binary `exe` with `args` (in `dir` if given), its output captured; kills it and
/// fails the test after `limit`.
pub fn run_binary(exe: &str, args: &[&str], dir: Option<&Path>, limit: std::time::Duration) -> BinaryRun {
    use std::io::Read;
    use std::process::{Command, Stdio};
    let started = std::time::Instant::now();
    let mut command = Command::new(exe);
    command.args(args).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    if let Some(dir) = dir {
        command.current_dir(dir);
    }
    let mut child = command.spawn().unwrap();
    // Drained on their own threads, so a chatty binary cannot block on a full pipe.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        out.read_to_string(&mut s).map(|_| s)
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        err.read_to_string(&mut s).map(|_| s)
    });
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > limit {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("{exe} {args:?} still running after {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let took = started.elapsed();
    BinaryRun { code: status.code(), stdout: out.join().unwrap().unwrap(), stderr: err.join().unwrap().unwrap(), took }
}
