//! The device configuration (issue 6, item 1): one TOML file per device, parsed with serde
//! (`deny_unknown_fields` everywhere) and then validated key by key. Every error names the key
//! and, for a number, the allowed range: `law.mfac.w_r = 1.5 is outside [0, 1]`.
//!
//! Keys with a default are documented in `config/example.toml` (each says "default: ..."); the
//! others are required and their absence is an error naming them. Relative paths resolve
//! against the directory of the config file. Implements no equation; it parameterises eqs 1-8
//! and 18-30 of the MFAC paper through the crates that implement them.

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The bundled default configuration (`config/default.toml`): the simulated S1, static squat,
/// MFAC, the bundled GPR model.
pub const DEFAULT_CONFIG: &str = include_str!("../../../config/default.toml");
/// The model path the default configuration names; `exo-controller` embeds that file and uses
/// the embedded copy when it runs the embedded default.
pub const DEFAULT_GPR_MODEL_PATH: &str = "../models/s1-default.gpr.json";

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, a missing key or a value of the wrong type (toml's message
    /// names the key and the line).
    #[error("config: {0}")]
    Parse(String),
    /// A number outside its allowed range.
    #[error("config: {key} = {value} is outside {allowed}")]
    OutOfRange {
        /// The dotted key.
        key: String,
        /// The value.
        value: f64,
        /// The allowed range, e.g. `[0, 1]`.
        allowed: String,
    },
    /// A text value that is not one of the allowed ones.
    #[error("config: {key} = {value:?} is not allowed: {allowed}")]
    Invalid {
        /// The dotted key.
        key: String,
        /// The value.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A feature named by the config that this build does not have yet.
    #[error("config: {key} = {value:?} is not available yet: {reason}")]
    NotAvailable {
        /// The dotted key.
        key: String,
        /// The value.
        value: String,
        /// Why, and what to use instead.
        reason: String,
    },
}

fn range(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { key: key.to_owned(), value, allowed: format!("[{lo}, {hi}]") })
    }
}

fn open_range(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > lo && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { key: key.to_owned(), value, allowed: format!("({lo}, {hi}]") })
    }
}

fn int_range(key: &str, value: i64, lo: i64, hi: i64) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange { key: key.to_owned(), value: value as f64, allowed: format!("[{lo}, {hi}]") })
    }
}

fn invalid(key: &str, value: &str, allowed: &str) -> ConfigError {
    ConfigError::Invalid { key: key.to_owned(), value: value.to_owned(), allowed: allowed.to_owned() }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `[device]`.
    pub device: DeviceConfig,
    /// `[sim]`: required when `device.backend = "sim"`.
    pub sim: Option<SimSection>,
    /// `[subject]`.
    pub subject: SubjectConfig,
    /// `[calibration]`.
    #[serde(default)]
    pub calibration: CalibrationConfig,
    /// `[law]`.
    pub law: LawConfig,
    /// `[limits]`.
    pub limits: LimitsConfig,
    /// `[force_loop]`.
    #[serde(default)]
    pub force_loop: ForceLoopConfig,
    /// `[checks]`.
    #[serde(default)]
    pub checks: ChecksConfig,
    /// `[run]`.
    #[serde(default)]
    pub run: RunConfig,
    /// `[logging]`.
    #[serde(default)]
    pub logging: LoggingConfig,
    /// `[ipc]`.
    #[serde(default)]
    pub ipc: IpcConfig,
    /// `[realtime]`.
    #[serde(default)]
    pub realtime: RealtimeConfig,
    /// Directory relative paths resolve against (not a key: set by the loader).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// `[device]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceConfig {
    /// Name of the device (IPC service name, log metadata).
    pub name: String,
    /// `sim` (now); `serial` and `can` are reserved.
    pub backend: String,
}

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// Preset `s1`, `s2`, `s3`, or `custom` with `height_m` and `mass_kg`.
    pub subject: String,
    /// Height for a custom subject, m.
    pub height_m: Option<f64>,
    /// Mass for a custom subject, kg.
    pub mass_kg: Option<f64>,
    /// The motion (`static_squat`, `periodic_squat`, `stair_stepping`, `m1`...`m4`, `stand`).
    pub motion: String,
    /// Seed of every random choice. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// `fast` (as fast as possible, lock-step) or `realtime` (threads on the wall clock).
    /// Default `fast`.
    #[serde(default = "default_pace")]
    pub pace: String,
    /// Faults by time. Default none.
    #[serde(default)]
    pub faults: Vec<FaultConfig>,
}

