//! `exo hw probe ports|vn100|ak|netft`: is the device there, and what does it say? For someone
//! bringing up a device, before the controller is configured for it (issue "Real device
//! backends", item 8). Each probe uses the driver the controller uses (exo-drivers), prints
//! what the device answered, and exits 0 when it answered, 2 when it did not, with what was
//! tried and what to check (printed as `exo hw probe: MESSAGE`).
//!
//! - `ports`: the serial devices of this machine, with the USB descriptors the system has.
//! - `vn100 PORT`: the VN-100 start-up of the driver (pause output, read registers 1, 3, 4:
//!   model, serial number, firmware; configure the controller's default output, resume), then
//!   a few yaw/pitch/roll samples and the rate they arrive at. The output configuration goes
//!   to the device's volatile registers only (no write-settings command): a power cycle
//!   restores the saved one.
//! - `ak --slcan PORT`: each AK drive id through an SLCAN adapter, without moving anything:
//!   see [`probe_ak`] for why the probe sends "exit motor mode" and nothing else.
//! - `netft ADDR[:PORT]`: RDT streaming started, one record read and scaled, streaming stopped.
//!
//! `exo hw emulate --write-config FILE`: the Exo-Muscle's devices emulated on pseudo-terminals
//! and 127.0.0.1, fed by the simulated subject of a configuration
//! ([`exo_runtime::hardware::emulate`]); FILE is that configuration turned into a hardware one
//! for them, which `exo-controller --config FILE` runs. `--fault DEVICE:KIND@SECONDS` injects a
//! fault at a time of the session. It runs until the controller's session is over (the drive
//! leaves motor mode), the simulated motion ends, `--limit`, or SIGINT/SIGTERM.

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Subcommand};
use exo_drivers::ak::{self, AkErrorCode, AkFirmware, AkModel, MitLimits, MitReply};
use exo_drivers::can::slcan::{Bitrate, SlcanBus, SlcanSettings};
use exo_drivers::can::{CanBus, CanError};
use exo_drivers::netft::{NetFt, NetFtConfig, NetFtError, NetFtScale, RDT_PORT, RdtStatus};
use exo_drivers::serial::{PortKind, available_ports};
use exo_drivers::vn100::{OutputSettings, Vn100, Vn100Error, Vn100Settings};
use exo_drivers::{ByteStream, SerialPort};
use exo_hal::MonotonicClock;

use crate::fail;

/// Exit code when the device did not answer (or its port could not be opened).
const EXIT_NO_DEVICE: u8 = 2;
/// Exit code for an error of this machine (the port list cannot be read).
const EXIT_ERROR: u8 = 1;
/// The tool name in messages.
const TOOL: &str = "hw probe";

/// `exo hw`.
#[derive(Subcommand)]
pub enum HwCommand {
    /// Check that a device answers, and print what it says. Exit code 0 when it answered, 2
    /// when it did not.
    Probe {
        #[command(subcommand)]
        device: ProbeCommand,
    },
    /// Emulate the Exo-Muscle's devices (four VN-100s, two Net F/Ts, an AK drive behind an
    /// SLCAN adapter, a load cell), fed by a simulated subject, and write the hardware
    /// configuration `exo-controller --config` runs on them.
    Emulate(EmulateArgs),
}

/// `exo hw emulate`.
#[derive(Args)]
pub struct EmulateArgs {
    /// The configuration whose [sim] subject and motion feed the devices (default: the
    /// bundled one, simulated S1 static squat).
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    /// Where to write the hardware configuration for the emulated devices.
    #[arg(long, value_name = "FILE")]
    write_config: std::path::PathBuf,
    /// A fault to inject, DEVICE:KIND@SECONDS after the session starts (repeatable).
    #[arg(long = "fault", value_name = "DEVICE:KIND@SECONDS")]
    faults: Vec<exo_runtime::hardware::emulate::ScheduledFault>,
    /// VN-100 output rate, Hz (800 / an integer).
    #[arg(long, default_value_t = 200)]
    imu_rate: u32,
    /// Stop after this many seconds whatever happens.
    #[arg(long, default_value_t = 3600.0)]
    limit: f64,
}

