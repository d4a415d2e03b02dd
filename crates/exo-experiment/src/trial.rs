//! One trial: the deployed controller (exo-runtime's `ControlSide` and `ForceSide`, lock-step)
//! on the simulated subject wearing the Exo-Muscle, with its time series and the measures the
//! MFAC paper reports (Sec. IV): the time the fatigue index V (eq 8) takes to reach 0.8, the
//! mean electrical power and peak cable tension of each motion cycle (Figs. 9-10), and V
//! computed three ways on one time base:
//!
//! - **V-GPR**: the controller's own V, eq 8 driven by the GPR activation estimate (eq 18);
//! - **V-EMG**: the same eq 8, with the same `C_F`, `R` and `M_th`, driven by the normalised
//!   EMG envelope (eq 7) of the simulated recording, processed as Sec. IV-A processes a real one
//!   (20-450 Hz band-pass, rectification, zero-phase 2nd-order 1 Hz low-pass, MVC
//!   normalisation): the paper's "V-EMG" of Figs. 7 and 9;
//! - **V-true**: the simulated subject's hidden fatigue, eq 8 with the subject's own parameters
//!   driven by its true activation (no lab can measure it; the simulator can).

use std::path::PathBuf;

use exo_core::fatigue::{FatigueModel, FatigueParams};
use exo_record::{Law, TickRecord};
use exo_runtime::{Config, RunOptions};
use exo_sim::{MotionKind, MotionPlan, Pace, SubjectChoice};
use serde::{Deserialize, Serialize};

use crate::ExperimentError;
use crate::emg::EmgReference;

/// The knee flexion above which a motion cycle counts as started (a rising edge), rad. Halfway
/// between standing (~0-5 deg) and the squat and stair poses (60-90 deg), so sensor noise near
/// either pose cannot make a false edge.
pub const CYCLE_EDGE_FLEXION: f64 = std::f64::consts::FRAC_PI_6;

/// The hysteresis of the cycle edge: flexion must fall this far below the edge before the next
/// rising edge counts, rad.
const CYCLE_EDGE_HYSTERESIS: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The fatigue level whose crossing time the paper reports.
pub const PAPER_FATIGUE_STOP: f64 = 0.8;

/// An assistance law as the experiments name it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LawSpec {
    /// Pretension only (the paper's "non-assistance" mode).
    None,
    /// A constant fraction of the knee torque (the paper's 15 %).
    Constant {
        /// The assistance level p.
        fraction: f64,
    },
    /// MFAC (eqs 19-30).
    Mfac,
}

impl LawSpec {
    /// The law of the control tick.
    pub fn law(self) -> Law {
        match self {
            Self::None => Law::None,
            Self::Constant { fraction } => Law::Constant { fraction },
            Self::Mfac => Law::Mfac,
        }
    }

    /// A short name for files and tables: `none`, `constant`, `mfac`.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Constant { .. } => "constant",
            Self::Mfac => "mfac",
        }
    }

    /// How a figure's legend names it: `none`, `15 %`, `MFAC`.
    pub fn label(self) -> String {
        match self {
            Self::None => "none".to_owned(),
            Self::Constant { fraction } => format!("{:.0} %", fraction * 100.0),
            Self::Mfac => "MFAC".to_owned(),
        }
    }

    /// Parses `none`, `constant` (the paper's 15 %), `constant:P` or `mfac`.
    pub fn parse(text: &str) -> Option<Self> {
        match text.trim() {
            "none" => Some(Self::None),
            "constant" => Some(Self::Constant { fraction: exo_mfac::PAPER_CONSTANT_FRACTION }),
            "mfac" => Some(Self::Mfac),
            other => {
                let p: f64 = other.strip_prefix("constant:")?.parse().ok()?;
                (p.is_finite() && (0.0..=1.0).contains(&p)).then_some(Self::Constant { fraction: p })
            }
        }
    }
}

/// What a trial runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialSpec {
    /// Subject: `s1`, `s2`, `s3`.
    pub subject: String,
    /// The motion.
    pub motion: String,
    /// The assistance law.
    pub law: LawSpec,
    /// MFAC's weight `w_r` (eq 26); `None`: the configuration's.
    pub w_r: Option<f64>,
    /// Seed of the simulated subject's motion variation and sensor noise.
    pub seed: u64,
    /// Longest trial, simulated s.
    pub duration_s: f64,
    /// Stop when the controller's V reaches this.
    pub stop_at_fatigue: Option<f64>,
}

