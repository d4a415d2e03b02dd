//! `exo`: the host command line of the exo stack.
//!
//! - `exo demo` (the README's main job, until the simulated device lands): the knee-torque
//!   pipeline of eqs 3-6 over a quasi-static squat on the embedded template leg, with and without
//!   15 % torque compensation, as a readable table.
//! - `exo model info URDF`: what a URDF compiles to.
//! - `exo model scale --template T.urdf --height H --mass M -o S.urdf`: a subject's leg model
//!   from the template, segment lengths, masses and centres of mass after de Leva (1996).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use exo_core::kinematics::{KinematicsData, Wrench};
use exo_core::model::LegModel;
use exo_core::pipeline::{KneeTorquePipeline, PipelineConfig, PipelineInput};
use exo_core::scaling::{SubjectBody, scale_urdf};
use nalgebra::{Rotation3, Vector3};

/// The template lower-limb URDF (1.75 m, 75 kg), embedded so `exo demo` runs anywhere.
const TEMPLATE_URDF: &str = include_str!("../tests/fixtures/lower_limb.urdf");
/// Body mass of the template subject, kg.
const TEMPLATE_MASS: f64 = 75.0;
const GRAVITY: f64 = 9.80665;
/// Where the centre of pressure sits in the demo's squat, m ahead of the ankle.
const COP_AHEAD_OF_ANKLE: f64 = 0.05;

#[derive(Parser)]
#[command(name = "exo", version, about = "Host tools of the exo fatigue-aware knee exoskeleton stack")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Knee torque (eqs 3-6) over a quasi-static squat on the template leg, or on --urdf.
    Demo {
        /// A leg URDF instead of the embedded template.
        #[arg(long)]
        urdf: Option<PathBuf>,
        /// Body mass of the subject, kg (half of it stands on the instrumented leg).
        #[arg(long, default_value_t = TEMPLATE_MASS)]
        mass: f64,
        /// Fraction of the knee moment the device compensates (the paper compares 15 %).
        #[arg(long, default_value_t = 0.15)]
        assistance: f64,
    },
    /// Leg models.
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Live state of a running controller over iceoryx2, refreshed in the terminal. Exit code
    /// 0, or 2 when no controller publishes within --timeout.
    Monitor {
        #[command(flatten)]
        target: IpcTarget,
        /// Print one sample and exit.
        #[arg(long)]
        once: bool,
        /// Seconds to wait for a controller, and the longest gap between samples while live.
        #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
        timeout: f64,
        /// Refreshes of the view per second.
        #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
        rate: f64,
    },
    /// Send a command to a running controller and print its reply. Exit code 0 accepted,
    /// 1 refused, 2 not delivered (no controller, no reply within --timeout, bad arguments).
    Cmd {
        #[command(flatten)]
        target: IpcTarget,
        /// Seconds to wait for the controller and its reply.
        #[arg(long, global = true, default_value_t = 2.0, allow_negative_numbers = true)]
        timeout: f64,
        #[command(subcommand)]
        command: CmdCommand,
    },
    /// The simulated subject and Exo-Muscle (exo-hal's sim backend).
    Sim {
        #[command(subcommand)]
        command: SimCommand,
    },
    /// MCAP session logs: summary, validation, crash recovery, CSV export.
    Log {
        #[command(subcommand)]
        command: LogCommand,
    },
}