/// `exo hw probe`.
#[derive(Subcommand)]
pub enum ProbeCommand {
    /// List the serial ports of this machine (USB vendor/product where the system knows them).
    Ports,
    /// Identify a VN-100 (model, serial number, firmware) and read a few samples.
    Vn100(Vn100Args),
    /// Ask AK-series drives behind an SLCAN adapter for their state, without moving them.
    Ak(AkArgs),
    /// Read one wrench from an ATI Net F/T over RDT.
    Netft(NetFtArgs),
}

/// `exo hw probe vn100`.
#[derive(Args)]
pub struct Vn100Args {
    /// The serial port (`/dev/ttyUSB0`).
    pub port: String,
    /// Line speed, bit/s (the VN-100's factory setting is 115200).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// How many samples to print.
    #[arg(long, default_value_t = 5)]
    pub samples: usize,
}

/// `exo hw probe ak`.
#[derive(Args)]
pub struct AkArgs {
    /// The SLCAN adapter's serial port (`/dev/ttyACM0`).
    #[arg(long, value_name = "PORT", required_unless_present = "socketcan", conflicts_with = "socketcan")]
    pub slcan: Option<String>,
    /// A SocketCAN interface (`can0`) instead: only in builds with exo-drivers' `socketcan`
    /// feature.
    #[arg(long, value_name = "IFACE")]
    pub socketcan: Option<String>,
    /// CAN bit rate: 10k, 20k, 50k, 100k, 125k, 250k, 500k, 800k or 1M (the AK drives' is 1M).
    #[arg(long, default_value = "1M", value_parser = parse_bitrate)]
    pub bitrate: Bitrate,
    /// Drive ids to ask: `1-8`, `3`, `1,4-6`.
    #[arg(long, default_value = "1-8", value_parser = parse_ids)]
    pub ids: MotorIds,
    /// The drives' model, for the MIT ranges the replies are scaled by: ak80-9, ak70-10,
    /// ak60-6, ak10-9, ak80-6, ak80-64.
    #[arg(long, default_value = "ak80-9", value_parser = parse_model)]
    pub model: AkModel,
    /// The drives' firmware: cubemars (8-byte replies), tmotor-v1.1 or tmotor-v2 (6-byte).
    #[arg(long, default_value = "cubemars", value_parser = parse_firmware)]
    pub firmware: AkFirmware,
    /// How long to wait for each drive's reply, ms.
    #[arg(long, default_value_t = 100)]
    pub timeout_ms: u64,
    /// deg C = temperature byte + this (the driver's default; see `AkConfig::temperature_offset`).
    #[arg(long, default_value_t = -40.0, allow_negative_numbers = true)]
    pub temperature_offset: f64,
    /// The adapter's serial line speed (USB CDC adapters ignore it).
    #[arg(long, default_value_t = 115_200)]
    pub serial_baud: u32,
}

/// `exo hw probe netft`.
#[derive(Args)]
pub struct NetFtArgs {
    /// The sensor: `192.168.1.1`, `192.168.1.1:49152`, `netft.local` (RDT port 49152 if none).
    pub addr: String,
    /// Counts per force unit (`cfgcpf` of the sensor's calibration page).
    #[arg(long, default_value_t = NetFtScale::default().counts_per_force)]
    pub counts_per_force: f64,
    /// Counts per torque unit (`cfgcpt`).
    #[arg(long, default_value_t = NetFtScale::default().counts_per_torque)]
    pub counts_per_torque: f64,
    /// How long to wait for a record, ms.
    #[arg(long, default_value_t = 1000)]
    pub timeout_ms: u64,
}

/// Drive ids, sorted, without repeats.
#[derive(Clone, Debug)]
pub struct MotorIds(Vec<u8>);

