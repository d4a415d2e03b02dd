//! `exo hw probe` end to end: the built `exo` binary against the device emulators of
//! `exo_drivers::emulate`, run in this process: a VN-100 and an SLCAN adapter (with AK drives on
//! a loopback bus behind it) on pseudo-terminal pairs, whose slave path the binary opens as it
//! would `/dev/ttyUSB0`; a Net F/T RDT server on 127.0.0.1. Then the cases where nothing
//! answers (a pty nobody serves, a UDP port nobody serves): exit code 2, a message saying what
//! was tried, within a few seconds. Loopback only; every wait is bounded.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use exo_core::kinematics::Wrench;
use exo_drivers::SerialPort;
use exo_drivers::ak::{AkEmulator, AkFirmware, AkModel, MitLimits};
use exo_drivers::can::loopback::{LoopbackBus, LoopbackHandle};
use exo_drivers::emulate::{
    AkDriveEmulator, EmulatorThread, NetFtServer, NetFtServerConfig, SharedValue, SlcanAdapterConfig,
    SlcanAdapterEmulator, Vn100Emulator, Vn100EmulatorConfig,
};
use exo_drivers::vn100::encode::Measurement;

/// The longest one `exo` run may take before the test kills it and fails.
const RUN_LIMIT: Duration = Duration::from_secs(10);
/// How long a probe that finds nothing may take.
const NO_DEVICE_LIMIT: Duration = Duration::from_secs(4);
/// How often the emulator threads poll.
const PERIOD: Duration = Duration::from_micros(300);
/// Emulator threads end by themselves after this.
const EMULATOR_LIMIT: Option<Duration> = Some(Duration::from_secs(30));

mod controller_support;
use controller_support::{BinaryRun, run_binary};

/// Runs `exo ARGS`, killing it after [`RUN_LIMIT`].
fn exo(args: &[&str]) -> BinaryRun {
    run_binary(env!("CARGO_BIN_EXE_exo"), args, None, RUN_LIMIT)
}