/// Where a trial's GPR model and fatigue constant come from.
#[derive(Debug, Clone)]
pub struct SubjectModel {
    /// The GPR model file; `None`: the bundled S1 model.
    pub gpr_model: Option<PathBuf>,
    /// `C_F` of eq 8 for this (subject, model) pair; `None`: the configuration's.
    pub c_f: Option<f64>,
}

/// The time series of a trial, one row per control tick (100 Hz).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Series {
    /// Time, s.
    pub t: Vec<f64>,
    /// Knee flexion, rad.
    pub knee_flexion: Vec<f64>,
    /// Total knee moment tau_kf (eq 3), N m.
    pub tau_kf: Vec<f64>,
    /// Knee internal torque tau_hat (eq 4), N m.
    pub tau_hat: Vec<f64>,
    /// GPR activation estimate E (eq 18).
    pub activation_gpr: Vec<f64>,
    /// Normalised EMG envelope (eq 7) at the tick.
    pub activation_emg: Vec<f64>,
    /// The subject's true activation.
    pub activation_true: Vec<f64>,
    /// V from the GPR estimate: the controller's (eq 8).
    pub v_gpr: Vec<f64>,
    /// V from the EMG envelope (eq 8, the controller's parameters).
    pub v_emg: Vec<f64>,
    /// The subject's true V.
    pub v_true: Vec<f64>,
    /// Assistance level p = tau_d / tau_kf (0 where |tau_kf| <= 1 N m).
    pub p: Vec<f64>,
    /// Cable force reference, N.
    pub force_ref: Vec<f64>,
    /// Measured cable tension, N.
    pub force_measured: Vec<f64>,
    /// Electrical power of the actuator, W.
    pub power: Vec<f64>,
    /// Supervisor state code.
    pub supervisor: Vec<u8>,
}

/// The column names of [`Series`] in CSV order, with units.
pub const SERIES_COLUMNS: [&str; 15] = [
    "t_s",
    "knee_flexion_deg",
    "tau_kf_nm",
    "tau_hat_nm",
    "e_gpr",
    "e_emg",
    "m_true",
    "v_gpr",
    "v_emg",
    "v_true",
    "p",
    "force_ref_n",
    "force_measured_n",
    "power_w",
    "supervisor",
];

impl Series {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether it has no rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Row `i` in [`SERIES_COLUMNS`] order, angles in degrees.
    pub fn row(&self, i: usize) -> [f64; 15] {
        [
            self.t[i],
            self.knee_flexion[i].to_degrees(),
            self.tau_kf[i],
            self.tau_hat[i],
            self.activation_gpr[i],
            self.activation_emg[i],
            self.activation_true[i],
            self.v_gpr[i],
            self.v_emg[i],
            self.v_true[i],
            self.p[i],
            self.force_ref[i],
            self.force_measured[i],
            self.power[i],
            f64::from(self.supervisor[i]),
        ]
    }

    /// Appends a row in [`SERIES_COLUMNS`] order (the inverse of [`Series::row`]); `None` when
    /// the supervisor code is not a byte.
    pub fn push_row(&mut self, row: &[f64; 15]) -> Option<()> {
        let supervisor = (0.0..=255.0).contains(&row[14]).then_some(row[14] as u8)?;
        let columns = [
            &mut self.t,
            &mut self.knee_flexion,
            &mut self.tau_kf,
            &mut self.tau_hat,
            &mut self.activation_gpr,
            &mut self.activation_emg,
            &mut self.activation_true,
            &mut self.v_gpr,
            &mut self.v_emg,
            &mut self.v_true,
            &mut self.p,
            &mut self.force_ref,
            &mut self.force_measured,
            &mut self.power,
        ];
        for (column, &v) in columns.into_iter().zip(row) {
            column.push(v);
        }
        if let Some(q) = self.knee_flexion.last_mut() {
            *q = q.to_radians();
        }
        self.supervisor.push(supervisor);
        Some(())
    }

    fn push(&mut self, r: &TickRecord, truth: Option<&exo_sim::Truth>) {
        self.t.push(r.time_ns as f64 * 1e-9);
        self.knee_flexion.push(r.knee_flexion);
        self.tau_kf.push(r.tau_kf);
        self.tau_hat.push(r.tau_hat);
        self.activation_gpr.push(r.activation);
        self.activation_true.push(truth.map_or(f64::NAN, |t| t.activation));
        self.v_gpr.push(r.fatigue);
        self.v_true.push(truth.map_or(f64::NAN, |t| t.fatigue));
        self.p.push(if r.tau_kf.abs() > 1.0 { r.tau_d / r.tau_kf } else { 0.0 });
        self.force_ref.push(r.force_ref);
        self.force_measured.push(r.force_measured);
        self.power.push(r.power);
        self.supervisor.push(r.supervisor);
    }
}