#[derive(Subcommand)]
enum LogCommand {
    /// Channels, message counts, duration, schema names, dropped records and metadata of a log.
    Info {
        /// The MCAP file.
        file: PathBuf,
    },
    /// Validate a log (magic, CRCs, summary, indexes, JSON); exits non-zero on a bad file.
    Check {
        /// The MCAP file.
        file: PathBuf,
    },
    /// Rebuild a valid log (summary, footer) from one cut off mid-write, keeping every complete
    /// chunk.
    Recover {
        /// The damaged MCAP file.
        file: PathBuf,
        /// Output file [default: FILE with the extension .recovered.mcap].
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// One CSV file per channel, JSON flattened into columns (arrays as indexed columns).
    ExportCsv {
        /// The MCAP file.
        file: PathBuf,
        /// Output directory [default: FILE without extension, plus _csv].
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Only this channel (/exo/knee, exo/knee or knee); repeatable.
        #[arg(long)]
        channel: Vec<String>,
    },
    /// Write a synthetic session log (for the log tools' tests).
    #[command(hide = true)]
    WriteDemo {
        /// Output MCAP file.
        #[arg(long)]
        out: PathBuf,
        /// Length of the session, s.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Push one tick every 10 ms instead of as fast as possible.
        #[arg(long)]
        realtime: bool,
        /// Print `pushed TICK TIME_NS` after every tick.
        #[arg(long)]
        progress: bool,
    },
}

#[derive(Subcommand)]
enum SimCommand {
    /// Record the training motions M1-M4 without the device (Sec. III-A) in the format of
    /// docs/recording-format.md, for `exo-train`.
    Record {
        /// Subject: s1, s2, s3 (the paper's) or HEIGHTxMASS such as 1.80x80 (m, kg).
        #[arg(long)]
        subject: String,
        /// Output folder (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Seed of the run (motion variation and sensor noise).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Also write the simulator's hidden truth (<id>_truth.csv) beside the recording.
        #[arg(long)]
        truth: bool,
    },
    /// Run one motion with the device worn and an assistance law; print a summary per phase.
    Run {
        /// Motion: static-squat, periodic-squat, stair-stepping, m1..m4, stand.
        #[arg(long, default_value = "static-squat")]
        motion: String,
        /// Subject: s1, s2, s3 or HEIGHTxMASS.
        #[arg(long, default_value = "s1")]
        subject: String,
        /// Seed of the run.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Fraction of the knee torque to compensate (eq 30 with a constant p); 0 is the
        /// pretension only.
        #[arg(long, default_value_t = 0.15)]
        fraction: f64,
        /// Stop after this many simulated seconds.
        #[arg(long, default_value_t = 300.0)]
        duration: f64,
        /// Static squat: stand up when the true fatigue index reaches this (the paper: 0.8).
        #[arg(long, default_value_t = 0.8)]
        until_fatigue: f64,
    },
}

#[derive(Subcommand)]
enum ModelCommand {
    /// Show what a URDF compiles to: joints, bodies, frames.
    Info {
        /// The URDF file.
        urdf: PathBuf,
    },
    /// Scale the template leg to a subject's height and mass (de Leva 1996), as the paper does
    /// for each user.
    Scale {
        /// Template URDF (a 1.75 m, 75 kg subject); the embedded template if omitted.
        #[arg(long)]
        template: Option<PathBuf>,
        /// Subject height, m.
        #[arg(long)]
        height: f64,
        /// Subject body mass, kg.
        #[arg(long)]
        mass: f64,
        /// Output URDF file.
        #[arg(short, long)]
        output: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo { urdf, mass, assistance } => demo(urdf, mass, assistance),
        Command::Monitor { target, once, timeout, rate } => return monitor(&target, once, timeout, rate),
        Command::Cmd { target, timeout, command } => return send_command(&target, timeout, &command),
        Command::Model { command: ModelCommand::Info { urdf } } => model_info(&urdf),
        Command::Model { command: ModelCommand::Scale { template, height, mass, output } } => {
            model_scale(template.as_ref(), height, mass, &output)
        }
        Command::Sim { command: SimCommand::Record { subject, out, seed, truth } } => {
            sim_record(&subject, &out, seed, truth)
        }
        Command::Sim { command: SimCommand::Run { motion, subject, seed, fraction, duration, until_fatigue } } => {
            sim_run(&motion, &subject, seed, fraction, duration, until_fatigue)
        }
        Command::Log { command } => log_command(command),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("exo: {message}");
            ExitCode::FAILURE
        }
    }
}

fn load(urdf: Option<&PathBuf>) -> Result<LegModel, String> {
    match urdf {
        Some(path) => LegModel::from_urdf_file(path).map_err(|e| e.to_string()),
        None => LegModel::from_urdf_str(TEMPLATE_URDF).map_err(|e| format!("embedded template: {e}")),
    }
}

fn model_info(urdf: &PathBuf) -> Result<(), String> {
    let model = load(Some(urdf))?;
    println!("model '{}': base link '{}', {} moving joints", model.name(), model.base_link(), model.nq());
    println!("{:<18} {:<11} {:<14} {:>9}  {:<22}", "joint", "type", "parent", "mass kg", "carries link");
    for j in model.joints() {
        let parent = j.parent.map_or(model.base_link(), |p| model.joints()[p].name.as_str());
        println!("{:<18} {:<11} {:<14} {:>9.4}  {:<22}", j.name, format!("{:?}", j.kind).to_lowercase(), parent, j.body.mass, j.link);
    }
    let frames: Vec<&str> = model.frames().iter().map(|f| f.name.as_str()).collect();
    println!("frames: {}", frames.join(", "));
    println!("moving mass {:.4} kg, base mass {:.4} kg", model.moving_mass(), model.base_mass());
    Ok(())
}