fn default_pace() -> String {
    "fast".to_owned()
}

/// One `[[sim.faults]]` entry.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// `imu.thigh`, `imu.calf`, `imu.rear_shoe`, `imu.front_shoe`, `wrench.front`,
    /// `wrench.rear`, `load_cell` or `actuator`.
    pub target: String,
    /// Sensors: `timeout`, `disconnected`, `nan`, `freeze_timestamp`, `freeze_value`, `spike`,
    /// `late`. Actuator: `unresponsive`, or a flag name (`over_current`, `over_temperature`,
    /// `following_error`, `position_limit`, `under_voltage`, `drive`).
    pub kind: String,
    /// Start, s of simulated time.
    pub start_s: f64,
    /// Length, s; absent: to the end.
    pub duration_s: Option<f64>,
    /// Spike magnitude (deg of yaw, N). Default 100.
    pub magnitude: Option<f64>,
    /// Late delay, ms. Default 50.
    pub delay_ms: Option<f64>,
}

/// `[subject]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubjectConfig {
    /// `sim` (the scaled template of the simulated subject) or a URDF file path.
    pub urdf: String,
    /// The GPR model file (exo-gpr-model JSON).
    pub gpr_model: String,
    /// Fatigue coefficient C_f of eq 8, calibrated per subject.
    pub c_f: f64,
    /// Activation threshold M_th of eq 8.
    pub m_th: f64,
    /// Recovery rate R of eq 8. Default 0.5.
    #[serde(default = "default_recovery")]
    pub recovery_rate: f64,
    /// Widening of the GPR training box per side, fraction of its width. Default 0.1.
    #[serde(default = "default_box_margin")]
    pub gpr_box_margin: f64,
    /// Largest GPR predictive std accepted; absent: no std test. Default none.
    pub gpr_max_std: Option<f64>,
    /// `exact` (the model's own std) or `mean_only` (no std: cheaper). Default `exact`.
    #[serde(default = "default_gpr_std")]
    pub gpr_std: String,
}

fn default_recovery() -> f64 {
    exo_core::fatigue::DEFAULT_RECOVERY_RATE
}
fn default_box_margin() -> f64 {
    0.1
}
fn default_gpr_std() -> String {
    "exact".to_owned()
}

/// `[calibration]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Settling time before samples are taken, s. Default 0.2.
    #[serde(default = "default_settle")]
    pub settle_s: f64,
    /// Upright standing averaged to zero the IMUs, s. Default 0.7.
    #[serde(default = "default_cal_seconds")]
    pub seconds: f64,
}

fn default_settle() -> f64 {
    0.2
}
fn default_cal_seconds() -> f64 {
    0.7
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self { settle_s: default_settle(), seconds: default_cal_seconds() }
    }
}

/// `[law]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawConfig {
    /// `none`, `constant` or `mfac`.
    pub kind: String,
    /// `[law.constant]`; required when `kind = "constant"`.
    pub constant: Option<ConstantConfig>,
    /// `[law.mfac]`. Default: every MFAC default.
    #[serde(default)]
    pub mfac: MfacConfig,
}

/// `[law.constant]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstantConfig {
    /// Compensated fraction of tau_kf, [0, 1].
    pub fraction: f64,
}

/// `[law.mfac]`: eqs 19-30.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MfacConfig {
    /// Horizon N. Default 10.
    #[serde(default = "d_horizon")]
    pub horizon: u32,
    /// Fatigue-suppression weight w_r of eq 29, [0, 1]. Default 0.5.
    #[serde(default = "d_w_r")]
    pub w_r: f64,
    /// Bounds of w_r for the IPC command. Defaults 0 and 1.
    #[serde(default = "d_zero")]
    pub w_r_min: f64,
    /// Upper bound of w_r for the IPC command. Default 1.
    #[serde(default = "d_one")]
    pub w_r_max: f64,
    /// Overall weight W. Default 1.
    #[serde(default = "d_one")]
    pub w: f64,
    /// Largest assistance level p. Default 0.3.
    #[serde(default = "d_p_max")]
    pub p_max: f64,
    /// Fatigue ceiling V_m. Default 1.
    #[serde(default = "d_one")]
    pub v_m: f64,
    /// Gauss-Newton iterations cap. Default 20.
    #[serde(default = "d_max_iter")]
    pub max_iterations: u32,
}