/// One motion cycle of a periodic trial, from one rising edge of the knee flexion to the next
/// (the last to the trial's end).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cycle {
    /// Its number, from 1.
    pub index: usize,
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
    /// Mean electrical power, W (Fig. 10).
    pub mean_power_w: f64,
    /// Peak measured cable tension, N (Fig. 9).
    pub peak_tension_n: f64,
    /// Controller's V at the end of the cycle.
    pub v_gpr_end: f64,
    /// The subject's true V at the end of the cycle.
    pub v_true_end: f64,
    /// Integral of E over the cycle's accumulation phases (E >= M_th), s.
    pub activation_integral_s: f64,
    /// Time in recovery (E < M_th), s.
    pub recovery_s: f64,
}

/// What the paper measures of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Simulated time, s.
    pub duration_s: f64,
    /// When the controller's V (V-GPR) reached 0.8, s.
    pub time_to_v08_gpr_s: Option<f64>,
    /// When V-EMG reached 0.8, s.
    pub time_to_v08_emg_s: Option<f64>,
    /// When the subject's true V reached 0.8, s.
    pub time_to_v08_true_s: Option<f64>,
    /// RMS of V-GPR - V-EMG over the trial (after the IMU calibration stance).
    pub v_gpr_emg_rms: f64,
    /// RMS of E - the normalised EMG envelope over the trial (after the stance).
    pub e_gpr_emg_rms: f64,
    /// Mean assistance level while the knee carries load (|tau_kf| > 1 N m).
    pub mean_p: f64,
    /// Mean measured tension, N.
    pub mean_tension_n: f64,
    /// Electrical energy, J.
    pub energy_j: f64,
    /// Mean electrical power, W.
    pub mean_power_w: f64,
    /// Motion cycles (periodic motions; empty for a held pose).
    pub cycles: Vec<Cycle>,
    /// The cycle-end V-GPR of eq 8's periodic steady state for this trial's mean cycle (see
    /// [`plateau`]); `None` for a held pose.
    pub v_plateau: Option<f64>,
    /// The `C_F` the controller ran with, s.
    pub c_f: f64,
    /// Wall-clock time of the run, s (not part of the result: it varies).
    #[serde(default)]
    pub wall_s: f64,
}

/// A finished trial.
#[derive(Debug, Clone)]
pub struct Trial {
    /// What ran.
    pub spec: TrialSpec,
    /// Its series.
    pub series: Series,
    /// Its measures.
    pub metrics: Metrics,
}

/// The base configuration every trial of an experiment starts from.
#[derive(Debug, Clone)]
pub struct Base {
    /// The validated configuration.
    pub config: Config,
    /// Its text (stored in logs; kept so a trial's log names it).
    pub text: String,
    /// The bundled model, when the configuration is the bundled default.
    pub embedded_model: Option<&'static str>,
}

impl Base {
    /// The bundled default configuration (S1, static squat, MFAC, the bundled S1 model).
    pub fn bundled() -> Result<Self, ExperimentError> {
        let config = Config::bundled_default().map_err(|e| ExperimentError::Config(e.to_string()))?;
        Ok(Self {
            config,
            text: exo_runtime::DEFAULT_CONFIG.to_owned(),
            embedded_model: Some(exo_runtime::DEFAULT_GPR_MODEL),
        })
    }

    /// The configuration in `path` (relative paths in it resolve against its folder).
    pub fn from_file(path: &std::path::Path) -> Result<Self, ExperimentError> {
        let (config, text) = Config::load_with_text(path).map_err(|e| match e {
            // These name the path already.
            exo_runtime::ConfigError::Read { .. } | exo_runtime::ConfigError::NotAConfigFile { .. } => {
                ExperimentError::Config(e.to_string())
            }
            e => ExperimentError::Config(format!("{}: {e}", path.display())),
        })?;
        Ok(Self { config, text, embedded_model: None })
    }

