//! `exo-controller` with `device.backend = "hardware"` end to end: the built binary against the
//! device emulators of `exo_drivers::emulate`, run in this process. Four VN-100s on four
//! pseudo-terminal pairs, two Net F/T RDT servers on 127.0.0.1, an SLCAN adapter with an AK
//! drive behind it on a loopback bus, a load-cell amplifier printing lines on a pty; the
//! configuration is `config/exo-muscle.example.toml` with its ports replaced by the emulators'.
//! `--check-config` identifies every device (one line each, exit 0) without moving the drive;
//! with the calf IMU unplugged it exits 2 naming `imu calf` and its port. A run (without
//! `--check-config`) on devices that do not answer stops at start-up naming each. Loopback only;
//! every wait is bounded.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use exo_core::kinematics::Wrench;
use exo_drivers::SerialPort;
use exo_drivers::ak::{AkEmulator, AkFirmware, AkModel, MitLimits};
use exo_drivers::can::loopback::{LoopbackBus, LoopbackHandle};
use exo_drivers::emulate::{
    AkDriveEmulator, EmulatorThread, LineOutput, LoadCellStreamEmulator, NetFtServer, NetFtServerConfig, SharedValue,
    SlcanAdapterConfig, SlcanAdapterEmulator, Vn100Emulator, Vn100EmulatorConfig,
};
use exo_drivers::loadcell::{LineFormat, Scaling};
use exo_drivers::vn100::encode::Measurement;

mod controller_support;
use controller_support::{BinaryRun, run_binary};

/// The longest one `exo-controller` run may take before the test kills it and fails.
const RUN_LIMIT: Duration = Duration::from_secs(20);
/// How often the emulator threads poll.
const PERIOD: Duration = Duration::from_micros(300);
/// Emulator threads end by themselves after this.
const EMULATOR_LIMIT: Option<Duration> = Some(Duration::from_secs(60));
/// The example's IMU roles, in the order of its tables.
const ROLES: [&str; 4] = ["thigh", "calf", "rear_shoe", "front_shoe"];

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn example() -> String {
    std::fs::read_to_string(repo().join("config/exo-muscle.example.toml")).unwrap()
}

/// Runs `exo-controller ARGS` in `dir`, killing it after [`RUN_LIMIT`].
fn controller(args: &[&str], dir: &Path) -> BinaryRun {
    run_binary(env!("CARGO_BIN_EXE_exo-controller"), args, Some(dir), RUN_LIMIT)
}

/// `from` replaced by `to` in `text`, which must contain it.
fn replace(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} in the example");
    text.replacen(from, to, 1)
}

type Imu = EmulatorThread<Vn100Emulator<SerialPort, SharedValue<Measurement>>>;
type Plant = Box<dyn FnMut(Duration, f64) -> (f64, f64) + Send>;
type Drive = EmulatorThread<AkDriveEmulator<LoopbackHandle, Plant>>;

/// Every emulated device, and the pty ends the binary opens (kept open here, so each pty lives
/// as long as the test).
struct Bench {
    imus: Vec<Imu>,
    imu_ports: Vec<SerialPort>,
    netft: Vec<EmulatorThread<NetFtServer<SharedValue<Wrench>>>>,
    netft_addrs: Vec<String>,
    drive: Drive,
    _adapter: EmulatorThread<SlcanAdapterEmulator<SerialPort, LoopbackHandle>>,
    adapter_port: SerialPort,
    _load_cell: EmulatorThread<LoadCellStreamEmulator<LineOutput<SerialPort>, SharedValue<f64>>>,
    load_cell_port: SerialPort,
    _bus: LoopbackBus,
}

fn bench() -> Bench {
    let mut imus = Vec::new();
    let mut imu_ports = Vec::new();
    for i in 0..4u32 {
        let (master, slave) = SerialPort::pty_pair().unwrap();
        let truth = SharedValue::new(Measurement { ypr: [10.0 * f64::from(i), 0.0, 0.0], ..Measurement::default() });
        let config = Vn100EmulatorConfig { serial_number: 100_012_340 + i, ..Vn100EmulatorConfig::default() };
        let emulator = Vn100Emulator::new(master, truth, config).unwrap();
        imus.push(EmulatorThread::spawn_limited(emulator, PERIOD, EMULATOR_LIMIT).unwrap());
        imu_ports.push(slave);
    }
    let mut netft = Vec::new();
    let mut netft_addrs = Vec::new();
    for fz in [300.0, 450.0] {
        let truth = SharedValue::new(Wrench::new(1.5, -2.25, fz, 0.5, -0.25, 0.125));
        let config = NetFtServerConfig { limit: Duration::from_secs(60), ..NetFtServerConfig::default() };
        let server = NetFtServer::bind(config, truth).unwrap();
        netft_addrs.push(server.local_addr().unwrap().to_string());
        netft.push(server.spawn().unwrap());
    }
    let bus = LoopbackBus::new();
    let limits = MitLimits::of(AkModel::Ak80_9, AkFirmware::CubeMars).unwrap();
    let plant: Plant = Box::new(|_, _| (2.0, 0.0));
    let mut firmware = AkEmulator::new(1, limits);
    firmware.temperature_raw = 65;
    let drive =
        EmulatorThread::spawn_limited(AkDriveEmulator::new(bus.handle(), firmware, plant), PERIOD, EMULATOR_LIMIT)
            .unwrap();
    let (master, adapter_port) = SerialPort::pty_pair().unwrap();
    let adapter = SlcanAdapterEmulator::new(master, bus.handle(), SlcanAdapterConfig::default());
    let adapter = EmulatorThread::spawn_limited(adapter, PERIOD, EMULATOR_LIMIT).unwrap();
    let (master, load_cell_port) = SerialPort::pty_pair().unwrap();
    let format = LineFormat { unit: Some("kg".to_owned()), unit_required: false };
    let scaling = Scaling { scale: 9.806_65, offset: 0.0 };
    let cell =
        LoadCellStreamEmulator::new(LineOutput::new(master, format), SharedValue::new(100.0), scaling, 200.0).unwrap();
    let load_cell = EmulatorThread::spawn_limited(cell, PERIOD, EMULATOR_LIMIT).unwrap();
    Bench {
        imus,
        imu_ports,
        netft,
        netft_addrs,
        drive,
        _adapter: adapter,
        adapter_port,
        _load_cell: load_cell,
        load_cell_port,
        _bus: bus,
    }
}