/// Runs `exo hw ...`.
pub fn run(command: &HwCommand) -> ExitCode {
    match command {
        HwCommand::Probe { device } => match device {
            ProbeCommand::Ports => probe_ports(),
            ProbeCommand::Vn100(args) => probe_vn100(args),
            ProbeCommand::Ak(args) => probe_ak(args),
            ProbeCommand::Netft(args) => probe_netft(args),
        },
        HwCommand::Emulate(args) => match emulate(args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(message) => fail("hw emulate", &message, EXIT_ERROR),
        },
    }
}

// ---------------------------------------------------------------------------------------------
// emulate

fn emulate(args: &EmulateArgs) -> Result<(), String> {
    use exo_runtime::hardware::emulate::{EmulatedDevice, EmulatorOptions};
    if !(args.limit.is_finite() && args.limit > 0.0 && args.limit <= 86_400.0) {
        return Err(format!("--limit = {} is outside (0, 86400] s", args.limit));
    }
    let device = crate::device_config::read(args.config.as_deref(), |_, e| e.to_string())?;
    let sim = device.config.sim.as_ref().ok_or("the configuration has no [sim] section to emulate")?;
    let out_dir = match args.write_config.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    // The written configuration's model files: the bundled model written beside it, a file's
    // paths made absolute (the new file may live elsewhere).
    let mut set = Vec::new();
    if let Some(model) = device.embedded_model {
        let name = std::path::Path::new(exo_runtime::DEFAULT_GPR_MODEL_PATH)
            .file_name()
            .map_or_else(|| "s1-default.gpr.json".into(), |n| n.to_string_lossy().into_owned());
        let path = out_dir.join(&name);
        std::fs::write(&path, model).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        set.push(("gpr_model", format!("{name:?}")));
    } else {
        let model = device.config.resolve(&device.config.subject.gpr_model);
        set.push(("gpr_model", format!("{:?}", absolute(&model)?)));
        if let exo_runtime::LegSource::File(urdf) = &device.config.subject.urdf {
            set.push(("urdf", format!("{:?}", absolute(&device.config.resolve(urdf))?)));
        }
    }
    let options = EmulatorOptions {
        imu_rate_hz: args.imu_rate,
        limit: Duration::from_secs_f64(args.limit),
        faults: args.faults.clone(),
        ..EmulatorOptions::default()
    };
    exo_runtime::install_signal_handlers()?;
    let emulated = EmulatedDevice::start(sim.sim_config(true), &options, |f| {
        println!("fault {} injected at session {:.3} s (CLOCK_MONOTONIC {} ns)", f.fault, f.session_s, f.monotonic_ns);
    })
    .map_err(|e| e.to_string())?;
    let text = emulated.hardware_config(&device.text, &set)?;
    std::fs::write(&args.write_config, text)
        .map_err(|e| format!("cannot write {}: {e}", args.write_config.display()))?;
    let p = emulated.ports();
    println!("emulated Exo-Muscle ready; hardware configuration written to {}", args.write_config.display());
    for (role, port) in ["thigh", "calf", "rear_shoe", "front_shoe"].iter().zip(&p.imus) {
        println!("  imu {role}: VN-100 on {port}");
    }
    for (role, addr) in ["front", "rear"].iter().zip(&p.wrench) {
        println!("  wrench {role}: Net F/T on {addr}");
    }
    println!("  actuator: AK80-9 id 1 behind an SLCAN adapter on {}", p.slcan);
    println!("  load cell: text lines on {}", p.load_cell);
    println!("run: exo-controller --config {}", args.write_config.display());
    let mut over_since: Option<Instant> = None;
    let end = emulated.wait(|e| {
        if exo_runtime::signalled() {
            return true;
        }
        // Half a second after the drive left motor mode, so the controller's last frames land.
        if e.session_over() {
            return over_since.get_or_insert_with(Instant::now).elapsed() > Duration::from_millis(500);
        }
        false
    });
    if let Some(error) = &end.error {
        return Err(format!("the simulator stopped: {error}"));
    }
    if end.started {
        println!(
            "emulator: session of {:.2} simulated s; the subject's true V = {:.3}, the simulated drive drew {:.1} J; \
             the simulator was at most {:.1} ms behind real time",
            end.sim_time_s,
            end.true_v,
            end.energy_j,
            end.max_lag_s * 1e3
        );
    } else {
        println!("emulator: no session started (the drive never entered motor mode)");
    }
    Ok(())
}