fn d_horizon() -> u32 {
    10
}
fn d_w_r() -> f64 {
    0.5
}
fn d_zero() -> f64 {
    0.0
}
fn d_one() -> f64 {
    1.0
}
fn d_p_max() -> f64 {
    0.3
}
fn d_max_iter() -> u32 {
    20
}

impl Default for MfacConfig {
    fn default() -> Self {
        Self {
            horizon: d_horizon(),
            w_r: d_w_r(),
            w_r_min: 0.0,
            w_r_max: 1.0,
            w: 1.0,
            p_max: d_p_max(),
            v_m: 1.0,
            max_iterations: d_max_iter(),
        }
    }
}

/// `[limits]`: eq 26's force limits, enforced by the supervisor too.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Pretension F_min, N.
    pub f_min: f64,
    /// Largest force F_max, N.
    pub f_max: f64,
    /// Largest change per control tick dF_max, N.
    pub df_max: f64,
}

/// `[force_loop]`: the 1 kHz PI of Fig. 6.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceLoopConfig {
    /// Proportional gain, m/N. Default 2.5e-5.
    #[serde(default = "d_kp")]
    pub kp: f64,
    /// Integral gain, m/(N s). Default 4e-3.
    #[serde(default = "d_ki")]
    pub ki: f64,
    /// Largest lead of the set-point over the measured position, m. Default 0.01.
    #[serde(default = "d_lead")]
    pub max_lead: f64,
    /// Drum travel, m. Defaults -0.25 and 0.25.
    #[serde(default = "d_pos_min")]
    pub position_min: f64,
    /// Upper drum travel, m. Default 0.25.
    #[serde(default = "d_pos_max")]
    pub position_max: f64,
    /// Feed the tendon path's rate forward. Default true.
    #[serde(default = "d_true")]
    pub velocity_feedforward: bool,
}

fn d_kp() -> f64 {
    2.5e-5
}
fn d_ki() -> f64 {
    4.0e-3
}
fn d_lead() -> f64 {
    0.01
}
fn d_pos_min() -> f64 {
    -0.25
}
fn d_pos_max() -> f64 {
    0.25
}
fn d_true() -> bool {
    true
}

impl Default for ForceLoopConfig {
    fn default() -> Self {
        Self {
            kp: d_kp(),
            ki: d_ki(),
            max_lead: d_lead(),
            position_min: d_pos_min(),
            position_max: d_pos_max(),
            velocity_feedforward: true,
        }
    }
}

/// `[checks]`: plausibility thresholds of [`crate::checks`].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChecksConfig {
    /// Oldest usable reading, ms. Default 20.
    #[serde(default = "d_max_age")]
    pub max_age_ms: f64,
    /// Largest IMU angle step between control ticks, deg. Default 30.
    #[serde(default = "d_imu_jump")]
    pub imu_jump_deg: f64,
    /// Largest wrench step between control ticks (any component, N or N m). Default 300.
    #[serde(default = "d_wrench_jump")]
    pub wrench_jump: f64,
    /// Largest load cell step between control ticks, N. Default 60.
    #[serde(default = "d_lc_jump")]
    pub load_cell_jump_n: f64,
    /// Plausible load cell range, N: [-load_cell_max_n / 10, load_cell_max_n]. Default 400.
    #[serde(default = "d_lc_max")]
    pub load_cell_max_n: f64,
    /// Plausible wrench range (any component). Default 2000.
    #[serde(default = "d_wrench_max")]
    pub wrench_max: f64,
    /// Consecutive identical IMU readings that mean a frozen IMU. Default 5.
    #[serde(default = "d_stuck")]
    pub imu_stuck_ticks: u32,
    /// Consecutive identical wrench or load cell readings that mean a frozen sensor (they are
    /// quantized, so they may repeat for a few ticks at rest). Default 25.
    #[serde(default = "d_value_stuck")]
    pub value_stuck_ticks: u32,
}

