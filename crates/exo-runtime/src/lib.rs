#![doc = include_str!("../README.md")]

mod checks;
mod config;
mod force_loop;
pub mod hardware;
mod link;
mod realtime;
mod replay;
mod runner;
mod sides;
mod supervisor;
mod tick;

pub use checks::{CheckSettings, Reading, SensorChecks, SensorFrame};
pub use config::{
    Backend, Config, ConfigError, ConstantConfig, DEFAULT_CONFIG, DEFAULT_GPR_MODEL, DEFAULT_GPR_MODEL_PATH, DeviceConfig, IpcConfig, LawConfig, LegSource,
    LimitsConfig, LogFailurePolicy, LoggingConfig, MAX_CONFIG_BYTES, MAX_LOG_QUEUE, MfacConfig, RunConfig, SubjectConfig,
};
pub use force_loop::{FORCE_PERIOD, ForceLoop, ForceLoopSettings, ForceStep};
pub use link::{ForceReadings, LoopLink, MAX_READ_ATTEMPTS};
pub use realtime::{RealtimeSettings, install_signal_handlers, monotonic_ns, next_period, signalled, sleep_until_ns};
pub use replay::{RecordedSettingsError, Replay, ReplayReport, inputs_of, replay_file, same_outputs};
pub use runner::{
    MIN_FREE_LOG_SPACE, Percentiles, RunOptions, SessionEnd, StepObserver, Summary, TickObserver, check_log_path, run, run_hardware, run_lock_step_observed,
    run_observed, timing_report,
};
pub use sides::{
    CONTROL_WATCHDOG, ControlSide, ControllerError, ForceSide, SimControlSide, SimController, SimForceSide, leg_model, load_gpr, read_frame,
    step_plant,
};
/// The model [`load_gpr`] reads and [`RunOptions::gpr_model`] takes.
pub use exo_gpr::AnyModel;
pub use supervisor::{CalibrationProblem, Decision, PostureProblem, Request, ResetRefused, Supervisor, SupervisorSettings};
pub use tick::{
    CONTROL_PERIOD, CalibrationSettings, ControlTick, FORCE_STEPS_PER_TICK, GprStd, OVER_TENSION, SettingRefused, TickError, TickOutput,
    TickSettings, solver_path_code, status_code,
};