fn absolute(path: &std::path::Path) -> Result<std::path::PathBuf, String> {
    std::path::absolute(path).map_err(|e| format!("{}: {e}", path.display()))
}

// ---------------------------------------------------------------------------------------------
// ports

fn probe_ports() -> ExitCode {
    let ports = match available_ports() {
        Ok(ports) => ports,
        Err(e) => return fail(TOOL, &e.to_string(), EXIT_ERROR),
    };
    if ports.is_empty() {
        println!(
            "no serial ports found (a USB adapter shows as /dev/ttyUSB* or /dev/ttyACM*: check the cable and `dmesg`)"
        );
        return ExitCode::SUCCESS;
    }
    for port in &ports {
        println!("{:<22} {}", port.path, describe_port(&port.kind));
    }
    ExitCode::SUCCESS
}

fn describe_port(kind: &PortKind) -> String {
    match kind {
        PortKind::Usb { vid, pid, serial_number, manufacturer, product } => {
            let mut text = format!("usb {vid:04x}:{pid:04x}");
            for (label, value) in [("manufacturer", manufacturer), ("product", product), ("serial", serial_number)] {
                if let Some(value) = value {
                    text.push_str(&format!(" {label} '{value}'"));
                }
            }
            text
        }
        PortKind::Pci => "pci".to_owned(),
        PortKind::Bluetooth => "bluetooth".to_owned(),
        _ => "(nothing more known; opening it tells)".to_owned(),
    }
}

// ---------------------------------------------------------------------------------------------
// VN-100

/// How long samples are counted for the rate.
const RATE_WINDOW: Duration = Duration::from_millis(500);
/// How long to wait for the first sample after start-up.
const FIRST_SAMPLE_WAIT: Duration = Duration::from_secs(1);

fn probe_vn100(args: &Vn100Args) -> ExitCode {
    let no_answer = |detail: &str| {
        let message = format!(
            "no VN-100 answered on {} at {} baud ({detail}); check the cable and power, the port \
             (`exo hw probe ports`), and the baud rate (the factory setting is 115200; try --baud)",
            args.port, args.baud
        );
        fail(TOOL, &message, EXIT_NO_DEVICE)
    };
    let port = match SerialPort::open(&args.port, args.baud) {
        Ok(port) => port,
        Err(e) => return no_answer(&e.to_string()),
    };
    let settings = Vn100Settings::new("probe", args.port.as_str());
    let mut imu = match Vn100::start(port, MonotonicClock::new(), settings) {
        Ok(imu) => imu,
        Err(e @ Vn100Error::WrongModel { .. }) => {
            return fail(TOOL, &format!("a device answered on {}, but: {e}", args.port), EXIT_NO_DEVICE);
        }
        Err(e) => return no_answer(&e.to_string()),
    };
    if let Some(info) = imu.info() {
        println!("VN-100 on {} at {} baud", args.port, args.baud);
        println!("model            {}", info.model);
        println!("serial number    {}", info.serial_number);
        println!("firmware         {}", info.firmware);
    }
    if let OutputSettings::Binary(output) = imu.settings().output {
        println!("output           binary, configured at {:.1} Hz", output.rate_hz());
    }
    match read_vn100_samples(&mut imu, args.samples) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => fail(TOOL, &message, EXIT_NO_DEVICE),
    }
}