fn d_value_stuck() -> u32 {
    25
}

fn d_max_age() -> f64 {
    20.0
}
fn d_imu_jump() -> f64 {
    30.0
}
fn d_wrench_jump() -> f64 {
    300.0
}
fn d_lc_jump() -> f64 {
    60.0
}
fn d_lc_max() -> f64 {
    400.0
}
fn d_wrench_max() -> f64 {
    2000.0
}
fn d_stuck() -> u32 {
    5
}

impl Default for ChecksConfig {
    fn default() -> Self {
        Self {
            max_age_ms: d_max_age(),
            imu_jump_deg: d_imu_jump(),
            wrench_jump: d_wrench_jump(),
            load_cell_jump_n: d_lc_jump(),
            load_cell_max_n: d_lc_max(),
            wrench_max: d_wrench_max(),
            imu_stuck_ticks: d_stuck(),
            value_stuck_ticks: d_value_stuck(),
        }
    }
}

/// `[run]`: when a session ends.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Longest session, s. Default 600.
    #[serde(default = "d_duration")]
    pub duration_s: f64,
    /// End the session (orderly stop) when the estimated V reaches this; 1: never (V < 1).
    /// Default 0.8.
    #[serde(default = "d_stop_v")]
    pub stop_at_fatigue: Option<f64>,
}

fn d_duration() -> f64 {
    600.0
}
#[allow(clippy::unnecessary_wraps)]
fn d_stop_v() -> Option<f64> {
    Some(0.8)
}

impl Default for RunConfig {
    fn default() -> Self {
        Self { duration_s: d_duration(), stop_at_fatigue: d_stop_v() }
    }
}

/// `[logging]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggingConfig {
    /// Write an MCAP log. Default true.
    #[serde(default = "d_true")]
    pub enabled: bool,
    /// The MCAP file (relative: against the current directory, not the config's, so the
    /// session lands where it was started). Default `exo-session.mcap`.
    #[serde(default = "d_log_path")]
    pub path: String,
    /// Slots of the log queue. Default 4096.
    #[serde(default = "d_queue")]
    pub queue_capacity: u32,
    /// Longest time between flushes, s. Default 1.
    #[serde(default = "d_one")]
    pub flush_period_s: f64,
}

fn d_log_path() -> String {
    "exo-session.mcap".to_owned()
}
fn d_queue() -> u32 {
    4096
}

impl Default for LoggingConfig {
    fn default() -> Self {
        Self { enabled: true, path: d_log_path(), queue_capacity: d_queue(), flush_period_s: 1.0 }
    }
}

/// `[ipc]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcConfig {
    /// Publish the state and serve commands over iceoryx2. Default false.
    #[serde(default)]
    pub enabled: bool,
    /// Service device name. Default: `device.name`.
    pub device: Option<String>,
    /// Service name prefix (`<prefix>/<device>/state`, `.../command`). Default `exo`.
    #[serde(default = "d_ipc_prefix")]
    pub prefix: String,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { enabled: false, device: None, prefix: d_ipc_prefix() }
    }
}

fn d_ipc_prefix() -> String {
    crate::ipc::DEFAULT_PREFIX.to_owned()
}


/// `[realtime]`: the threaded executor's scheduling.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// Ask for SCHED_FIFO. Default true.
    #[serde(default = "d_true")]
    pub sched_fifo: bool,
    /// SCHED_FIFO priority of the control thread, 1-99. Default 80.
    #[serde(default = "d_ctrl_prio")]
    pub control_priority: u32,
    /// SCHED_FIFO priority of the force thread, 1-99. Default 90.
    #[serde(default = "d_force_prio")]
    pub force_priority: u32,
    /// mlockall(MCL_CURRENT | MCL_FUTURE). Default true.
    #[serde(default = "d_true")]
    pub lock_memory: bool,
    /// CPU of the control thread; absent: any. Default none.
    pub control_cpu: Option<u32>,
    /// CPU of the force thread; absent: any. Default none.
    pub force_cpu: Option<u32>,
}