/// The example with its ports and addresses replaced by the bench's, its relative paths made
/// absolute.
fn bench_config(b: &Bench) -> String {
    let mut text = example();
    for (role, port) in ROLES.iter().zip(&b.imu_ports) {
        let from = format!("\"/dev/serial/by-id/usb-FTDI_VN-100_{role}-if00-port0\"");
        text = replace(&text, &from, &format!("{:?}", port.name()));
    }
    text = replace(&text, "\"192.168.1.1:49152\"", &format!("{:?}", b.netft_addrs[0]));
    text = replace(&text, "\"192.168.1.2:49152\"", &format!("{:?}", b.netft_addrs[1]));
    text = replace(&text, "\"/dev/serial/by-id/usb-CANable_slcan-if00\"", &format!("{:?}", b.adapter_port.name()));
    text =
        replace(&text, "\"/dev/serial/by-id/usb-FTDI_loadcell-if00-port0\"", &format!("{:?}", b.load_cell_port.name()));
    let root = repo().display().to_string();
    text = replace(&text, "urdf = \"../", &format!("urdf = \"{root}/"));
    replace(&text, "gpr_model = \"../", &format!("gpr_model = \"{root}/"))
}

/// The line of `stdout` that starts with `prefix`.
fn line<'a>(stdout: &'a str, prefix: &str) -> &'a str {
    stdout.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("a line '{prefix}...' in:\n{stdout}"))
}

