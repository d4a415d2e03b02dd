//! One control loop: `exo sim run` drives the controller that `exo-controller` deploys. On the
//! same configuration and seed the two binaries' logs hold the same tick records bit for bit
//! (timing fields aside: wall-clock measurements of the machine, not of the controller).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use std::path::Path;
use std::process::Command;

use controller_support::{config_text, path_str, repo};
use exo_log::TickReader;
use exo_record::TickRecord;

/// The records of a log with the wall-clock fields zeroed.
fn ticks(path: &Path) -> Vec<TickRecord> {
    TickReader::open(path)
        .unwrap()
        .map(|r| {
            let mut r = r.unwrap();
            (r.compute_time, r.solver_time, r.wake_latency) = (0.0, 0.0, 0.0);
            r
        })
        .collect()
}

/// Every bit of two records: the floats by their bits (NaN payloads included), the rest by
/// their exact printed values (Rust prints finite floats exactly enough to round-trip).
fn same_bits(a: &TickRecord, b: &TickRecord) -> bool {
    let floats = a.floats().iter().zip(b.floats()).all(|(x, y)| x.iter().map(|v| v.to_bits()).eq(y.iter().map(|v| v.to_bits())));
    floats && format!("{a:?}") == format!("{b:?}")
}

fn run(bin: &str, args: &[&str]) {
    let out = Command::new(bin).args(args).output().unwrap();
    assert!(out.status.success(), "{bin} {args:?}:\n{}\n{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
}

#[test]
fn exo_sim_run_and_exo_controller_log_the_same_ticks() {
    let dir = tempfile::tempdir().unwrap();
    let model = repo().join("models/s1-default.gpr.json");
    // 12 simulated seconds of S1's static squat under MFAC, seed 3, from a file elsewhere.
    let text = config_text(
        &[
            ("seed = 0", "seed = 3"),
            ("duration_s = 300.0", "duration_s = 12.0"),
            ("gpr_model = \"../models/s1-default.gpr.json\"", &format!("gpr_model = {:?}", path_str(&model))),
        ],
        "",
    );
    let config = dir.path().join("device.toml");
    std::fs::write(&config, text).unwrap();
    let (a, b) = (dir.path().join("controller.mcap"), dir.path().join("sim-run.mcap"));
    let config = path_str(&config);
    run(env!("CARGO_BIN_EXE_exo-controller"), &["--config", &config, "--log", &path_str(&a)]);
    run(env!("CARGO_BIN_EXE_exo"), &["sim", "run", "--config", &config, "--log", &path_str(&b)]);
    let (a, b) = (ticks(&a), ticks(&b));
    assert!(a.len() > 1100, "{} ticks", a.len());
    assert_eq!(a.len(), b.len());
    let differing: Vec<u64> = a.iter().zip(&b).filter(|(x, y)| !same_bits(x, y)).map(|(x, _)| x.tick).collect();
    assert!(differing.is_empty(), "{} ticks differ, first {:?}", differing.len(), differing.first());
    // The run assisted: the records are of the controller, not of a stub.
    assert!(a.iter().any(|r| r.supervisor == exo_record::SupervisorCode::Assisting as u8 && r.force_ref > 10.0));
}

#[test]
fn exo_sim_run_overrides_change_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("mfac.mcap"), dir.path().join("constant.mcap"));
    let exo = env!("CARGO_BIN_EXE_exo");
    run(exo, &["sim", "run", "--duration", "6", "--log", &path_str(&a)]);
    run(exo, &["sim", "run", "--duration", "6", "--law", "constant", "--fraction", "0.15", "--log", &path_str(&b)]);
    let (a, b) = (ticks(&a), ticks(&b));
    assert!(a.iter().all(|r| r.law == exo_record::LawCode::Mfac as u8));
    assert!(b.iter().all(|r| r.law == exo_record::LawCode::Constant as u8));
    let out = Command::new(exo).args(["sim", "run", "--law", "pid"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--law must be none, constant or mfac, got 'pid'"));
}
