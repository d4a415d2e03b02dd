//! `exo-controller`: the device binary. Runs the controller of one device from its
//! TOML configuration (the bundled default without `--config`: the simulated S1, static squat,
//! MFAC, the bundled GPR model), prints a summary and leaves an MCAP log; `--check-config`
//! only validates; `--replay FILE.mcap` re-runs a recorded session through the same tick.
//! With `device.backend = "hardware"`, `--check-config` also identifies every device of
//! `[hardware]` (one line each: `imu thigh: VN-100T serial ... on /dev/ttyUSB0`); a run opens and
//! identifies them the same way, then drives them on two threads at real-time pace.
//! Exit code 0, or 2 with `exo-controller: error: MESSAGE` (a replay that differs included).
//!
//! MFAC paper equations: the 100 Hz tick it runs evaluates eqs 1-6 (joint state, shoe
//! wrenches, knee torques), eq 18 (GPR activation E), eq 8 (fatigue V) and the configured law
//! (eq 30 with a fixed p, or the MFAC of eqs 19-30).

use std::path::PathBuf;
use std::process::ExitCode;

// Shared with `exo sim run`.
#[path = "shared/device_config.rs"]
mod device_config;

use clap::Parser;
use exo_runtime::{Backend, RunOptions, run};
use exo_sim::Pace;

use crate::device_config::DeviceConfig;

#[derive(Debug, Parser)]
#[command(name = "exo-controller", version, about = "Run the fatigue-aware knee exoskeleton controller of one device")]
struct Args {
    /// The device's TOML configuration (default: the bundled config/default.toml, simulated S1).
    #[arg(long)]
    config: Option<PathBuf>,
    /// MCAP log to write (default: logging.path of the config, `exo-session.mcap`).
    #[arg(long)]
    log: Option<PathBuf>,
    /// Longest run, s (default: run.duration_s of the config).
    #[arg(long)]
    duration: Option<f64>,
    /// Validate the configuration (and load its models) and exit.
    #[arg(long)]
    check_config: bool,
    /// Pace of a simulated run: `fast` (lock-step, as fast as possible) or `realtime`.
    #[arg(long)]
    pace: Option<String>,
    /// Write the loop-timing report (Markdown) here.
    #[arg(long)]
    timing_report: Option<PathBuf>,
    /// Replay a recorded MCAP log through the tick with this configuration and compare.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Do not write a log.
    #[arg(long)]
    no_log: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match main_with(&args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("exo-controller: error: {e}");
            ExitCode::from(2)
        }
    }
}

/// The exit code: 0 a session that completed (or a check / replay that passed), 3 a session
/// that ended in fault, 4 one ended by an emergency stop; errors are 2.
fn main_with(args: &Args) -> Result<u8, String> {
    let DeviceConfig { config, text, embedded_model: embedded } =
        device_config::read(args.config.as_deref(), |path, e| format!("{}: {e}", path.display()))?;
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0 && d <= 86_400.0)
    {
        return Err(format!("--duration = {d} is outside (0, 86400] s"));
    }
    let pace = match args.pace.as_deref() {
        None => None,
        Some("fast") => Some(Pace::Fast),
        Some("realtime") => Some(Pace::Realtime),
        Some(other) => return Err(format!("--pace = {other:?} is not allowed: \"fast\" or \"realtime\"")),
    };
    if args.check_config {
        // Everything a run builds: the models, the tick (GPR inputs, MFAC settings, limits),
        // the force loop and the simulated device.
        let gpr = exo_runtime::load_gpr(&config, embedded).map_err(|e| e.to_string())?;
        exo_runtime::leg_model(&config).map_err(|e| e.to_string())?;
        if config.device.backend == Backend::Sim {
            exo_runtime::SimController::new(&config, gpr).map_err(|e| e.to_string())?;
        }
        if config.logging.enabled && !args.no_log {
            let log = args.log.clone().unwrap_or_else(|| PathBuf::from(&config.logging.path));
            exo_runtime::check_log_path(&log)?;
        }
        if config.ipc.enabled {
            // The IPC root and the operator key as the run would use them.
            let names = config.ipc.names(&config.device.name).map_err(|e| e.to_string())?;
            names.check_serving_root().map_err(|e| e.to_string())?;
            if let Some(key) = &config.ipc.key_file {
                exo_ipc::OperatorKey::load(key).map_err(|e| e.to_string())?;
            }
        }
        println!("config OK: device {} ({} backend), law {}", config.device.name, config.device.backend.name(), config.law().code().name());
        if config.device.backend == Backend::Hardware
            && let Some(hardware) = &config.hardware
        {
            // Every device is tried (each within a bounded wait), so one check names them all.
            let mut failed = Vec::new();
            for result in exo_runtime::hardware::identify(hardware) {
                match result {
                    Ok(report) => println!("{report}"),
                    Err(e) => failed.push(e.to_string()),
                }
            }
            if !failed.is_empty() {
                return Err(failed.join("\nexo-controller: error: "));
            }
        }
        return Ok(0);
    }
    if let Some(path) = &args.replay {
        let report = exo_runtime::replay_file(&config, path, embedded).map_err(|e| e.to_string())?;
        println!(
            "replayed {} ticks of {}: {} differ from the recording{}; last F_ref recorded {:.3} N, replayed {:.3} N; V {:.4} / {:.4}; {}",
            report.ticks,
            path.display(),
            report.differing,
            report.first_difference.map(|t| format!(" (first at tick {t})")).unwrap_or_default(),
            report.last_force.0,
            report.last_force.1,
            report.last_fatigue.0,
            report.last_fatigue.1,
            if report.settings_recorded {
                "law and w_r as recorded each tick"
            } else {
                "law and w_r as configured (the log does not record them)"
            }
        );
        return if report.differing == 0 { Ok(0) } else { Err("the replay differs from the recording".into()) };
    }
    // Before the models load, so a SIGINT/SIGTERM during start-up is an emergency stop too.
    exo_runtime::install_signal_handlers()?;
    let options = RunOptions {
        log_path: args.log.clone(),
        duration_s: args.duration,
        pace,
        timing_report: args.timing_report.clone(),
        config_text: text,
        embedded_model: embedded,
        // The device reads its model from the configuration at start-up.
        gpr_model: None,
        no_log: args.no_log,
    };
    let summary = match config.device.backend {
        Backend::Hardware => exo_runtime::run_hardware(&config, &options),
        _ => run(&config, &options),
    }
    .map_err(|e| e.to_string())?;
    print!("{summary}");
    Ok(summary.end().exit_code())
}