fn d_ctrl_prio() -> u32 {
    80
}
fn d_force_prio() -> u32 {
    90
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            sched_fifo: true,
            control_priority: d_ctrl_prio(),
            force_priority: d_force_prio(),
            lock_memory: true,
            control_cpu: None,
            force_cpu: None,
        }
    }
}

/// Which assistance law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LawKind {
    /// Pretension only.
    None,
    /// A constant fraction.
    Constant(f64),
    /// MFAC.
    Mfac,
}

/// The simulated-run pace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// Lock-step, as fast as possible.
    Fast,
    /// Threads on the monotonic clock.
    Realtime,
}

impl Config {
    /// The bundled default.
    pub fn bundled_default() -> Result<Self, ConfigError> {
        Self::from_toml_str(DEFAULT_CONFIG, Path::new("config"))
    }

    /// Reads and validates `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_toml_str(&text, &base)
    }

    /// Parses and validates TOML text; relative paths resolve against `base_dir`.
    pub fn from_toml_str(text: &str, base_dir: &Path) -> Result<Self, ConfigError> {
        let mut config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string().trim_end().to_owned()))?;
        config.base_dir = base_dir.to_path_buf();
        config.validate()?;
        Ok(config)
    }

    /// Resolves a path of the file against its directory.
    pub fn resolve(&self, path: &str) -> PathBuf {
        let p = Path::new(path);
        if p.is_absolute() { p.to_path_buf() } else { self.base_dir.join(p) }
    }

    /// The law of `[law]`.
    pub fn law_kind(&self) -> LawKind {
        match self.law.kind.as_str() {
            "constant" => LawKind::Constant(self.law.constant.map_or(0.0, |c| c.fraction)),
            "mfac" => LawKind::Mfac,
            _ => LawKind::None,
        }
    }

    /// The pace of a simulated run.
    pub fn pace(&self) -> Pace {
        match self.sim.as_ref().map(|s| s.pace.as_str()) {
            Some("realtime") => Pace::Realtime,
            _ => Pace::Fast,
        }
    }

    /// Checks every key; the first bad one is the error.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let d = &self.device;
        if d.name.is_empty() || d.name.len() > 64 || !d.name.chars().all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c)) {
            return Err(invalid("device.name", &d.name, "1-64 characters of [A-Za-z0-9_.-]"));
        }
        match d.backend.as_str() {
            "sim" => {}
            "serial" | "can" => {
                return Err(ConfigError::NotAvailable {
                    key: "device.backend".into(),
                    value: d.backend.clone(),
                    reason: "the serial and CAN backends are reserved for the hardware drivers; use \"sim\"".into(),
                });
            }
            other => return Err(invalid("device.backend", other, "one of \"sim\" (\"serial\", \"can\" reserved)")),
        }
        let sim = self.sim.as_ref().ok_or_else(|| ConfigError::Parse("missing section [sim] (required by device.backend = \"sim\")".into()))?;
        sim.validate()?;
        let s = &self.subject;
        if s.urdf.is_empty() {
            return Err(invalid("subject.urdf", &s.urdf, "\"sim\" or a URDF file path"));
        }
        if s.gpr_model.is_empty() {
            return Err(invalid("subject.gpr_model", &s.gpr_model, "a model file path"));
        }
        open_range("subject.c_f", s.c_f, 0.0, 1e4)?;
        open_range("subject.m_th", s.m_th, 0.0, 1.0)?;
        open_range("subject.recovery_rate", s.recovery_rate, 0.0, 100.0)?;
        range("subject.gpr_box_margin", s.gpr_box_margin, 0.0, 10.0)?;
        if let Some(v) = s.gpr_max_std {
            open_range("subject.gpr_max_std", v, 0.0, 10.0)?;
        }
        if !matches!(s.gpr_std.as_str(), "exact" | "mean_only") {
            return Err(invalid("subject.gpr_std", &s.gpr_std, "\"exact\" or \"mean_only\""));
        }
        range("calibration.settle_s", self.calibration.settle_s, 0.0, 0.5)?;
        open_range("calibration.seconds", self.calibration.seconds, 0.0, 10.0)?;
        let l = &self.limits;
        open_range("limits.f_min", l.f_min, 0.0, 100.0)?;
        if !(l.f_max.is_finite() && l.f_max > l.f_min && l.f_max <= 500.0) {
            return Err(ConfigError::OutOfRange { key: "limits.f_max".into(), value: l.f_max, allowed: format!("(limits.f_min = {}, 500]", l.f_min) });
        }
        open_range("limits.df_max", l.df_max, 0.0, 500.0)?;
        match self.law.kind.as_str() {
            "none" | "mfac" => {}
            "constant" => {
                let c = self.law.constant.ok_or_else(|| ConfigError::Parse("missing key law.constant.fraction (required by law.kind = \"constant\")".into()))?;
                range("law.constant.fraction", c.fraction, 0.0, 1.0)?;
            }
            other => return Err(invalid("law.kind", other, "one of \"none\", \"constant\", \"mfac\"")),
        }
        let m = &self.law.mfac;
        int_range("law.mfac.horizon", i64::from(m.horizon), 1, crate::record::MAX_HORIZON as i64)?;
        range("law.mfac.w_r", m.w_r, 0.0, 1.0)?;
        range("law.mfac.w_r_min", m.w_r_min, 0.0, 1.0)?;
        range("law.mfac.w_r_max", m.w_r_max, m.w_r_min, 1.0)?;
        range("law.mfac.w_r", m.w_r, m.w_r_min, m.w_r_max)?;
        open_range("law.mfac.w", m.w, 0.0, 1e6)?;
        open_range("law.mfac.p_max", m.p_max, 0.0, 1.0)?;
        open_range("law.mfac.v_m", m.v_m, 0.0, 1.0)?;
        int_range("law.mfac.max_iterations", i64::from(m.max_iterations), 1, 1000)?;
        let f = &self.force_loop;
        range("force_loop.kp", f.kp, 0.0, 1.0)?;
        range("force_loop.ki", f.ki, 0.0, 10.0)?;
        if f.kp == 0.0 && f.ki == 0.0 {
            return Err(ConfigError::OutOfRange { key: "force_loop.ki".into(), value: 0.0, allowed: "(0, 10] when force_loop.kp = 0".into() });
        }
        open_range("force_loop.max_lead", f.max_lead, 0.0, 1.0)?;
        range("force_loop.position_min", f.position_min, -10.0, 10.0)?;
        if !(f.position_max.is_finite() && f.position_max > f.position_min && f.position_max <= 10.0) {
            return Err(ConfigError::OutOfRange { key: "force_loop.position_max".into(), value: f.position_max, allowed: format!("(force_loop.position_min = {}, 10]", f.position_min) });
        }
        let c = &self.checks;
        range("checks.max_age_ms", c.max_age_ms, 1.0, 1000.0)?;
        open_range("checks.imu_jump_deg", c.imu_jump_deg, 0.0, 360.0)?;
        open_range("checks.wrench_jump", c.wrench_jump, 0.0, 1e5)?;
        open_range("checks.load_cell_jump_n", c.load_cell_jump_n, 0.0, 1e4)?;
        open_range("checks.load_cell_max_n", c.load_cell_max_n, 0.0, 1e4)?;
        let over = crate::tick::OVER_TENSION * self.limits.f_max;
        if c.load_cell_max_n <= over {
            return Err(ConfigError::OutOfRange {
                key: "checks.load_cell_max_n".into(),
                value: c.load_cell_max_n,
                allowed: format!("({over}, 10000]: above {} x limits.f_max, the over-tension fault", crate::tick::OVER_TENSION),
            });
        }
        if c.load_cell_jump_n < self.limits.df_max {
            return Err(ConfigError::OutOfRange {
                key: "checks.load_cell_jump_n".into(),
                value: c.load_cell_jump_n,
                allowed: format!("[{}, 10000]: at least limits.df_max, or a commanded force step is a fault", self.limits.df_max),
            });
        }
        open_range("checks.wrench_max", c.wrench_max, 0.0, 1e5)?;
        int_range("checks.imu_stuck_ticks", i64::from(c.imu_stuck_ticks), 2, 10_000)?;
        int_range("checks.value_stuck_ticks", i64::from(c.value_stuck_ticks), 2, 10_000)?;
        open_range("run.duration_s", self.run.duration_s, 0.0, 86_400.0)?;
        if let Some(v) = self.run.stop_at_fatigue {
            open_range("run.stop_at_fatigue", v, 0.0, 1.0)?;
        }
        let g = &self.logging;
        if g.enabled && g.path.is_empty() {
            return Err(invalid("logging.path", &g.path, "a file path"));
        }
        int_range("logging.queue_capacity", i64::from(g.queue_capacity), 16, crate::log::MAX_QUEUE_CAPACITY as i64)?;
        // A crash loses at most about one flush period of log.
        range("logging.flush_period_s", g.flush_period_s, 0.01, 5.0)?;
        if let Some(dev) = &self.ipc.device
            && (dev.is_empty() || dev.len() > 64 || !dev.chars().all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c)))
        {
            return Err(invalid("ipc.device", dev, "1-64 characters of [A-Za-z0-9_.-]"));
        }
        let prefix = &self.ipc.prefix;
        if prefix.is_empty() || prefix.len() > 64 || !prefix.chars().all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c)) {
            return Err(invalid("ipc.prefix", prefix, "1-64 characters of [A-Za-z0-9_.-]"));
        }
        let r = &self.realtime;
        int_range("realtime.control_priority", i64::from(r.control_priority), 1, 99)?;
        int_range("realtime.force_priority", i64::from(r.force_priority), 1, 99)?;
        for (key, cpu) in [("realtime.control_cpu", r.control_cpu), ("realtime.force_cpu", r.force_cpu)] {
            if let Some(cpu) = cpu {
                int_range(key, i64::from(cpu), 0, 1023)?;
            }
        }
        if r.control_cpu.is_some() && r.control_cpu == r.force_cpu {
            // Under SCHED_FIFO the force thread would pre-empt the control thread mid-write of
            // the link and spin on it: the loops need a CPU each.
            return Err(invalid("realtime.force_cpu", &format!("{:?}", r.force_cpu), "a CPU other than realtime.control_cpu's"));
        }
        Ok(())
    }
}