fn read_vn100_samples<S: ByteStream>(imu: &mut Vn100<S, MonotonicClock>, samples: usize) -> Result<(), String> {
    let started = Instant::now();
    let mut printed = 0;
    let mut last_stamp = None;
    while printed < samples {
        if started.elapsed() > FIRST_SAMPLE_WAIT + RATE_WINDOW {
            return Err(format!(
                "the VN-100 identified itself but sent {printed} of {samples} samples within {:?}: check \
                 the baud rate against the output's bandwidth, and `$VNERR` codes",
                FIRST_SAMPLE_WAIT + RATE_WINDOW
            ));
        }
        imu.poll().map_err(|e| format!("reading samples: {e}"))?;
        if let Some(sample) = imu.latest()
            && last_stamp != Some(sample.timestamp)
        {
            last_stamp = Some(sample.timestamp);
            let ypr = sample.value.ypr;
            println!(
                "sample {:>2}        yaw {:>9.3} deg  pitch {:>8.3} deg  roll {:>9.3} deg",
                printed + 1,
                ypr.yaw_deg,
                ypr.pitch_deg,
                ypr.roll_deg
            );
            printed += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let window_start = Instant::now();
    let mut count = 0usize;
    while window_start.elapsed() < RATE_WINDOW {
        count += imu.poll().map_err(|e| format!("reading samples: {e}"))?;
        std::thread::sleep(Duration::from_millis(1));
    }
    let rate = count as f64 / window_start.elapsed().as_secs_f64();
    println!("sample rate      {rate:.1} Hz measured over {} ms ({count} samples)", RATE_WINDOW.as_millis());
    let stats = imu.stats();
    println!("checksum errors  {}", stats.checksum_errors);
    if let Some(error) = imu.last_device_error() {
        println!("device error     {error}");
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// AK drives

/// Asks each id for its state through an SLCAN adapter, and prints the ids that answered.
///
/// Why "exit motor mode" and nothing else: the MIT protocol has no status request, and the
/// drive's firmware (Ben Katz's Mini Cheetah controller, which CubeMars' MIT mode is) answers
/// every frame on its id with its state, the special frames included. "Exit motor mode" is the
/// one frame that cannot make the motor produce torque: it turns the bridge off (rest mode),
/// whatever state the drive was in. Entering motor mode to send a zero-torque command (kp = kd
/// = 0, tau = 0) would also produce no torque by the law, but it energizes the bridge and
/// relies on the drive's ranges matching `--model`; "set zero" would rewrite the encoder
/// offset. A probed drive is thus left at rest, as after power-up.
pub fn probe_ak(args: &AkArgs) -> ExitCode {
    if let Some(interface) = &args.socketcan {
        return probe_ak_socketcan(args, interface);
    }
    let Some(port) = &args.slcan else {
        return fail(TOOL, "give --slcan PORT", EXIT_NO_DEVICE);
    };
    let Some(limits) = MitLimits::of(args.model, args.firmware) else {
        let message = format!("no published MIT ranges for {:?} under {:?} firmware", args.model, args.firmware);
        return fail(TOOL, &message, EXIT_NO_DEVICE);
    };
    let no_adapter = |detail: &str| {
        let message = format!(
            "no SLCAN adapter answered on {port} ({detail}); check the port (`exo hw probe ports`) and \
             that it is an SLCAN (Lawicel) adapter: candleLight firmware is gs_usb, a SocketCAN device"
        );
        fail(TOOL, &message, EXIT_NO_DEVICE)
    };
    let serial = match SerialPort::open(port, args.serial_baud) {
        Ok(serial) => serial,
        Err(e) => return no_adapter(&e.to_string()),
    };
    let settings = SlcanSettings::new(args.bitrate).named(port.as_str());
    let mut bus = match SlcanBus::open_with(serial, settings) {
        Ok(bus) => bus,
        Err(e) => return no_adapter(&e.to_string()),
    };
    let rate = bitrate_label(args.bitrate);
    println!("SLCAN adapter on {port}, CAN at {rate}; asking ids {} (exit motor mode: nothing moves)", args.ids);
    let timeout = Duration::from_millis(args.timeout_ms);
    let result = ask_drives(&mut bus, &args.ids.0, &limits, timeout);
    let (_, closed) = bus.close();
    if let Err(e) = closed {
        eprintln!("exo {TOOL}: closing the adapter's channel: {e}");
    }
    let replies = match result {
        Ok(replies) => replies,
        Err(message) => return fail(TOOL, &format!("the CAN bus through {port} at {rate}: {message}"), EXIT_NO_DEVICE),
    };
    for reply in replies.values() {
        print_ak_reply(reply, args.temperature_offset);
    }
    if replies.is_empty() {
        let message = format!(
            "no AK drive answered on ids {} through {port} at {rate} (waited {} ms each); check the \
             drive's power and CAN id, CAN-H/CAN-L wiring, 120 ohm termination at both ends, and --bitrate",
            args.ids, args.timeout_ms
        );
        return fail(TOOL, &message, EXIT_NO_DEVICE);
    }
    let silent: Vec<String> =
        args.ids.0.iter().filter(|id| !replies.contains_key(id)).map(|id| id.to_string()).collect();
    if !silent.is_empty() {
        println!("no reply from ids {}", silent.join(", "));
    }
    ExitCode::SUCCESS
}

/// The SocketCAN variant of [`probe_ak`] (builds with the `socketcan` feature).
#[cfg(feature = "socketcan")]
fn probe_ak_socketcan(args: &AkArgs, interface: &str) -> ExitCode {
    let Some(limits) = MitLimits::of(args.model, args.firmware) else {
        let message = format!("no published MIT ranges for {:?} under {:?} firmware", args.model, args.firmware);
        return fail(TOOL, &message, EXIT_NO_DEVICE);
    };
    let mut bus = match exo_drivers::can::socketcan::SocketCanBus::open(interface) {
        Ok(bus) => bus,
        Err(e) => {
            let message = format!(
                "cannot open the SocketCAN interface {interface}: {e}; is it up (`ip link set {interface} up type can bitrate ...`)?"
            );
            return fail(TOOL, &message, EXIT_NO_DEVICE);
        }
    };
    println!("SocketCAN {interface}; asking ids {} (exit motor mode: nothing moves)", args.ids);
    let replies = match ask_drives(&mut bus, &args.ids.0, &limits, Duration::from_millis(args.timeout_ms)) {
        Ok(replies) => replies,
        Err(message) => return fail(TOOL, &format!("the CAN bus {interface}: {message}"), EXIT_NO_DEVICE),
    };
    for reply in replies.values() {
        print_ak_reply(reply, args.temperature_offset);
    }
    if replies.is_empty() {
        let message =
            format!("no AK drive answered on ids {} on {interface} (waited {} ms each)", args.ids, args.timeout_ms);
        return fail(TOOL, &message, EXIT_NO_DEVICE);
    }
    ExitCode::SUCCESS
}

/// Without the `socketcan` feature: say so.
#[cfg(not(feature = "socketcan"))]
fn probe_ak_socketcan(_args: &AkArgs, interface: &str) -> ExitCode {
    let message = format!(
        "SocketCAN ({interface}) is not built into this exo: build it with `--features socketcan` \
         (exo-drivers' SocketCAN backend); or use --slcan PORT with an SLCAN adapter"
    );
    fail(TOOL, &message, EXIT_NO_DEVICE)
}

/// Asks each id in turn for its state ([`ak::ask_state`]: one "exit motor mode" frame) and
/// collects the replies by id.
fn ask_drives(
    bus: &mut impl CanBus,
    ids: &[u8],
    limits: &MitLimits,
    timeout: Duration,
) -> Result<BTreeMap<u8, MitReply>, String> {
    let mut replies = BTreeMap::new();
    for &id in ids {
        match ak::ask_state(bus, id, limits, timeout) {
            Ok(Some(reply)) => {
                replies.insert(id, reply);
            }
            Ok(None) => {}
            Err(e) => return Err(format!("asking id {id}: {}", describe_can_error(e))),
        }
    }
    Ok(replies)
}

fn describe_can_error(e: CanError) -> String {
    match e {
        CanError::BusOff => {
            "the adapter reports bus-off: check the bit rate, the wiring and the termination".to_owned()
        }
        CanError::Disconnected => "the adapter is gone (unplugged?)".to_owned(),
        other => other.to_string(),
    }
}

fn print_ak_reply(reply: &MitReply, temperature_offset: f64) {
    let temperature = match reply.temperature_raw {
        Some(raw) => format!("{:.0} degC (raw {raw})", f64::from(raw) + temperature_offset),
        None => "not reported".to_owned(),
    };
    let error = match reply.error {
        Some(code) => format!("{code} ({:?})", AkErrorCode::from_code(code)),
        None => "not reported".to_owned(),
    };
    println!(
        "id {:>3}: position {:>8.4} rad  velocity {:>8.3} rad/s  torque {:>7.3} N m  temperature {temperature}  error {error}",
        reply.motor_id, reply.position, reply.velocity, reply.torque
    );
}

fn bitrate_label(bitrate: Bitrate) -> String {
    let bps = bitrate.bits_per_second();
    if bps >= 1_000_000 { format!("{} Mbit/s", bps / 1_000_000) } else { format!("{} kbit/s", bps / 1000) }
}

fn parse_bitrate(text: &str) -> Result<Bitrate, String> {
    let lower = text.trim().to_ascii_lowercase();
    let bps = if let Some(k) = lower.strip_suffix('k') {
        k.parse::<u32>().ok().map(|k| k * 1000)
    } else if let Some(m) = lower.strip_suffix('m') {
        m.parse::<u32>().ok().map(|m| m * 1_000_000)
    } else {
        lower.parse::<u32>().ok()
    };
    bps.and_then(Bitrate::from_bits_per_second)
        .ok_or_else(|| format!("'{text}' is not an SLCAN bit rate (10k 20k 50k 100k 125k 250k 500k 800k 1M)"))
}

fn parse_ids(text: &str) -> Result<MotorIds, String> {
    let id = |s: &str| match s.trim().parse::<u8>() {
        Ok(id @ 1..=254) => Ok(id),
        _ => Err(format!("'{s}' is not a drive id (1 to 254)")),
    };
    let mut ids = Vec::new();
    for part in text.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (id(a)?, id(b)?);
                if a > b {
                    return Err(format!("'{part}': the range is backwards"));
                }
                ids.extend(a..=b);
            }
            None => ids.push(id(part)?),
        }
    }
    ids.sort_unstable();
    ids.dedup();
    Ok(MotorIds(ids))
}

impl std::fmt::Display for MotorIds {
    /// As ranges: `1-8`, `1, 4-6`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        let mut i = 0;
        while i < self.0.len() {
            let start = self.0[i];
            let mut end = start;
            while i + 1 < self.0.len() && self.0[i + 1] == end + 1 {
                i += 1;
                end = self.0[i];
            }
            parts.push(if start == end { start.to_string() } else { format!("{start}-{end}") });
            i += 1;
        }
        f.write_str(&parts.join(", "))
    }
}