fn model_scale(template: Option<&PathBuf>, height: f64, mass: f64, output: &PathBuf) -> Result<(), String> {
    let text = match template {
        Some(path) => std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?,
        None => TEMPLATE_URDF.to_owned(),
    };
    let scaled = scale_urdf(&text, &SubjectBody::new(height, mass)).map_err(|e| e.to_string())?;
    // Check what we write compiles, so a bad output never reaches a device.
    let model = LegModel::from_urdf_str(&scaled).map_err(|e| format!("scaled model does not compile: {e}"))?;
    std::fs::write(output, &scaled).map_err(|e| format!("cannot write {}: {e}", output.display()))?;
    println!(
        "wrote {} for {height} m, {mass} kg: {} joints, moving mass {:.3} kg",
        output.display(),
        model.nq(),
        model.moving_mass()
    );
    Ok(())
}

/// A quasi-static squat pose: shank leaning forward by `shank_tilt`, knee flexed by `flexion`,
/// foot flat. Returns q and gravity in the thigh frame. World: x forward, y left, z up.
fn squat_pose(pipeline: &KneeTorquePipeline, flexion: f64, shank_tilt: f64) -> Result<([f64; 5], Vector3<f64>), String> {
    let model = pipeline.model();
    let mut q = [0.0; 5];
    if model.nq() != 5 {
        return Err(format!("the demo expects the 5-joint leg of eq 1, this model has {}", model.nq()));
    }
    q[pipeline.knee_index()] = pipeline.knee_coordinate(flexion);
    // A rotation about +y swings a segment's lower end backwards: the calf leans forward by
    // shank_tilt, the thigh is the calf turned back by the knee flexion, the foot stays flat.
    let ankle = model.joint_index("ankle_flexion").map_err(|e| e.to_string())?;
    q[ankle] = -shank_tilt * model.joints()[ankle].axis.y.signum();
    let gravity_base = thigh_orientation(flexion, shank_tilt).inverse() * Vector3::new(0.0, 0.0, -GRAVITY);
    Ok((q, gravity_base))
}

/// The thigh's orientation in the world: the calf's, turned back by the knee flexion.
fn thigh_orientation(flexion: f64, shank_tilt: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), shank_tilt - flexion)
}