impl SimSection {
    fn validate(&self) -> Result<(), ConfigError> {
        match self.subject.as_str() {
            "s1" | "s2" | "s3" => {}
            "custom" => {
                let h = self.height_m.ok_or_else(|| ConfigError::Parse("missing key sim.height_m (required by sim.subject = \"custom\")".into()))?;
                let m = self.mass_kg.ok_or_else(|| ConfigError::Parse("missing key sim.mass_kg (required by sim.subject = \"custom\")".into()))?;
                range("sim.height_m", h, 1.3, 2.2)?;
                range("sim.mass_kg", m, 35.0, 150.0)?;
            }
            other => return Err(invalid("sim.subject", other, "one of \"s1\", \"s2\", \"s3\", \"custom\"")),
        }
        if exo_hal::sim::MotionKind::parse(&self.motion).is_none() {
            return Err(invalid(
                "sim.motion",
                &self.motion,
                "one of static_squat, periodic_squat, stair_stepping, m1, m2, m3, m4, stand",
            ));
        }
        if !matches!(self.pace.as_str(), "fast" | "realtime") {
            return Err(invalid("sim.pace", &self.pace, "\"fast\" or \"realtime\""));
        }
        for (i, f) in self.faults.iter().enumerate() {
            let key = |k: &str| format!("sim.faults[{i}].{k}");
            range(&key("start_s"), f.start_s, 0.0, 86_400.0)?;
            if let Some(d) = f.duration_s {
                open_range(&key("duration_s"), d, 0.0, 86_400.0)?;
            }
            if let Some(m) = f.magnitude {
                range(&key("magnitude"), m, -1e4, 1e4)?;
            }
            if let Some(d) = f.delay_ms {
                open_range(&key("delay_ms"), d, 0.0, 250.0)?;
            }
            crate::sim_backend::fault_target(f).map_err(|allowed| match allowed {
                crate::sim_backend::FaultKeyError::Target(a) => invalid(&key("target"), &f.target, a),
                crate::sim_backend::FaultKeyError::Kind(a) => invalid(&key("kind"), &f.kind, a),
            })?;
        }
        Ok(())
    }
}