fn parse_model(text: &str) -> Result<AkModel, String> {
    match text.trim().to_ascii_lowercase().replace('_', "-").as_str() {
        "ak80-9" => Ok(AkModel::Ak80_9),
        "ak70-10" => Ok(AkModel::Ak70_10),
        "ak60-6" => Ok(AkModel::Ak60_6),
        "ak10-9" => Ok(AkModel::Ak10_9),
        "ak80-6" => Ok(AkModel::Ak80_6),
        "ak80-64" => Ok(AkModel::Ak80_64),
        _ => Err(format!("'{text}' is not a known model (ak80-9 ak70-10 ak60-6 ak10-9 ak80-6 ak80-64)")),
    }
}

fn parse_firmware(text: &str) -> Result<AkFirmware, String> {
    match text.trim().to_ascii_lowercase().as_str() {
        "cubemars" => Ok(AkFirmware::CubeMars),
        "tmotor-v1.1" => Ok(AkFirmware::TMotorV1_1),
        "tmotor-v2" => Ok(AkFirmware::TMotorV2),
        _ => Err(format!("'{text}' is not a known firmware (cubemars tmotor-v1.1 tmotor-v2)")),
    }
}

// ---------------------------------------------------------------------------------------------
// Net F/T

fn probe_netft(args: &NetFtArgs) -> ExitCode {
    let sensor = match resolve_netft(&args.addr) {
        Ok(sensor) => sensor,
        Err(message) => return fail(TOOL, &message, EXIT_NO_DEVICE),
    };
    let mut config = NetFtConfig::new(sensor);
    config.scale.counts_per_force = args.counts_per_force;
    config.scale.counts_per_torque = args.counts_per_torque;
    if sensor.ip().is_loopback() {
        config.local = SocketAddr::from(([127, 0, 0, 1], 0));
    }
    let timeout = Duration::from_millis(args.timeout_ms);
    let no_answer = |detail: &str| {
        let message = format!(
            "no Net F/T answered at {sensor} within {} ms ({detail}); check the address (ATI's factory \
             default is 192.168.1.1), that this machine has an address on the sensor's subnet, that RDT is \
             enabled on the sensor's web page, and that no firewall drops UDP port {}",
            args.timeout_ms,
            sensor.port()
        );
        fail(TOOL, &message, EXIT_NO_DEVICE)
    };
    let mut netft = match NetFt::connect(config, MonotonicClock::new()) {
        Ok(netft) => netft,
        Err(e @ NetFtError::InvalidSetting { .. }) => return fail(TOOL, &e.to_string(), EXIT_NO_DEVICE),
        Err(e) => return no_answer(&e.to_string()),
    };
    let started = Instant::now();
    let record = loop {
        match netft.poll() {
            Ok(_) => {}
            Err(NetFtError::Io { kind: std::io::ErrorKind::ConnectionRefused }) => {
                return no_answer("the port is closed: ICMP port unreachable");
            }
            Err(e) => return no_answer(&e.to_string()),
        }
        if let Some(record) = netft.latest_record() {
            break record.value;
        }
        if started.elapsed() > timeout {
            return no_answer("RDT start request sent, no record came back");
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let stopped = netft.stop();
    let w = netft.config().scale.wrench(&record);
    println!("Net F/T at {sensor}");
    println!(
        "counts per force {}, per torque {} (from the sensor's calibration page)",
        args.counts_per_force, args.counts_per_torque
    );
    println!("force            Fx {:>10.4} N    Fy {:>10.4} N    Fz {:>10.4} N", w[0], w[1], w[2]);
    println!("torque           Tx {:>10.5} N m  Ty {:>10.5} N m  Tz {:>10.5} N m", w[3], w[4], w[5]);
    let status = RdtStatus(record.status);
    let severity = status.summary();
    println!("status           {:#010x} ({severity})", record.status);
    println!("sequence         rdt {}, ft {}", record.rdt_sequence, record.ft_sequence);
    if let Err(e) = stopped {
        eprintln!("exo {TOOL}: stopping the stream: {e}");
    }
    ExitCode::SUCCESS
}

/// `ADDR[:PORT]` as a socket address, the RDT port when none is given.
fn resolve_netft(text: &str) -> Result<SocketAddr, String> {
    if let Ok(addr) = text.parse::<SocketAddr>() {
        return Ok(addr);
    }
    if let Ok(ip) = text.trim_matches(['[', ']']).parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, RDT_PORT));
    }
    let with_port = if text.contains(':') { text.to_owned() } else { format!("{text}:{RDT_PORT}") };
    with_port
        .to_socket_addrs()
        .map_err(|e| format!("cannot resolve the Net F/T address '{text}': {e}"))?
        .next()
        .ok_or_else(|| format!("the Net F/T address '{text}' resolves to nothing"))
}