fn demo(urdf: Option<PathBuf>, mass: f64, assistance: f64) -> Result<(), String> {
    if !(mass.is_finite() && (20.0..=250.0).contains(&mass)) {
        return Err(format!("--mass must be within 20..250 kg, got {mass}"));
    }
    if !(assistance.is_finite() && (0.0..=1.0).contains(&assistance)) {
        return Err(format!("--assistance must be within 0..1, got {assistance}"));
    }
    let model = load(urdf.as_ref())?;
    let mut pipeline = KneeTorquePipeline::new(model.clone(), &PipelineConfig::default()).map_err(|e| e.to_string())?;
    let front = model.frame_id("ft_front").map_err(|e| e.to_string())?;
    let rear = model.frame_id("ft_rear").map_err(|e| e.to_string())?;
    let mut data = KinematicsData::new(&model);
    let weight = mass * GRAVITY / 2.0;

    println!("exo demo: knee torque pipeline (eqs 3-6) on '{}' ({} joints: {})", model.name(), model.nq(),
        model.joint_names().collect::<Vec<_>>().join(", "));
    println!("quasi-static squat, {mass:.0} kg subject, {weight:.0} N on the instrumented shoe under the body's centre of mass;");
    println!("device force F = p tau_kf / L_a for p = {:.0} % (eq 30), tau_hat = tau_kf - F L_a (eqs 4, 6)\n", assistance * 100.0);
    println!("{:>8} {:>8} {:>9} {:>9} {:>10} {:>8} {:>8} {:>9}", "flex deg", "tilt deg", "F_rear N", "F_front N", "tau_kf Nm", "L_a mm", "F N", "tau_hat");
    for step in 0..=10 {
        let flexion = (step as f64 * 10.0).to_radians();
        // The shank leans forward about a third of the knee flexion in a natural squat.
        let shank_tilt = flexion * 0.35;
        let (q, gravity_base) = squat_pose(&pipeline, flexion, shank_tilt)?;
        model.forward_kinematics(&mut data, &q).map_err(|e| e.to_string())?;
        let (pf, pr) = (model.frame_placement(&data, front), model.frame_placement(&data, rear));
        // Ground reaction straight up (against gravity) under the body's centre of mass, which a
        // balanced squat keeps about 5 cm ahead of the ankle (the heel sensor lies below the
        // ankle): split between the two sensors by the lever rule.
        let up = -gravity_base.normalize();
        let forward = thigh_orientation(flexion, shank_tilt).inverse() * Vector3::x();
        let span = (pf.translation.vector - pr.translation.vector).dot(&forward);
        let share_front = (COP_AHEAD_OF_ANKLE / span).clamp(0.0, 1.0);
        let forces = [(pr, weight * (1.0 - share_front)), (pf, weight * share_front)];
        let wrench = |(placement, f): (nalgebra::Isometry3<f64>, f64)| {
            let mut w = Wrench::zeros();
            w.fixed_rows_mut::<3>(0).copy_from(&(placement.rotation.inverse() * up * f));
            w
        };
        let (w_rear, w_front) = (wrench(forces[0]), wrench(forces[1]));
        let unassisted = PipelineInput { q: &q, gravity_base, wrench_front: w_front, wrench_rear: w_rear, cable_force: 0.0 };
        let s = pipeline.evaluate(&unassisted).map_err(|e| e.to_string())?;
        let force = (assistance * s.tau_kf / s.moment_arm).max(0.0);
        let assisted = pipeline.evaluate(&PipelineInput { cable_force: force, ..unassisted }).map_err(|e| e.to_string())?;
        println!(
            "{:>8.0} {:>8.1} {:>9.1} {:>9.1} {:>10.2} {:>8.2} {:>8.1} {:>9.2}",
            flexion.to_degrees(), shank_tilt.to_degrees(), forces[0].1, forces[1].1, s.tau_kf, s.moment_arm * 1e3, force, assisted.tau_hat
        );
    }
    println!("\nnext: `exo model info tests/fixtures/lower_limb.urdf`; Python: `import exo; exo.LegModel.from_urdf(...)`");
    Ok(())
}

/// `--subject`: a preset (s1, s2, s3) or `HEIGHTxMASS` with a physiology drawn from `seed`.
fn sim_subject(text: &str, seed: u64) -> Result<exo_hal::sim::SubjectSpec, String> {
    use exo_hal::sim::{Preset, SubjectSpec};
    if let Some(preset) = Preset::parse(text) {
        return Ok(SubjectSpec::preset(preset));
    }
    let parsed = text.split_once(['x', 'X']).and_then(|(h, m)| Some((h.trim().parse::<f64>().ok()?, m.trim().parse::<f64>().ok()?)));
    match parsed {
        Some((height, mass)) => {
            let spec = SubjectSpec::custom("custom", SubjectBody::new(height, mass), seed);
            spec.validate().map_err(|e| format!("--subject {text}: {e}"))?;
            Ok(spec)
        }
        None => Err(format!("--subject must be s1, s2, s3 or HEIGHTxMASS such as 1.80x80, got '{text}'")),
    }
}