    /// The configuration `text`, its relative paths resolved against `base_dir` (a worker that
    /// was sent the text, not the file).
    pub fn from_text(text: &str, base_dir: &std::path::Path) -> Result<Self, ExperimentError> {
        let config = Config::from_toml_str(text, base_dir).map_err(|e| ExperimentError::Config(e.to_string()))?;
        Ok(Self { config, text: text.to_owned(), embedded_model: None })
    }
}

/// The configuration of `spec` on `base`, validated; `subject`, when given, replaces the
/// preset `spec.subject` names (a population's wearer).
pub fn trial_config(
    base: &Base,
    spec: &TrialSpec,
    model: &SubjectModel,
    subject: Option<&exo_sim::SubjectSpec>,
) -> Result<Config, ExperimentError> {
    let mut config = base.config.clone();
    let bad = |field: &str, value: &str| ExperimentError::Spec { field: field.to_owned(), value: value.to_owned() };
    let sim =
        config.sim.as_mut().ok_or_else(|| ExperimentError::Config("the configuration has no [sim] section".into()))?;
    sim.subject = match spec.subject.to_ascii_lowercase().as_str() {
        "s1" => SubjectChoice::S1,
        "s2" => SubjectChoice::S2,
        "s3" => SubjectChoice::S3,
        _ if subject.is_some() => SubjectChoice::Custom,
        other => return Err(bad("subject", other)),
    };
    sim.spec = subject.cloned();
    // A custom subject's body is checked from these.
    sim.height_m = subject.map(|s| s.body.height_m);
    sim.mass_kg = subject.map(|s| s.body.mass_kg);
    sim.motion = MotionKind::parse(&spec.motion).ok_or_else(|| bad("motion", &spec.motion))?;
    sim.seed = spec.seed;
    sim.pace = Pace::Fast;
    sim.faults.clear();
    config.law.law = spec.law.law();
    if let Some(w_r) = spec.w_r {
        config.law.mfac.w_r = w_r;
    }
    if let Some(path) = &model.gpr_model {
        config.subject.gpr_model = path.display().to_string();
    }
    if let Some(c_f) = model.c_f {
        config.subject.c_f = c_f;
    }
    config.run.duration_s = spec.duration_s;
    config.run.stop_at_fatigue = spec.stop_at_fatigue;
    config.logging.enabled = false;
    config.ipc.enabled = false;
    config.validate().map_err(|e| ExperimentError::Config(e.to_string()))?;
    Ok(config)
}

/// The duration of one pass of `motion` by `subject` (its plan's length), s.
pub fn motion_duration(motion: &str, subject: &str, seed: u64) -> Result<f64, ExperimentError> {
    let kind = MotionKind::parse(motion)
        .ok_or_else(|| ExperimentError::Spec { field: "motion".into(), value: motion.to_owned() })?;
    Ok(MotionPlan::new(kind, exo_sim::subject_stream_seed(subject, seed)).duration())
}

/// Runs `spec` on `base` with the controller `exo-controller` deploys, lock-step.
pub fn run_trial(base: &Base, spec: &TrialSpec, model: &SubjectModel) -> Result<Trial, ExperimentError> {
    run_trial_of(base, spec, model, None)
}