fn assert_answered(run: &BinaryRun, args: &str) {
    assert_eq!(run.code, Some(0), "exo {args}: stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);
}

fn assert_no_device(run: &BinaryRun, args: &str, message: &str) {
    assert_eq!(run.code, Some(2), "exo {args}: stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);
    assert!(run.stderr.starts_with("exo hw probe: "), "{}", run.stderr);
    assert!(run.stderr.contains(message), "exo {args}: expected '{message}' in:\n{}", run.stderr);
    assert!(run.took < NO_DEVICE_LIMIT, "exo {args} took {:?}", run.took);
}

/// The value after `label` in `line` (`position   2.0000 rad` -> 2.0).
fn number_after(line: &str, label: &str) -> f64 {
    let rest = &line[line.find(label).unwrap_or_else(|| panic!("'{label}' in '{line}'")) + label.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn ports_lists_and_exits_zero() {
    let run = exo(&["hw", "probe", "ports"]);
    assert_answered(&run, "hw probe ports");
    assert!(!run.stdout.is_empty());
}

// ---------------------------------------------------------------------------------------------
// VN-100

#[test]
fn vn100_probe_prints_identity_and_samples_from_the_emulator() {
    let (master, slave) = SerialPort::pty_pair().unwrap();
    let truth =
        SharedValue::new(Measurement { ypr: [12.5, -3.25, 45.0], accel: [0.0, 0.0, -9.81], ..Measurement::default() });
    let emulator = Vn100Emulator::new(master, truth, Vn100EmulatorConfig::default()).unwrap();
    let emulator = EmulatorThread::spawn_limited(emulator, PERIOD, EMULATOR_LIMIT).unwrap();
    let run = exo(&["hw", "probe", "vn100", slave.name(), "--samples", "3"]);
    assert_answered(&run, "hw probe vn100");
    let out = &run.stdout;
    for want in ["VN-100T", "100012345", "2.1.0.0", "115200 baud"] {
        assert!(out.contains(want), "'{want}' in:\n{out}");
    }
    let samples: Vec<&str> = out.lines().filter(|l| l.starts_with("sample ") && l.contains("yaw")).collect();
    assert_eq!(samples.len(), 3, "{out}");
    for line in samples {
        assert!((number_after(line, "yaw") - 12.5).abs() < 1e-3, "{line}");
        assert!((number_after(line, "pitch") + 3.25).abs() < 1e-3, "{line}");
        assert!((number_after(line, "roll") - 45.0).abs() < 1e-3, "{line}");
    }
    // The driver's default output: binary at 100 Hz (the measured rate is the poll's, loosely).
    let rate = out.lines().find(|l| l.starts_with("sample rate")).unwrap();
    let hz = number_after(rate, "sample rate");
    assert!((50.0..=150.0).contains(&hz), "{rate}");
    assert!(emulator.with(|e| e.binary_output().is_some()), "the probe configured the driver's output");
    drop(slave);
}

#[test]
fn vn100_probe_on_a_silent_port_exits_2_naming_port_and_baud() {
    let (_master, slave) = SerialPort::pty_pair().unwrap();
    let run = exo(&["hw", "probe", "vn100", slave.name(), "--baud", "230400"]);
    let message = format!("no VN-100 answered on {} at 230400 baud", slave.name());
    assert_no_device(&run, "hw probe vn100 (silent)", &message);
    assert!(run.stderr.contains("--baud"), "says what to check: {}", run.stderr);
}

#[test]
fn vn100_probe_on_a_missing_port_exits_2() {
    let run = exo(&["hw", "probe", "vn100", "/dev/ttyUSB-exo-missing"]);
    assert_no_device(&run, "hw probe vn100 (missing)", "no VN-100 answered on /dev/ttyUSB-exo-missing at 115200 baud");
}

// ---------------------------------------------------------------------------------------------
// SLCAN adapter + AK drives

type Plant = Box<dyn FnMut(Duration, f64) -> (f64, f64) + Send>;
type Drive = EmulatorThread<AkDriveEmulator<LoopbackHandle, Plant>>;
type Adapter = EmulatorThread<SlcanAdapterEmulator<SerialPort, LoopbackHandle>>;

fn limits() -> MitLimits {
    MitLimits::of(AkModel::Ak80_9, AkFirmware::CubeMars).unwrap()
}

/// A drive `id` on `bus`, its shaft at `angle` rad turning at `speed` rad/s, temperature byte
/// `temperature_raw`.
fn drive(bus: &LoopbackBus, id: u8, angle: f64, speed: f64, temperature_raw: u8) -> Drive {
    let plant: Plant = Box::new(move |_, _| (angle, speed));
    let mut firmware = AkEmulator::new(id, limits());
    firmware.temperature_raw = temperature_raw;
    EmulatorThread::spawn_limited(AkDriveEmulator::new(bus.handle(), firmware, plant), PERIOD, EMULATOR_LIMIT).unwrap()
}

/// An SLCAN adapter on `bus` behind a pty: the adapter's thread and the slave for the binary.
fn adapter(bus: &LoopbackBus) -> (Adapter, SerialPort) {
    let (master, slave) = SerialPort::pty_pair().unwrap();
    let adapter = SlcanAdapterEmulator::new(master, bus.handle(), SlcanAdapterConfig::default());
    (EmulatorThread::spawn_limited(adapter, PERIOD, EMULATOR_LIMIT).unwrap(), slave)
}

#[test]
fn ak_probe_finds_the_drives_without_moving_them() {
    let bus = LoopbackBus::new();
    let drives = [drive(&bus, 2, 2.0, 1.5, 65), drive(&bus, 5, -7.25, 0.0, 90)];
    let (adapter, slave) = adapter(&bus);
    let args = ["hw", "probe", "ak", "--slcan", slave.name(), "--ids", "1-6", "--timeout-ms", "200"];
    let run = exo(&args);
    assert_answered(&run, "hw probe ak");
    let out = &run.stdout;
    let line = |id: &str| out.lines().find(|l| l.starts_with(&format!("id {id:>3}:"))).map(str::to_owned);
    let two = line("2").unwrap_or_else(|| panic!("id 2 in:\n{out}"));
    let five = line("5").unwrap_or_else(|| panic!("id 5 in:\n{out}"));
    for id in ["1", "3", "4", "6"] {
        assert!(line(id).is_none(), "id {id} did not answer:\n{out}");
    }
    assert!(out.contains("no reply from ids 1, 3, 4, 6"), "{out}");
    // 16-bit position, 12-bit velocity over the AK80-9's ranges.
    let (p_step, v_step) = (25.0 / 65535.0, 100.0 / 4095.0);
    assert!((number_after(&two, "position") - 2.0).abs() <= p_step, "{two}");
    assert!((number_after(&two, "velocity") - 1.5).abs() <= v_step, "{two}");
    assert!((number_after(&five, "position") + 7.25).abs() <= p_step, "{five}");
    // The temperature byte less 40 deg C; no fault.
    assert!(two.contains("temperature 25 degC (raw 65)") && two.contains("error 0 (None)"), "{two}");
    assert!(five.contains("temperature 50 degC (raw 90)"), "{five}");
    // Nothing moved: each drive got one frame (exit motor mode), never entered motor mode and
    // never decoded a command.
    for d in &drives {
        d.with(|d| {
            assert_eq!((d.drive.received, d.drive.motor_mode, d.drive.last_command), (1, false, None));
        });
    }
    let commands = adapter.with(|a| a.commands().to_vec());
    assert_eq!(&commands[..3], ["C", "S8", "O"], "{commands:?}");
}

#[test]
fn ak_probe_with_no_drive_on_the_bus_exits_2() {
    let bus = LoopbackBus::new();
    let (_adapter, slave) = adapter(&bus);
    let run = exo(&["hw", "probe", "ak", "--slcan", slave.name(), "--ids", "1-3", "--timeout-ms", "50"]);
    let message = format!("no AK drive answered on ids 1-3 through {} at 1 Mbit/s", slave.name());
    assert_no_device(&run, "hw probe ak (no drive)", &message);
    assert!(run.stderr.contains("termination"), "{}", run.stderr);
}

#[test]
fn ak_probe_on_a_silent_port_exits_2_saying_no_adapter() {
    let (_master, slave) = SerialPort::pty_pair().unwrap();
    let run = exo(&["hw", "probe", "ak", "--slcan", slave.name(), "--bitrate", "500k"]);
    assert_no_device(&run, "hw probe ak (silent)", &format!("no SLCAN adapter answered on {}", slave.name()));
}

#[test]
fn ak_probe_says_socketcan_is_not_built_in_and_rejects_bad_arguments() {
    let run = exo(&["hw", "probe", "ak", "--socketcan", "vcan0"]);
    assert_no_device(&run, "hw probe ak --socketcan", "SocketCAN (vcan0) is not built into this exo");
    for bad in [["--ids", "0-3"], ["--ids", "5-2"], ["--bitrate", "333k"], ["--model", "ak99-1"]] {
        let mut args = vec!["hw", "probe", "ak", "--slcan", "/dev/null"];
        args.extend(bad);
        let run = exo(&args);
        assert_eq!(run.code, Some(2), "{bad:?}: {}", run.stderr);
        assert!(run.stderr.contains(bad[1]), "{bad:?}: {}", run.stderr);
    }
}

// ---------------------------------------------------------------------------------------------
// Net F/T

#[test]
fn netft_probe_prints_the_wrench_and_stops_the_stream() {
    let truth = SharedValue::new(Wrench::new(10.5, -2.25, 300.0, 1.5, -0.75, 0.125));
    let config = NetFtServerConfig { limit: Duration::from_secs(30), ..NetFtServerConfig::default() };
    let server = NetFtServer::bind(config, truth).unwrap();
    let addr = server.local_addr().unwrap().to_string();
    let server = server.spawn().unwrap();
    let run = exo(&["hw", "probe", "netft", &addr]);
    assert_answered(&run, "hw probe netft");
    let out = &run.stdout;
    let force = out.lines().find(|l| l.starts_with("force")).unwrap();
    let torque = out.lines().find(|l| l.starts_with("torque")).unwrap();
    for (line, label, want) in [(force, "Fx", 10.5), (force, "Fy", -2.25), (force, "Fz", 300.0), (torque, "Tz", 0.125)]
    {
        assert!((number_after(line, label) - want).abs() < 1e-4, "{label} in {line}");
    }
    assert!(out.contains("(ok)"), "{out}");
    // The probe stopped the stream it started.
    let started = Instant::now();
    while server.with(|s| s.is_streaming()) {
        assert!(started.elapsed() < Duration::from_secs(2), "the stream was not stopped");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Counts per unit from the command line: twice the counts per newton reads half the force.
    let run = exo(&["hw", "probe", "netft", &addr, "--counts-per-force", "2000000"]);
    assert_answered(&run, "hw probe netft --counts-per-force");
    let force = run.stdout.lines().find(|l| l.starts_with("force")).unwrap().to_owned();
    assert!((number_after(&force, "Fx") - 5.25).abs() < 1e-4, "{force}");
}

#[test]
fn netft_probe_where_nobody_serves_exits_2() {
    // A port that is bound but never answers, and one that nobody has bound (refused).
    let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
    let closed = UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    for addr in [silent.local_addr().unwrap(), closed] {
        let addr = addr.to_string();
        let run = exo(&["hw", "probe", "netft", &addr, "--timeout-ms", "300"]);
        assert_no_device(&run, "hw probe netft (nobody)", &format!("no Net F/T answered at {addr}"));
        assert!(run.stderr.contains("RDT"), "says what to check: {}", run.stderr);
    }
}