fn sim_record(subject: &str, out: &std::path::Path, seed: u64, truth: bool) -> Result<(), String> {
    use exo_hal::sim::record::{RecordOptions, record};
    let spec = sim_subject(subject, seed)?;
    let options = RecordOptions { seed, truth, ..RecordOptions::default() };
    let started = std::time::Instant::now();
    let summary = record(&spec, TEMPLATE_URDF, out, &options).map_err(|e| e.to_string())?;
    println!(
        "recorded subject {} ({} m, {} kg), seed {seed}, device not worn, into {}:",
        spec.id,
        spec.body.height_m,
        spec.body.mass_kg,
        out.display()
    );
    for (id, seconds, knee, emg) in &summary.motions {
        println!("  {id}: {seconds:.1} s, {knee} knee samples (200 Hz), {emg} EMG samples (1000 Hz)");
    }
    println!(
        "{:.1} MB in {:.2} s; fit a model with `exo-train {} --out MODEL`",
        summary.bytes as f64 / 1e6,
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

fn sim_run(motion: &str, subject: &str, seed: u64, fraction: f64, duration: f64, until_fatigue: f64) -> Result<(), String> {
    use exo_hal::sim::session::{Session, SessionSettings, constant_fraction};
    use exo_hal::sim::{MotionKind, SimConfig, Simulator};
    let kind = MotionKind::parse(motion).ok_or_else(|| {
        format!("--motion must be static-squat, periodic-squat, stair-stepping, m1, m2, m3, m4 or stand, got '{motion}'")
    })?;
    if !(fraction.is_finite() && (0.0..=1.0).contains(&fraction)) {
        return Err(format!("--fraction must be within 0..1, got {fraction}"));
    }
    if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
        return Err(format!("--duration must be within (0, 3600] s, got {duration}"));
    }
    if !(until_fatigue.is_finite() && until_fatigue > 0.0 && until_fatigue < 1.0) {
        return Err(format!("--until-fatigue must be within (0, 1), got {until_fatigue}"));
    }
    let spec = sim_subject(subject, seed)?;
    let mut config = SimConfig::new(spec, TEMPLATE_URDF, kind);
    config.seed = seed;
    config.device_worn = true;
    let sim = Simulator::new(config).map_err(|e| e.to_string())?;
    let mut session = Session::new(sim, SessionSettings::default()).map_err(|e| e.to_string())?;
    let mut law = constant_fraction(fraction, 5.0, 180.0, 10.0);
    println!(
        "exo sim run: {} for subject {}, constant assistance {:.0} % (F = p tau_kf / L_a, 5..180 N, 10 N per 10 ms), seed {seed}",
        kind.description(),
        session.sim().config().subject.id,
        fraction * 100.0
    );
    println!("{:>7} {:>8} {:>9} {:>8} {:>8} {:>7} {:>7} {:>7}", "t s", "flex deg", "tau_kf Nm", "F_ref N", "F N", "M true", "V true", "P W");
    let started = std::time::Instant::now();
    let (mut fatigue_time, mut last_print, mut last_energy) = (None, 0.0, 0.0);
    while session.sim().truth().time < duration && !(session.sim().finished() && session.sim().truth().time > 1.0) {
        let t = *session.step(&mut law).map_err(|e| e.to_string())?;
        if fatigue_time.is_none() && t.fatigue >= until_fatigue {
            fatigue_time = Some(t.time);
            if session.sim().plan().is_held() {
                session.sim_mut().request_stop();
            }
        }
        if t.time - last_print >= 5.0 - 1e-9 {
            let power = (t.actuator.supply_energy - last_energy) / (t.time - last_print);
            println!(
                "{:>7.1} {:>8.1} {:>9.2} {:>8.1} {:>8.1} {:>7.3} {:>7.3} {:>7.2}",
                t.time,
                t.posture.knee_flexion.to_degrees(),
                t.knee.tau_kf,
                session.f_ref(),
                t.actuator.tension,
                t.activation,
                t.fatigue,
                power
            );
            last_print = t.time;
            last_energy = t.actuator.supply_energy;
        }
    }
    let t = session.sim().truth();
    match fatigue_time {
        Some(at) => println!("fatigue index V reached {until_fatigue} after {at:.2} s"),
        None => println!("fatigue index V stayed below {until_fatigue} (V = {:.3} at {:.1} s)", t.fatigue, t.time),
    }
    println!(
        "supply energy {:.1} J ({:.2} W mean); sensor faults {}, force-loop faults {}; {:.1} simulated s in {:.3} s",
        t.actuator.supply_energy,
        t.actuator.supply_energy / t.time,
        session.sensor_errors(),
        session.actuator_errors(),
        t.time,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn log_command(command: LogCommand) -> Result<(), String> {
    use exo_runtime::log;
    match command {
        LogCommand::Info { file } => {
            print!("{}", log::info(&file).map_err(|e| e.to_string())?);
        }
        LogCommand::Check { file } => {
            println!("{}", log::check(&file).map_err(|e| e.to_string())?);
        }
        LogCommand::Recover { file, output } => {
            let output = output.unwrap_or_else(|| log::default_recovered_path(&file));
            println!("{}", log::recover(&file, &output).map_err(|e| e.to_string())?);
        }
        LogCommand::ExportCsv { file, output, channel } => {
            print!("{}", log::export_csv(&file, output.as_deref(), &channel).map_err(|e| e.to_string())?);
        }
        LogCommand::WriteDemo { out, seconds, realtime, progress } => {
            let summary = log::demo::write_demo(&out, seconds, realtime, |r| {
                if progress {
                    println!("pushed {} {}", r.tick, r.time_ns);
                }
            })
            .map_err(|e| e.to_string())?;
            println!(
                "wrote {}: {} ticks, {} events, {} messages, {} chunks, {} dropped",
                out.display(),
                summary.ticks_written,
                summary.events_written,
                summary.messages,
                summary.chunks,
                summary.dropped_records
            );
        }
    }
    Ok(())
}

/// Which device's services `exo monitor` and `exo cmd` talk to: `<prefix>/<device>/state|cmd`.
#[derive(clap::Args)]
struct IpcTarget {
    /// Device name of the controller (its config's IPC device).
    #[arg(long, global = true, default_value = exo_runtime::ipc::DEFAULT_DEVICE)]
    device: String,
    /// Service name prefix of the controller (its config's IPC prefix).
    #[arg(long, global = true, default_value = exo_runtime::ipc::DEFAULT_PREFIX)]
    prefix: String,
}

#[derive(Subcommand)]
enum CmdCommand {
    /// Emergency stop: ramp to pretension, disable the motor; stays stopped until a reset.
    Estop,
    /// Leave the fault or stopped state.
    Reset,
    /// Set the MFAC suppression factor w_r (eq 29), within [0, 1] and the device's bounds.
    SetWr {
        /// The new w_r.
        #[arg(allow_negative_numbers = true)]
        value: f64,
    },
    /// Switch the assistance law between ticks.
    SetLaw {
        #[command(subcommand)]
        law: LawArg,
    },
}

#[derive(Subcommand)]
enum LawArg {
    /// Pretension only.
    #[command(name = "none")]
    Pretension,
    /// A constant fraction of the knee torque, within [0, p_max].
    Constant {
        /// The assistance level p.
        #[arg(allow_negative_numbers = true)]
        fraction: f64,
    },
    /// The muscle-fatigue-aware controller.
    Mfac,
}

/// Exit code of `exo cmd` for a refused command.
const EXIT_REFUSED: u8 = 1;
/// Exit code of `exo monitor` and `exo cmd` when nothing reached a controller.
const EXIT_NO_CONTROLLER: u8 = 2;

fn ipc_names(target: &IpcTarget) -> Result<exo_runtime::ipc::ServiceNames, String> {
    exo_runtime::ipc::ServiceNames::new(&target.prefix, &target.device).map_err(|e| e.to_string())
}

fn seconds(name: &str, value: f64) -> Result<std::time::Duration, String> {
    if value.is_finite() && value > 0.0 && value <= 3600.0 {
        Ok(std::time::Duration::from_secs_f64(value))
    } else {
        Err(format!("{name} must be within (0, 3600] s, got {value}"))
    }
}

fn fail(tool: &str, message: &str, code: u8) -> ExitCode {
    eprintln!("exo {tool}: {message}");
    ExitCode::from(code)
}

fn send_command(target: &IpcTarget, timeout: f64, command: &CmdCommand) -> ExitCode {
    use exo_runtime::ipc::{AssistanceLaw, CommandClient, CommandRequest, IpcError, IpcNode, Reply};
    exo_runtime::ipc::quiet_iceoryx2_logging();
    let setup = ipc_names(target).and_then(|names| Ok((names, seconds("--timeout", timeout)?)));
    let (names, timeout) = match setup {
        Ok(v) => v,
        Err(e) => return fail("cmd", &e, EXIT_NO_CONTROLLER),
    };
    let (request, what) = match command {
        CmdCommand::Estop => (CommandRequest::emergency_stop(), "emergency stop".to_owned()),
        CmdCommand::Reset => (CommandRequest::reset(), "reset".to_owned()),
        CmdCommand::SetWr { value } => (CommandRequest::set_suppression(*value), format!("set w_r = {value}")),
        CmdCommand::SetLaw { law } => match law {
            LawArg::Pretension => (CommandRequest::set_law(AssistanceLaw::None), "set law none".to_owned()),
            LawArg::Constant { fraction } => (
                CommandRequest::set_law(AssistanceLaw::Constant { fraction: *fraction }),
                format!("set law constant {fraction}"),
            ),
            LawArg::Mfac => (CommandRequest::set_law(AssistanceLaw::Mfac), "set law mfac".to_owned()),
        },
    };
    let start = std::time::Instant::now();
    let result = IpcNode::new("exo-cmd", names).and_then(|node| {
        let client = CommandClient::open_within(&node, timeout)?;
        client.send(request, timeout.saturating_sub(start.elapsed()).max(std::time::Duration::from_millis(100)))
    });
    match result {
        Ok(Reply::Accepted) => {
            println!("{what}: accepted");
            ExitCode::SUCCESS
        }
        Ok(Reply::Refused(refusal)) => {
            println!("{what}: refused: {refusal}");
            ExitCode::from(EXIT_REFUSED)
        }
        Err(e @ (IpcError::NoController { .. } | IpcError::NoReply { .. })) => {
            fail("cmd", &format!("{what} not delivered: {e} (is exo-controller running with this --device and --prefix?)"), EXIT_NO_CONTROLLER)
        }
        Err(e) => fail("cmd", &format!("{what} not delivered: {e}"), EXIT_NO_CONTROLLER),
    }
}

fn monitor(target: &IpcTarget, once: bool, timeout: f64, rate: f64) -> ExitCode {
    use exo_runtime::ipc::{IpcNode, StateSubscriber};
    use std::io::{IsTerminal, Write};
    use std::time::{Duration, Instant};
    exo_runtime::ipc::quiet_iceoryx2_logging();
    let setup = ipc_names(target).and_then(|names| {
        let period = if rate.is_finite() && (0.1..=100.0).contains(&rate) {
            Duration::from_secs_f64(1.0 / rate)
        } else {
            return Err(format!("--rate must be within [0.1, 100] Hz, got {rate}"));
        };
        Ok((names, seconds("--timeout", timeout)?, period))
    });
    let (names, timeout, period) = match setup {
        Ok(v) => v,
        Err(e) => return fail("monitor", &e, EXIT_NO_CONTROLLER),
    };
    let service = names.state();
    let not_publishing = |waited: Duration| {
        fail(
            "monitor",
            &format!(
                "no controller is publishing on {service} (waited {:.1} s; is exo-controller running with this --device and --prefix?)",
                waited.as_secs_f64()
            ),
            EXIT_NO_CONTROLLER,
        )
    };
    let start = Instant::now();
    let node = match IpcNode::new_interactive("exo-monitor", names) {
        Ok(n) => n,
        Err(e) => return fail("monitor", &e.to_string(), EXIT_NO_CONTROLLER),
    };
    let subscriber = match StateSubscriber::open_within(&node, timeout) {
        Ok(s) => s,
        Err(exo_runtime::ipc::IpcError::NoController { .. }) => return not_publishing(start.elapsed()),
        Err(e) => return fail("monitor", &e.to_string(), EXIT_NO_CONTROLLER),
    };
    let first = match subscriber.next_within(timeout.saturating_sub(start.elapsed())) {
        Ok(Some(s)) => s,
        Ok(None) => return not_publishing(start.elapsed()),
        Err(e) => return fail("monitor", &e.to_string(), EXIT_NO_CONTROLLER),
    };
    let first_seen = Instant::now();
    if once {
        // A short look at the stream for the tick rate, then the newest sample.
        let mut newest = first;
        while first_seen.elapsed() < Duration::from_millis(250) {
            match subscriber.next_within(Duration::from_millis(100)) {
                Ok(Some(s)) => newest = s,
                Ok(None) => break,
                Err(e) => return fail("monitor", &e.to_string(), EXIT_NO_CONTROLLER),
            }
        }
        let rate = tick_rate(first.record.tick, newest.record.tick, first_seen.elapsed());
        print!("{}", render_state(&service, &newest, rate));
        return ExitCode::SUCCESS;
    }
    let terminal = std::io::stdout().is_terminal();
    let (mut last, mut last_at, mut rate_from) = (first, Instant::now(), (first.record.tick, first_seen));
    let mut rate = None;
    while node.sleep(period) {
        let newest = match subscriber.latest() {
            Ok((newest, _)) => newest,
            Err(e) => return fail("monitor", &e.to_string(), EXIT_NO_CONTROLLER),
        };
        match newest {
            Some(s) => {
                last = s;
                last_at = Instant::now();
            }
            None if last_at.elapsed() > timeout => {
                return fail(
                    "monitor",
                    &format!("the controller stopped publishing on {service} (last tick {}, {:.1} s ago)", last.record.tick, last_at.elapsed().as_secs_f64()),
                    EXIT_NO_CONTROLLER,
                );
            }
            None => {}
        }
        if rate_from.1.elapsed() >= Duration::from_secs(1) {
            rate = tick_rate(rate_from.0, last.record.tick, rate_from.1.elapsed());
            rate_from = (last.record.tick, Instant::now());
        }
        let view = render_state(&service, &last, rate);
        let mut out = std::io::stdout().lock();
        // A terminal gets the view redrawn in place; a pipe gets one block per refresh.
        let written = if terminal { write!(out, "\x1b[H\x1b[2J{view}") } else { writeln!(out, "{view}") };
        if written.and_then(|()| out.flush()).is_err() {
            return ExitCode::SUCCESS;
        }
    }
    ExitCode::SUCCESS
}

fn tick_rate(from: u64, to: u64, over: std::time::Duration) -> Option<f64> {
    let seconds = over.as_secs_f64();
    (to > from && seconds > 0.0).then(|| (to - from) as f64 / seconds)
}

/// The monitor's view of one sample: `label value` pairs, one subsystem a line.
fn render_state(service: &str, sample: &exo_runtime::ipc::StateSample, rate: Option<f64>) -> String {
    use exo_runtime::record::{FatigueModeCode, LawCode, SupervisorCode, fault};
    let (r, s) = (&sample.record, &sample.settings);
    let supervisor = match r.supervisor {
        x if x == SupervisorCode::Startup as u8 => "startup",
        x if x == SupervisorCode::Calibrating as u8 => "calibrating",
        x if x == SupervisorCode::Assisting as u8 => "assisting",
        x if x == SupervisorCode::Fault as u8 => "fault",
        x if x == SupervisorCode::Stopped as u8 => "stopped",
        _ => "unknown",
    };
    let law = match r.law {
        x if x == LawCode::None as u8 => "none".to_owned(),
        x if x == LawCode::Constant as u8 => format!("constant {:.3}", s.constant_fraction),
        x if x == LawCode::Mfac as u8 => "mfac".to_owned(),
        other => format!("unknown ({other})"),
    };
    let mode = if r.fatigue_mode == FatigueModeCode::Fatigue as u8 { "fatigue" } else { "recovery" };
    const FAULTS: [(u32, &str); 8] = [
        (fault::STALE_SENSOR, "stale-sensor"),
        (fault::IMPLAUSIBLE_SENSOR, "implausible-sensor"),
        (fault::OUTSIDE_TRAINING_DATA, "outside-training-data"),
        (fault::SOLVER, "solver"),
        (fault::ACTUATOR, "actuator"),
        (fault::EMERGENCY_STOP, "emergency-stop"),
        (fault::SENSOR_LOST, "sensor-lost"),
        (fault::OVERRUN, "overrun"),
    ];
    let mut faults: Vec<String> = FAULTS.iter().filter(|(bit, _)| r.faults & bit != 0).map(|(_, n)| (*n).to_owned()).collect();
    let known = FAULTS.iter().fold(0, |acc, (bit, _)| acc | bit);
    if r.faults & !known != 0 {
        faults.push(format!("{:#x}", r.faults & !known));
    }
    let faults = if faults.is_empty() { "none".to_owned() } else { faults.join(",") };
    let rate = rate.map_or_else(|| "-".to_owned(), |hz| format!("{hz:.1} Hz"));
    format!(
        "{service}  tick {}  t {:.3} s  rate {rate}\n\
         supervisor  {supervisor}  faults {faults}  actuator-faults {:#x}\n\
         law         {law}  w_r {:.3}  commands accepted {} refused {}\n\
         knee        flexion {:.1} deg  tau_kf {:.2} N m  tau_hat {:.2} N m  tau_d {:.2} N m\n\
         fatigue     E {:.3} +- {:.3}  V {:.3}  mode {mode}\n\
         force       F_ref {:.1} N  measured {:.1} N  power {:.1} W  motor {:.2} A\n\
         solver      status {}  path {}  iterations {}  time {:.1} us  horizon {}\n\
         loop        wake {:.1} us  compute {:.1} us  overruns {}  force-overruns {}  dropped-records {}\n",
        r.tick,
        r.time_ns as f64 * 1e-9,
        r.actuator_faults,
        s.w_r,
        s.commands_accepted,
        s.commands_refused,
        r.knee_flexion.to_degrees(),
        r.tau_kf,
        r.tau_hat,
        r.tau_d,
        r.activation,
        r.activation_std,
        r.fatigue,
        r.force_ref,
        r.force_measured,
        r.power,
        r.motor_current,
        r.solver_status,
        exo_runtime::log::channels::solver_path_name(r.solver_path),
        r.solver_iterations,
        r.solver_time * 1e6,
        r.horizon,
        r.wake_latency * 1e6,
        r.compute_time * 1e6,
        r.overruns,
        r.force_overruns,
        r.dropped_records,
    )
}