/// [`run_trial`] for `subject` in place of the preset `spec.subject` names.
pub fn run_trial_of(
    base: &Base,
    spec: &TrialSpec,
    model: &SubjectModel,
    subject: Option<&exo_sim::SubjectSpec>,
) -> Result<Trial, ExperimentError> {
    let config = trial_config(base, spec, model, subject)?;
    let started = std::time::Instant::now();
    let mut series = Series::default();
    let mut emg_raw: Vec<f64> = Vec::with_capacity((spec.duration_s * 1000.0).clamp(0.0, 4.0e6) as usize + 16);
    let mut emg_time_ns: Vec<u64> = Vec::with_capacity(emg_raw.capacity());
    let subject = config.sim.as_ref().map(|s| s.subject_spec());
    let embedded_model = if model.gpr_model.is_none() { base.embedded_model } else { None };
    let gpr_model = crate::model_cache::cached_model(&config, embedded_model)
        .map_err(|e| ExperimentError::Run { trial: describe(spec), reason: e.to_string() })?;
    let options = RunOptions {
        pace: Some(Pace::Fast),
        config_text: base.text.clone(),
        embedded_model,
        gpr_model: Some(gpr_model),
        no_log: true,
        ..RunOptions::default()
    };
    let summary =
        exo_runtime::run_lock_step_observed(&config, &options, &mut |r, truth| series.push(r, truth), &mut |truth| {
            emg_raw.push(truth.emg_uv);
            emg_time_ns.push((truth.time * 1e9).round() as u64);
        })
        .map_err(|e| ExperimentError::Run { trial: describe(spec), reason: e.to_string() })?;
    // A session the supervisor ended is not the experiment's trial: its numbers would mix the
    // law with the fault response.
    if summary.faults != 0 {
        let names: Vec<&str> = exo_record::fault::names(summary.faults).collect();
        return Err(ExperimentError::Run {
            trial: describe(spec),
            reason: format!(
                "the session ended in the fault state after {:.1} s (faults {:#x}: {})",
                summary.sim_time_s,
                summary.faults,
                names.join(", ")
            ),
        });
    }
    let subject = subject.ok_or_else(|| ExperimentError::Config("the configuration has no [sim] section".into()))?;
    // V-EMG: the recorded EMG through the paper's processing, then the controller's eq 8.
    let reference = EmgReference::of(&subject, spec.seed)?;
    let activation_emg = reference.activation_at(&emg_raw, &emg_time_ns, &series.t)?;
    let params = FatigueParams::new(config.subject.c_f, config.subject.recovery_rate, config.subject.m_th)
        .map_err(|e| ExperimentError::Config(e.to_string()))?;
    series.v_emg = fatigue_of(&activation_emg, &series.t, params, &series.v_gpr)?;
    series.activation_emg = activation_emg;
    let energy_j = summary.energy_j.unwrap_or(f64::NAN);
    let metrics = measure(&series, params, energy_j, started.elapsed().as_secs_f64());
    Ok(Trial { spec: spec.clone(), series, metrics })
}

/// `s1 mfac static_squat seed 0`.
pub fn describe(spec: &TrialSpec) -> String {
    let w = spec.w_r.map(|w| format!(" w_r {w}")).unwrap_or_default();
    format!("{} {} {}{w} seed {}", spec.subject, spec.law.label(), spec.motion, spec.seed)
}

/// Eq 8 over an activation series `e` sampled at `t`, starting where the controller's V starts
/// (0 after the calibration) and running only while the controller's V runs (its first
/// non-zero step; the stance before it is the IMU calibration).
fn fatigue_of(e: &[f64], t: &[f64], params: FatigueParams, v_ctl: &[f64]) -> Result<Vec<f64>, ExperimentError> {
    let mut model = FatigueModel::new(params);
    let mut out = Vec::with_capacity(e.len());
    let start = first_running(v_ctl);
    for i in 0..e.len() {
        if i <= start || i == 0 {
            out.push(0.0);
            continue;
        }
        let dt = t[i] - t[i - 1];
        let v = model.step(e[i].clamp(0.0, 1.0), dt).map_err(|err| ExperimentError::Config(err.to_string()))?;
        out.push(v);
    }
    Ok(out)
}

/// The index of the last sample before the controller's V first moves (0 if it never does).
fn first_running(v: &[f64]) -> usize {
    v.iter().position(|&x| x > 0.0).map_or(0, |i| i.saturating_sub(1))
}

/// The first time `v` reaches `level`, linearly interpolated between ticks.
pub fn time_to(t: &[f64], v: &[f64], level: f64) -> Option<f64> {
    let i = v.iter().position(|&x| x >= level)?;
    if i == 0 {
        return Some(t[0]);
    }
    let (v0, v1) = (v[i - 1], v[i]);
    let f = if v1 > v0 { (level - v0) / (v1 - v0) } else { 1.0 };
    Some(t[i - 1] + f * (t[i] - t[i - 1]))
}

/// RMS of `a - b` over samples from `from` on.
fn rms_difference(a: &[f64], b: &[f64], from: usize) -> f64 {
    let n = a.len().min(b.len());
    if from >= n {
        return f64::NAN;
    }
    let s: f64 = (from..n).map(|i| (a[i] - b[i]).powi(2)).sum();
    (s / (n - from) as f64).sqrt()
}

/// The rising edges of the knee flexion through [`CYCLE_EDGE_FLEXION`], with hysteresis.
pub fn cycle_starts(flexion: &[f64]) -> Vec<usize> {
    let mut starts = Vec::new();
    let mut armed = true;
    for (i, &q) in flexion.iter().enumerate() {
        if armed && q >= CYCLE_EDGE_FLEXION {
            starts.push(i);
            armed = false;
        } else if !armed && q < CYCLE_EDGE_FLEXION - CYCLE_EDGE_HYSTERESIS {
            armed = true;
        }
    }
    starts
}

