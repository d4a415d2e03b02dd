//! Crash safety of the device binary's log: an `exo-controller`
//! running the simulated S1 at real-time pace is killed with SIGKILL mid-run; `exo log recover`
//! turns its cut MCAP file into a valid one holding every tick from the start up to at most
//! about one flush period (1 s) before the kill.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use controller_support::realtime_ipc_config;
use exo_log::TickReader;

const PREFIX: &str = "exo-kill-test";

#[test]
fn a_controller_killed_mid_run_loses_at_most_about_one_second_of_log() {
    if !exo_ipc::shared_memory_available() {
        println!("skipped: /dev/shm is not available (the test reads the live tick time over iceoryx2)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let device = format!("kill-{}", std::process::id());
    let config = realtime_ipc_config(dir.path(), PREFIX, &device, &[]);
    let log = dir.path().join("killed.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_exo-controller"))
        .arg("--config")
        .arg(&config)
        .arg("--log")
        .arg(&log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();

    // Let it run about 3.5 simulated (= wall) seconds, reading its tick time over IPC.
    let started = Instant::now();
    let (t_seen, seen_at) = loop {
        let out = Command::new(env!("CARGO_BIN_EXE_exo"))
            .args(["monitor", "--once", "--prefix", PREFIX, "--device", &device, "--timeout", "2"])
            .output()
            .unwrap();
        let view = String::from_utf8_lossy(&out.stdout).into_owned();
        if let Some(t) = view.split("  t ").nth(1).and_then(|s| s.split(' ').next()).and_then(|s| s.parse::<f64>().ok())
            && t >= 3.5
        {
            break (t, Instant::now());
        }
        assert!(started.elapsed() < Duration::from_secs(60), "the controller never reached 3.5 s: {view}");
        std::thread::sleep(Duration::from_millis(100));
    };
    child.kill().unwrap(); // SIGKILL
    let killed_after = seen_at.elapsed().as_secs_f64();
    child.wait().unwrap();
    let t_kill = t_seen + killed_after;

    let recovered = dir.path().join("killed.recovered.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_exo")).args(["log", "recover"]).arg(&log).arg("-o").arg(&recovered).output().unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{report}{}", String::from_utf8_lossy(&out.stderr));
    let check = Command::new(env!("CARGO_BIN_EXE_exo")).args(["log", "check"]).arg(&recovered).output().unwrap();
    assert!(check.status.success(), "the recovered file is valid: {}", String::from_utf8_lossy(&check.stdout));

    let ticks: Vec<_> = TickReader::open(&recovered).unwrap().map(Result::unwrap).collect();
    for (k, r) in ticks.iter().enumerate() {
        assert_eq!(r.tick, k as u64, "every tick from the start, none missing");
    }
    let t_last = ticks.last().unwrap().time_ns as f64 * 1e-9;
    let lost = t_kill - t_last;
    println!("killed at ~{t_kill:.2} s, recovered up to {t_last:.2} s: {lost:.2} s lost\n{report}");
    assert!(lost <= 1.3, "{lost:.2} s lost (flush period 1 s)");
    assert!(t_last >= 1.0, "recovered {t_last} s");
}