#[test]
fn check_config_identifies_every_device_then_names_the_one_unplugged() {
    let b = bench();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("exo-muscle.toml");
    std::fs::write(&config, bench_config(&b)).unwrap();
    let config = config.display().to_string();
    let args = ["--config", config.as_str(), "--check-config", "--no-log"];

    let run = controller(&args, dir.path());
    assert_eq!(run.code, Some(0), "stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);
    let out = &run.stdout;
    assert!(out.starts_with("config OK: device exo-muscle-1 (hardware backend), law mfac"), "{out}");
    for (i, (role, port)) in ROLES.iter().zip(&b.imu_ports).enumerate() {
        let want = format!("imu {role}: VN-100T serial {} firmware 2.1.0.0 on {}", 100_012_340 + i, port.name());
        assert_eq!(line(out, &format!("imu {role}: ")), want);
    }
    for (role, (addr, fz)) in ["front", "rear"].iter().zip(b.netft_addrs.iter().zip(["300.000", "450.000"])) {
        let l = line(out, &format!("wrench {role}: "));
        assert!(l.starts_with(&format!("wrench {role}: Net F/T streaming, force 1.500 -2.250 {fz} N")), "{l}");
        assert!(l.ends_with(&format!("(ok) on {addr}")), "{l}");
    }
    let actuator = line(out, "actuator: ");
    let want = format!("on {} (SLCAN, CAN at 1 Mbit/s)", b.adapter_port.name());
    assert!(actuator.starts_with("actuator: AK drive id 1 (ak80-9, cubemars firmware) position "), "{actuator}");
    let position: f64 = actuator.split("position ").nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
    // 16 bits over +-12.5 rad.
    assert!((position - 2.0).abs() <= 25.0 / 65535.0 + 1e-4, "{actuator}");
    assert!(
        actuator.contains("temperature 25 degC error 0 (None), at rest") && actuator.ends_with(&want),
        "{actuator}"
    );
    let cell = line(out, "load cell: ");
    let newtons: f64 = cell["load cell: ".len()..].split_whitespace().next().unwrap().parse().unwrap();
    assert!((newtons - 100.0).abs() < 0.01, "{cell}");
    assert!(cell.ends_with(&format!("N (text lines) on {}", b.load_cell_port.name())), "{cell}");
    assert_eq!(out.lines().count(), 1 + 4 + 2 + 1 + 1, "{out}");
    // Nothing moved: the drive got "exit motor mode" only; both streams were stopped.
    b.drive.with(|d| assert_eq!((d.drive.received, d.drive.motor_mode, d.drive.last_command), (1, false, None)));
    let started = Instant::now();
    while b.netft.iter().any(|s| s.with(|s| s.is_streaming())) {
        assert!(started.elapsed() < Duration::from_secs(2), "a Net F/T stream was left running");
        std::thread::sleep(Duration::from_millis(5));
    }

    // The calf IMU's cable pulled: exit 2 naming it and its port; the others still answer.
    b.imus[1].with(|e| e.unplug());
    let started = Instant::now();
    let run = controller(&args, dir.path());
    assert_eq!(run.code, Some(2), "stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);
    let calf = b.imu_ports[1].name();
    assert!(run.stderr.starts_with(&format!("exo-controller: error: imu calf on {calf}: ")), "{}", run.stderr);
    assert!(run.stderr.contains("hardware.imus.calf.baud"), "says what to check: {}", run.stderr);
    assert_eq!(run.stderr.lines().count(), 1, "only the calf fails: {}", run.stderr);
    assert!(!run.stdout.contains("imu calf"), "{}", run.stdout);
    for prefix in
        ["imu thigh: ", "imu rear_shoe: ", "imu front_shoe: ", "wrench front: ", "wrench rear: ", "actuator: "]
    {
        line(&run.stdout, prefix);
    }
    assert!(started.elapsed() < Duration::from_secs(10), "took {:?}", started.elapsed());
}

#[test]
fn a_hardware_run_whose_devices_do_not_answer_names_every_one_and_exits_2() {
    // The example's devices are not on this machine: a run stops at start-up, before either
    // loop, and lists each device with its port and what to check.
    let dir = tempfile::tempdir().unwrap();
    let config = repo().join("config/exo-muscle.example.toml").display().to_string();
    let started = Instant::now();
    let run = controller(&["--config", config.as_str(), "--no-log", "--duration", "1"], dir.path());
    assert_eq!(run.code, Some(2), "stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);
    assert!(run.stderr.starts_with("exo-controller: error: 8 device(s) did not answer at start-up:"), "{}", run.stderr);
    for device in [
        "imu thigh on /dev/serial/by-id/usb-FTDI_VN-100_thigh-if00-port0: ",
        "imu front_shoe on /dev/serial/by-id/usb-FTDI_VN-100_front_shoe-if00-port0: ",
        "wrench front on 192.168.1.1:49152: ",
        "wrench rear on 192.168.1.2:49152: ",
        "actuator on /dev/serial/by-id/usb-CANable_slcan-if00 (SLCAN, CAN at 1 Mbit/s): ",
        "load cell on /dev/serial/by-id/usb-FTDI_loadcell-if00-port0: ",
    ] {
        assert!(run.stderr.contains(device), "{device} in {}", run.stderr);
    }
    assert!(run.stdout.is_empty(), "{}", run.stdout);
    assert!(started.elapsed() < Duration::from_secs(10), "took {:?}", started.elapsed());
}

#[test]
fn the_example_parses_and_its_errors_name_the_key() {
    let text = example();
    let config = exo_runtime::Config::from_toml_str(&text, &repo().join("config")).unwrap();
    assert_eq!(config.device.backend, exo_runtime::Backend::Hardware);
    assert!(config.resolve(&config.subject.gpr_model).exists());
    let bad = replace(&text, "counts_per_torque = 1000000.0", "counts_per_torque = 0.0");
    let e = exo_runtime::Config::from_toml_str(&bad, &repo().join("config")).unwrap_err().to_string();
    assert_eq!(e, "config: hardware.wrench.front.counts_per_torque = 0 is outside (0, inf): finite and positive");
    let config = exo_runtime::Config::from_toml_str(&text, &repo().join("config")).unwrap();
    let ak = config.hardware.as_ref().unwrap().actuator.ak_config().unwrap();
    assert_eq!(ak.reply_timeout, Duration::from_millis(5));
    let bad = replace(&text, "reply_timeout_ms = 5.0", "reply_timeout_ms = 0.1");
    let e = exo_runtime::Config::from_toml_str(&bad, &repo().join("config")).unwrap_err().to_string();
    assert!(e.contains("hardware.actuator.reply_timeout_ms = 0.1 is outside [1, 100] ms"), "{e}");
    // Through the binary: the file's error, exit 2, before any device is opened.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, replace(&text, "drum_radius_m = 0.025", "drum_radius_m = 0.015")).unwrap();
    let path = path.display().to_string();
    let run = controller(&["--config", path.as_str(), "--check-config"], dir.path());
    assert_eq!(run.code, Some(2), "{}", run.stderr);
    assert!(run.stderr.contains("force_loop.position_min = -0.25 is outside [-0.1875, 0.1875] m"), "{}", run.stderr);
    assert!(run.stderr.contains("hardware.actuator.drum_radius_m = 0.015"), "{}", run.stderr);
}