/// The measures of a series.
pub fn measure(s: &Series, params: FatigueParams, energy_j: f64, wall_s: f64) -> Metrics {
    let n = s.len();
    let start = first_running(&s.v_gpr);
    let loaded: Vec<usize> = (0..n).filter(|&i| s.tau_kf[i].abs() > 1.0).collect();
    let mean = |idx: &[usize], x: &[f64]| {
        if idx.is_empty() { 0.0 } else { idx.iter().map(|&i| x[i]).sum::<f64>() / idx.len() as f64 }
    };
    let all: Vec<usize> = (0..n).collect();
    let edges = cycle_starts(&s.knee_flexion);
    let mut cycles = Vec::new();
    // Cycle k runs from a rising edge up to the sample before the next one (half-open), so the
    // rest phase before the next squat belongs to the cycle it follows.
    // A held squat has a single edge and no cycles.
    if edges.len() > 1 {
        // The last cycle has no next edge: it gets the median length of the others, so a trial
        // that ends early or late does not change its mean.
        let mut lengths: Vec<usize> = edges.windows(2).map(|w| w[1] - w[0]).collect();
        lengths.sort_unstable();
        let median = lengths[lengths.len() / 2];
        for (k, &a) in edges.iter().enumerate() {
            let b = edges.get(k + 1).copied().unwrap_or((a + median).min(n));
            let idx: Vec<usize> = (a..b).collect();
            let (mut integral, mut recovery) = (0.0, 0.0);
            for i in (a.max(1)..b).filter(|&i| i > start) {
                let dt = s.t[i] - s.t[i - 1];
                if s.activation_gpr[i] >= params.m_th() {
                    integral += s.activation_gpr[i] * dt;
                } else {
                    recovery += dt;
                }
            }
            cycles.push(Cycle {
                index: k + 1,
                start_s: s.t[a],
                end_s: s.t[b - 1],
                mean_power_w: mean(&idx, &s.power),
                peak_tension_n: idx.iter().map(|&i| s.force_measured[i]).fold(f64::NEG_INFINITY, f64::max),
                v_gpr_end: s.v_gpr[b - 1],
                v_true_end: s.v_true[b - 1],
                activation_integral_s: integral,
                recovery_s: recovery,
            });
        }
    }
    let duration_s = s.t.last().copied().unwrap_or(0.0);
    Metrics {
        duration_s,
        time_to_v08_gpr_s: time_to(&s.t, &s.v_gpr, PAPER_FATIGUE_STOP),
        time_to_v08_emg_s: time_to(&s.t, &s.v_emg, PAPER_FATIGUE_STOP),
        time_to_v08_true_s: time_to(&s.t, &s.v_true, PAPER_FATIGUE_STOP),
        v_gpr_emg_rms: rms_difference(&s.v_gpr, &s.v_emg, start),
        e_gpr_emg_rms: rms_difference(&s.activation_gpr, &s.activation_emg, start),
        mean_p: mean(&loaded, &s.p),
        mean_tension_n: mean(&all, &s.force_measured),
        energy_j,
        mean_power_w: mean(&all, &s.power),
        v_plateau: plateau(&cycles, params),
        cycles,
        c_f: params.c_f(),
        wall_s,
    }
}

/// The cycle-end V of eq 8's periodic steady state for the mean of `cycles`: a cycle that
/// integrates `A = int E dt` while accumulating and spends `t_r` recovering multiplies `1 - V`
/// by `a = exp(-A / C_F)` and then `V` by `b = exp(-R t_r / C_F)`, so the V a cycle ends with
/// converges to `V_0 = b (1 - a) / (1 - a b)` (exact when each cycle accumulates before it
/// recovers). The periodic trials' V levels off there, whatever the law does next.
pub fn plateau(cycles: &[Cycle], params: FatigueParams) -> Option<f64> {
    if cycles.is_empty() {
        return None;
    }
    let n = cycles.len() as f64;
    let integral = cycles.iter().map(|c| c.activation_integral_s).sum::<f64>() / n;
    let recovery = cycles.iter().map(|c| c.recovery_s).sum::<f64>() / n;
    let a = (-integral / params.c_f()).exp();
    let b = (-params.r() * recovery / params.c_f()).exp();
    Some(b * (1.0 - a) / (1.0 - a * b))
}
