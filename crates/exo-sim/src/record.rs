//! Training recordings (Sec. III-A of the MFAC paper) in the format of
//! `docs/recording-format.md` (`exo-recording`, version 1), which `exo-train` reads.
//!
//! The subject performs M1-M4 without the device, as in the paper. Each motion is its own run
//! (its own seed stream), processed as the lab does it: the IMUs are zeroed on the upright
//! stance at the start, then at 200 Hz the knee flexion angle comes from the IMUs (eq 1) and the
//! knee torque from the FT sensors (eq 3), read through the device traits and processed offline
//! by exo-core's [`ImuJointEstimator`] and [`KneeTorquePipeline`] (no device, so no control
//! loop: the same processing a lab applies to its recorded sensors), while the raw EMG is
//! sampled at 1000 Hz. An MVC trial (`MVC_emg.csv`: rest, ramp to full
//! activation, hold, relax) gives the MVC; the rest baseline is the mean envelope of a relaxed
//! trial, processed with the chain of Fig. 5 ([`exo_core::signal`]).
//!
//! Files: `meta.json`, `M1_emg.csv` ... `M4_emg.csv`, `M1_knee.csv` ... `M4_knee.csv`,
//! `MVC_emg.csv`, and with `truth` also `M1_truth.csv` ... (the simulator's hidden truth at the
//! knee rate: true activation, fatigue, knee angle and torque; not part of the format, ignored
//! by readers). EMG is written in uV with 0.1 uV resolution, angles in rad to 1e-5, torques to
//! 1 mN m: about 4 MB for the default recording.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use core::time::Duration;

use exo_core::imu::{EulerYpr, ImuError, ImuJointEstimator, ImuLayout};
use exo_core::pipeline::{KneeState, KneeTorquePipeline, PipelineConfig, PipelineError, PipelineInput};
use exo_core::signal::{Band, MvcNormalization, Phase, RestSubtraction, butter, envelope, sosfilt};
use exo_hal::{Clock, OrientationSensor, WrenchSensor};

use crate::motion::{CALIBRATION_STANCE_S, MotionKind};
use crate::rng::{Rng, splitmix64};
use crate::sensors::EmgSynth;
use crate::subject::SubjectSpec;
use crate::{DT, SimConfig, SimDevices, SimError, Simulator};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The simulation.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The IMU estimator (layout or calibration).
    #[error("IMU joint estimator: {0}")]
    Imu(#[from] ImuError),
    /// The knee pipeline.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A sensor failed during the upright calibration.
    #[error("calibration: {0}")]
    Calibration(crate::SimDeviceError),
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The EMG processing of the rest trial.
    #[error("rest baseline: {0}")]
    Signal(#[from] exo_core::signal::SignalError),
    /// An endurance level that cannot be recorded.
    #[error("endurance level {level}: {reason}")]
    Level {
        /// The level.
        level: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The subject did not exhaust within the longest trial (a level below the fatigue
    /// threshold `M_th` never fatigues, eq 8).
    #[error(
        "endurance level {level}: the subject did not exhaust within {seconds} s (true V {v:.3}); is the level below M_th?"
    )]
    NotExhausted {
        /// The level.
        level: f64,
        /// The longest hold, s.
        seconds: f64,
        /// The true fatigue index reached.
        v: f64,
    },
    /// The written trial shows no usable hold.
    #[error("endurance trial {trial}: {source}")]
    Hold {
        /// The trial id.
        trial: String,
        /// Why.
        source: HoldError,
    },
}

/// What to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// The run's seed (each motion derives its own).
    pub seed: u64,
    /// Also write the hidden truth per motion.
    pub truth: bool,
    /// The motions (default M1-M4).
    pub motions: Vec<MotionKind>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self { seed: 0, truth: false, motions: MotionKind::TRAINING.to_vec() }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    /// The folder.
    pub folder: PathBuf,
    /// Per motion: id, duration (s), knee samples, EMG samples.
    pub motions: Vec<(String, f64, usize, usize)>,
    /// Total bytes written.
    pub bytes: u64,
}

/// The file id of a motion (`M1` ... for the training patterns).
pub fn motion_file_id(kind: MotionKind) -> String {
    kind.id().to_ascii_uppercase()
}

struct Csv {
    path: PathBuf,
    out: BufWriter<File>,
    bytes: u64,
    /// The line being formatted, reused: a recording is millions of lines.
    line: String,
}

impl Csv {
    fn create(folder: &Path, name: &str, header: &str) -> Result<Self, RecordError> {
        let path = folder.join(name);
        let file = File::create(&path).map_err(|source| RecordError::Io { path: path.clone(), source })?;
        let mut csv = Self { path, out: BufWriter::new(file), bytes: 0, line: String::with_capacity(64) };
        csv.line(format_args!("{header}"))?;
        Ok(csv)
    }

    fn line(&mut self, args: std::fmt::Arguments<'_>) -> Result<(), RecordError> {
        self.line.clear();
        std::fmt::write(&mut self.line, args).map_err(|_| RecordError::Io {
            path: self.path.clone(),
            source: std::io::Error::other("formatting failed"),
        })?;
        self.end_line()
    }

    /// A line of numbers, each `(value, decimals)` written as `{value:.decimals$}` writes it.
    fn numbers(&mut self, fields: &[(f64, usize)]) -> Result<(), RecordError> {
        self.line.clear();
        for (i, &(value, decimals)) in fields.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            crate::decimal::push_fixed(&mut self.line, value, decimals);
        }
        self.end_line()
    }

    /// Ends the line being formatted and writes it.
    fn end_line(&mut self) -> Result<(), RecordError> {
        self.line.push('\n');
        self.bytes += self.line.len() as u64;
        self.out.write_all(self.line.as_bytes()).map_err(|source| RecordError::Io { path: self.path.clone(), source })
    }

    fn finish(mut self) -> Result<u64, RecordError> {
        self.out.flush().map_err(|source| RecordError::Io { path: self.path.clone(), source })?;
        Ok(self.bytes)
    }
}

/// Activation of the MVC trial at time `t`: 1 s relaxed, 1 s ramp, 2 s at full activation,
/// 1 s relaxing, 1 s relaxed.
fn mvc_profile(t: f64) -> f64 {
    match t {
        t if t < 1.0 => 0.0,
        t if t < 2.0 => t - 1.0,
        t if t < 4.0 => 1.0,
        t if t < 5.0 => 5.0 - t,
        _ => 0.0,
    }
}

const MVC_TRIAL_S: f64 = 6.0;
/// Knee samples every 5 ms (200 Hz, the rate of the IMUs and FT sensors).
pub const KNEE_DIVISOR: u32 = 5;
/// A reading older than this is not used (a sample is published every 5 ms).
const MAX_AGE: Duration = Duration::from_millis(20);

/// The lab's offline processing of the recorded sensors: IMUs -> q and gravity (eq 1), shoe
/// wrenches -> knee torque (eq 3), with exo-core's estimator and pipeline. The device is not
/// worn: no cable force. A device that is worn runs the controller's own tick instead.
#[derive(Debug)]
pub struct OfflineSensing {
    devices: SimDevices,
    estimator: ImuJointEstimator,
    pipeline: KneeTorquePipeline,
    q: [f64; crate::body::NQ],
}

impl OfflineSensing {
    /// Builds the processing on the subject's model and zeroes the IMUs on the plan's upright
    /// stance (samples from 0.2 s to 0.1 s before its end), stepping `sim` through it.
    pub fn calibrated(sim: &mut Simulator) -> Result<Self, RecordError> {
        let model = sim.model().clone();
        let mut estimator = ImuJointEstimator::new(&model, &ImuLayout::exo_muscle())?;
        let config = PipelineConfig { moment_arm: sim.config().moment_arm, ..PipelineConfig::default() };
        let pipeline = KneeTorquePipeline::new(model, &config)?;
        let mut devices = sim.devices();
        let mut samples: Vec<[EulerYpr; 4]> = Vec::new();
        while sim.truth().time < CALIBRATION_STANCE_S - 0.1 {
            let truth = sim.step()?;
            if truth.sensors_sampled && truth.time >= 0.2 {
                let mut reading = [EulerYpr::default(); 4];
                for (r, imu) in reading.iter_mut().zip(devices.imus.iter_mut()) {
                    *r = imu.read_orientation().map_err(RecordError::Calibration)?.value;
                }
                samples.push(reading);
            }
        }
        estimator.calibrate_average(&samples)?;
        Ok(Self { devices, estimator, pipeline, q: [0.0; crate::body::NQ] })
    }

    /// The knee state of the latest samples; `None` when a reading is missing or stale.
    pub fn sense(&mut self) -> Option<KneeState> {
        let now = self.devices.clock.now();
        let mut readings = [EulerYpr::default(); 4];
        for (r, imu) in readings.iter_mut().zip(self.devices.imus.iter_mut()) {
            *r = imu.read_fresh(now, MAX_AGE).ok()?.value;
        }
        let gravity_base = self.estimator.estimate(&readings, &mut self.q).ok()?;
        let wrench_front = self.devices.wrench_front.read_fresh(now, MAX_AGE).ok()?.value;
        let wrench_rear = self.devices.wrench_rear.read_fresh(now, MAX_AGE).ok()?.value;
        let input = PipelineInput { q: &self.q, gravity_base, wrench_front, wrench_rear, cable_force: 0.0 };
        self.pipeline.evaluate(&input).ok()
    }
}
const REST_TRIAL_S: f64 = 6.0;

/// The envelope of Fig. 5 as `exo-train` computes it (band-pass N = 4 causal, rectify, 1 Hz
/// N = 2 zero phase).
pub fn training_envelope(emg: &[f64], fs: f64) -> Result<Vec<f64>, exo_core::signal::SignalError> {
    let band = butter(4, Band::BandPass(20.0, 450.0), Some(fs))?;
    let low = butter(2, Band::LowPass(1.0), Some(fs))?;
    envelope(&sosfilt(&band, emg)?, &low, Phase::Zero)
}

/// Eq 7 as the MFAC pipeline applies it to an envelope: divided by the MVC level after the
/// rest baseline is taken off in power ([`RestSubtraction::Power`]: the electrode noise adds to
/// the muscle's signal in power), clamped to [0, 1]. `exo-train` normalises the same way.
pub fn emg_normalization(mvc: f64, rest: f64) -> Result<MvcNormalization, exo_core::signal::SignalError> {
    MvcNormalization::with_subtraction(mvc, rest, true, RestSubtraction::Power)
}

/// A subject's MVC and rest trials, as a lab records them before a session: the raw EMG of the
/// MVC trial (1 kHz, rounded to the 0.1 uV `MVC_emg.csv` holds) and the mean envelope of a
/// relaxed trial. Eq 7 normalises by the MVC trial's maximum envelope and this rest level.
#[derive(Debug, Clone, PartialEq)]
pub struct MvcTrials {
    /// The raw EMG of the MVC trial, uV at 1 kHz (as written to `MVC_emg.csv`).
    pub samples: Vec<f64>,
    /// The mean envelope of the relaxed trial, uV.
    pub rest: f64,
}

impl MvcTrials {
    /// The trials of `subject`'s EMG for `seed` (their own stream of it).
    pub fn of(subject: &SubjectSpec, seed: u64) -> Result<Self, exo_core::signal::SignalError> {
        let p = &subject.physiology;
        let mut synth = EmgSynth::new(p.emg_rms_at_mvc_uv, p.emg_baseline_uv, 1.0 / DT, Rng::stream(subject.stream_seed(seed), 0x3c_0001))?;
        let n_mvc = (MVC_TRIAL_S / DT).round() as usize;
        // What the file holds, so that the MVC computed from these is the reader's.
        let samples = (0..n_mvc).map(|k| (synth.sample(mvc_profile(k as f64 * DT)) * 10.0).round() / 10.0).collect();
        let rest_samples: Vec<f64> = (0..(REST_TRIAL_S / DT).round() as usize).map(|_| synth.sample(0.0)).collect();
        let env = training_envelope(&rest_samples, 1.0 / DT)?;
        let middle = &env[env.len() / 4..3 * env.len() / 4];
        let rest = middle.iter().sum::<f64>() / middle.len().max(1) as f64;
        Ok(Self { samples, rest })
    }

    /// The MVC level: the maximum envelope of the MVC trial, uV.
    pub fn mvc(&self) -> Result<f64, exo_core::signal::SignalError> {
        Ok(training_envelope(&self.samples, 1.0 / DT)?.into_iter().fold(f64::NEG_INFINITY, f64::max))
    }
}

/// Writes `MVC_emg.csv` (the MVC trial of [`mvc_profile`]) and records a relaxed trial of the
/// same subject's EMG; returns the bytes written and both trials.
fn mvc_and_rest_trials(subject: &SubjectSpec, folder: &Path, seed: u64) -> Result<(u64, MvcTrials), RecordError> {
    let trials = MvcTrials::of(subject, seed)?;
    let mut mvc = Csv::create(folder, "MVC_emg.csv", "t,emg")?;
    for (k, x) in trials.samples.iter().enumerate() {
        mvc.numbers(&[(k as f64 * DT, 3), (*x, 1)])?;
    }
    Ok((mvc.finish()?, trials))
}

/// Writes the recording of `subject` into `folder` (created if missing).
pub fn record(
    subject: &SubjectSpec,
    template_urdf: &str,
    folder: &Path,
    options: &RecordOptions,
) -> Result<RecordSummary, RecordError> {
    std::fs::create_dir_all(folder).map_err(|source| RecordError::Io { path: folder.to_path_buf(), source })?;
    let mut summary = RecordSummary { folder: folder.to_path_buf(), motions: Vec::new(), bytes: 0 };
    let mut seeds = options.seed;
    let mut descriptions = Vec::new();
    let mut knee_rate = 0.0;
    for &kind in &options.motions {
        let seed = splitmix64(&mut seeds);
        let mut config = SimConfig::new(subject.clone(), template_urdf, kind);
        config.seed = seed;
        knee_rate = 1.0 / (DT * f64::from(config.sensor_divisor));
        let mut sim = Simulator::new(config)?;
        let mut sensing = OfflineSensing::calibrated(&mut sim)?;
        let id = motion_file_id(kind);
        let mut emg = Csv::create(folder, &format!("{id}_emg.csv"), "t,emg")?;
        let mut knee = Csv::create(folder, &format!("{id}_knee.csv"), "t,knee_angle,knee_torque,knee_internal_torque")?;
        let mut truth_csv = if options.truth {
            Some(Csv::create(folder, &format!("{id}_truth.csv"), "t,activation,fatigue,knee_angle,knee_torque")?)
        } else {
            None
        };
        let (mut n_emg, mut n_knee) = (0, 0);
        let mut first_emg = None;
        // Both files start where the calibration hands over (t = 0.9 s). The knee is sampled
        // every sensor period, just before the step, on the samples published by the last one.
        while !sim.finished() {
            let time = sim.truth().time;
            let step = (time / DT).round() as u64;
            let sensed = if step.is_multiple_of(u64::from(KNEE_DIVISOR)) { sensing.sense() } else { None };
            let truth = *sim.step()?;
            emg.numbers(&[(truth.time, 3), (truth.emg_uv, 1)])?;
            n_emg += 1;
            let first_emg = *first_emg.get_or_insert(truth.time);
            if truth.sensors_sampled
                && let Some(t) = &mut truth_csv
            {
                t.numbers(&[
                    (truth.time, 3),
                    (truth.activation, 5),
                    (truth.fatigue, 5),
                    (truth.body.knee.flexion, 5),
                    (truth.body.knee.tau_kf, 3),
                ])?;
            }
            // Knee samples lie within the EMG's time span.
            if let Some(k) = sensed.filter(|_| time >= first_emg) {
                knee.numbers(&[(time, 3), (k.flexion, 5), (k.tau_kf, 3), (k.tau_hat, 3)])?;
                n_knee += 1;
            }
        }
        summary.bytes += emg.finish()? + knee.finish()?;
        if let Some(t) = truth_csv {
            summary.bytes += t.finish()?;
        }
        summary.motions.push((id.clone(), sim.truth().time - CALIBRATION_STANCE_S, n_knee, n_emg));
        descriptions.push((id, kind.description()));
    }

    let (bytes, mvc) = mvc_and_rest_trials(subject, folder, options.seed)?;
    summary.bytes += bytes;
    let rest = mvc.rest;

    let motions: Vec<serde_json::Value> =
        descriptions.iter().map(|(id, d)| serde_json::json!({"id": id, "description": d})).collect();
    let notes = serde_json::json!(format!(
        "simulated by exo-sim (exo sim record), seed {}; device not worn; knee angle and torque from the simulated IMUs and FT sensors through eqs 1 and 3",
        options.seed
    ));
    let meta =
        RecordingMeta { subject, emg_rate: 1.0 / DT, rest: (rest * 1e3).round() / 1e3, knee_rate, motions, notes };
    summary.bytes += write_meta(folder, &meta)?;
    Ok(summary)
}

/// What `meta.json` says of a recording (docs/recording-format.md).
struct RecordingMeta<'a> {
    subject: &'a SubjectSpec,
    emg_rate: f64,
    rest: f64,
    knee_rate: f64,
    motions: Vec<serde_json::Value>,
    notes: serde_json::Value,
}

/// Writes `folder/meta.json`; returns its size.
fn write_meta(folder: &Path, m: &RecordingMeta<'_>) -> Result<u64, RecordError> {
    let s = m.subject;
    let meta = serde_json::json!({
        "format": "exo-recording",
        "format_version": 1,
        "subject": {"id": s.id, "height_m": s.body.height_m, "mass_kg": s.body.mass_kg},
        "emg": {
            "muscle": "vastus_lateralis",
            "unit": "uV",
            "sample_rate_hz": m.emg_rate,
            "mvc_trial": "MVC_emg.csv",
            "rest": m.rest,
        },
        "knee": {"sample_rate_hz": m.knee_rate, "angle_unit": "rad", "torque_unit": "N*m"},
        "motions": m.motions,
        "notes": m.notes,
    });
    let text = serde_json::to_string_pretty(&meta).map_err(|e| RecordError::Io {
        path: folder.join("meta.json"),
        source: std::io::Error::other(e.to_string()),
    })? + "\n";
    let meta_path = folder.join("meta.json");
    std::fs::write(&meta_path, &text).map_err(|source| RecordError::Io { path: meta_path, source })?;
    Ok(text.len() as u64)
}

// ---------------------------------------------------------------------------------------------
// Endurance trials (eq 10)
// ---------------------------------------------------------------------------------------------

/// The paper's endurance levels `M_ref` (Sec. II-B): 0.2, 0.5 and 0.7 of the MVC's normalised EMG.
pub const PAPER_ENDURANCE_LEVELS: [f64; 3] = [0.2, 0.5, 0.7];

/// Knee flexion of the endurance task (seated isometric knee extension on a dynamometer), degrees.
pub const ENDURANCE_FLEXION_DEG: f64 = 60.0;

/// Relaxed before the contraction, s.
const ENDURANCE_REST_BEFORE_S: f64 = 3.0;
/// The subject ramps the contraction up to the level over this, s.
const ENDURANCE_RAMP_S: f64 = 2.0;
/// ... and lets go over this at exhaustion, s.
const ENDURANCE_RELEASE_S: f64 = 0.5;
/// Relaxed after letting go, s.
const ENDURANCE_REST_AFTER_S: f64 = 4.0;
/// A trial stops here even if the subject has not exhausted, s.
pub const ENDURANCE_MAX_HOLD_S: f64 = 1800.0;
/// Gain of the subject's correction on the displayed EMG, 1/s (visual tracking corrects within
/// about a second; faster would chase the display's own ripple).
const ENDURANCE_FEEDBACK_GAIN: f64 = 1.0;
/// The hold's edges are where the normalised envelope crosses this fraction of the level: the
/// half-way point of a linear ramp, so the ramps count by their activation integral.
pub const HOLD_EDGE_FRACTION: f64 = 0.5;
/// The mean level is taken from this long after the hold's start ...
const HOLD_SETTLE_S: f64 = 2.0;
/// ... to this long before its end (the envelope's 1 Hz filter smears the edges), s.
const HOLD_TAIL_S: f64 = 1.0;
/// The file of the trial table.
pub const ENDURANCE_TABLE: &str = "endurance.csv";
/// The header of [`ENDURANCE_TABLE`].
pub const ENDURANCE_TABLE_HEADER: &str = "trial,level,m_ref,hold_start,hold_end,t_end";

/// What an endurance recording holds.
#[derive(Debug, Clone, PartialEq)]
pub struct EnduranceOptions {
    /// The run's seed (each trial derives its own).
    pub seed: u64,
    /// The instructed levels of normalised EMG, each in (0, 1] (default: the paper's).
    pub levels: Vec<f64>,
    /// Also write the hidden truth per trial (`<id>_truth.csv`).
    pub truth: bool,
}

impl Default for EnduranceOptions {
    fn default() -> Self {
        Self { seed: 0, levels: PAPER_ENDURANCE_LEVELS.to_vec(), truth: false }
    }
}

/// One trial of an endurance recording.
#[derive(Debug, Clone, PartialEq)]
pub struct EnduranceTrial {
    /// Trial id (`E020` for level 0.2), the stem of its files.
    pub id: String,
    /// The instructed level.
    pub level: f64,
    /// What the recording shows ([`measure_hold`] on its normalised EMG envelope).
    pub measured: Hold,
    /// The simulator's truth: the time from the start of the contraction to exhaustion, s.
    pub true_hold_s: f64,
    /// The simulator's truth: the mean true activation while holding.
    pub true_activation: f64,
}

/// What [`record_endurance`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct EnduranceSummary {
    /// The folder.
    pub folder: PathBuf,
    /// The MVC of eq 7 (max envelope of the MVC trial), uV.
    pub mvc: f64,
    /// The rest envelope, uV.
    pub rest: f64,
    /// The trials.
    pub trials: Vec<EnduranceTrial>,
    /// Total bytes written.
    pub bytes: u64,
}

/// A held contraction as the normalised EMG envelope shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// First rise of the envelope through [`HOLD_EDGE_FRACTION`] of the level, s.
    pub start: f64,
    /// Its last fall through it, s: when the subject could no longer hold the level.
    pub end: f64,
    /// The mean normalised envelope over the hold without its edges: the trial's `M_ref`.
    pub m_ref: f64,
}

impl Hold {
    /// The endurance time `T_end` of eq 10, s.
    pub fn t_end(&self) -> f64 {
        self.end - self.start
    }
}

/// Why a hold could not be found in a trial's envelope.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum HoldError {
    /// The level is not in (0, 1].
    #[error("level must be in (0, 1], got {level}")]
    Level {
        /// The level.
        level: f64,
    },
    /// Time and envelope differ in length or are empty.
    #[error("time ({t}) and envelope ({m}) must have the same, non-zero number of samples")]
    Lengths {
        /// Time samples.
        t: usize,
        /// Envelope samples.
        m: usize,
    },
    /// The envelope never reaches the edge fraction of the level.
    #[error("the normalised EMG never reaches {edge:.3} (half the level {level}): no contraction")]
    NoContraction {
        /// The level.
        level: f64,
        /// The edge threshold.
        edge: f64,
    },
    /// The envelope is still above the edge at the end: the recording stops before the subject
    /// let go.
    #[error("the normalised EMG is still above {edge:.3} at the end of the recording: the subject did not let go")]
    NotReleased {
        /// The edge threshold.
        edge: f64,
    },
    /// The hold is too short to take its level.
    #[error("the hold lasts {seconds:.2} s, shorter than the {min} s needed to take its level")]
    TooShort {
        /// Its length, s.
        seconds: f64,
        /// The shortest usable, s.
        min: f64,
    },
}

/// The hold of one endurance trial in its normalised EMG envelope `m` (eq 7) at times `t`: from
/// the first rise through [`HOLD_EDGE_FRACTION`] of `level` to the last fall through it, its
/// level the mean envelope from 2 s after the start to 1 s before the end.
pub fn measure_hold(t: &[f64], m: &[f64], level: f64) -> Result<Hold, HoldError> {
    if !(level > 0.0 && level <= 1.0) {
        return Err(HoldError::Level { level });
    }
    if t.len() != m.len() || t.is_empty() {
        return Err(HoldError::Lengths { t: t.len(), m: m.len() });
    }
    let edge = HOLD_EDGE_FRACTION * level;
    let first = m.iter().position(|&x| x >= edge).ok_or(HoldError::NoContraction { level, edge })?;
    let last = m.iter().rposition(|&x| x >= edge).ok_or(HoldError::NoContraction { level, edge })?;
    if last + 1 >= m.len() {
        return Err(HoldError::NotReleased { edge });
    }
    // Crossing times by linear interpolation between the samples either side.
    let cross = |i: usize, j: usize| {
        let (a, b) = (m[i], m[j]);
        let f = if (b - a).abs() > 0.0 { ((edge - a) / (b - a)).clamp(0.0, 1.0) } else { 0.0 };
        t[i] + f * (t[j] - t[i])
    };
    let start = if first == 0 { t[0] } else { cross(first - 1, first) };
    let end = cross(last, last + 1);
    let (from, to) = (start + HOLD_SETTLE_S, end - HOLD_TAIL_S);
    let min = HOLD_SETTLE_S + HOLD_TAIL_S + 1.0;
    if end - start < min {
        return Err(HoldError::TooShort { seconds: end - start, min });
    }
    let (mut sum, mut n) = (0.0, 0usize);
    for (&ti, &mi) in t.iter().zip(m) {
        if ti >= from && ti <= to {
            sum += mi;
            n += 1;
        }
    }
    if n == 0 {
        return Err(HoldError::TooShort { seconds: end - start, min });
    }
    Ok(Hold { start, end, m_ref: sum / n as f64 })
}

/// The file id of an endurance trial at `level` (`E020` for 0.2).
pub fn endurance_trial_id(level: f64) -> String {
    format!("E{:03}", (level * 100.0).round() as i64)
}

/// The online display of the normalised EMG the subject watches: the chain of Fig. 5, causal
/// (a display cannot look ahead), normalised by the MVC measured before (eq 7).
struct EmgDisplay {
    band: exo_core::signal::SosFilter,
    low: exo_core::signal::SosFilter,
    norm: MvcNormalization,
}

impl EmgDisplay {
    fn new(fs: f64, mvc: f64, rest: f64) -> Result<Self, RecordError> {
        let band = butter(4, Band::BandPass(20.0, 450.0), Some(fs))?;
        let low = butter(2, Band::LowPass(1.0), Some(fs))?;
        // Unclamped: the subject sees how far above or below the level the display is.
        let norm = emg_normalization(mvc, rest)?.with_clamp(false);
        Ok(Self {
            band: exo_core::signal::SosFilter::new(&band),
            low: exo_core::signal::SosFilter::new(&low),
            norm,
        })
    }

    fn step(&mut self, emg: f64) -> f64 {
        let x = self.band.step(emg).unwrap_or(0.0).abs();
        let e = self.low.step(x).unwrap_or(0.0);
        self.norm.apply(e)
    }
}

/// Writes an endurance recording of `subject` into `folder` (created if missing): one trial
/// per level, in the format of `docs/recording-format.md` (each trial a motion of `meta.json`
/// with `<id>_emg.csv` and `<id>_knee.csv`), the MVC trial, and [`ENDURANCE_TABLE`] with each
/// trial's level, `M_ref` and `T_end` as [`measure_hold`] measures them from the written EMG.
///
/// The task is a seated isometric knee extension at [`ENDURANCE_FLEXION_DEG`] (the knee data
/// are the dynamometer's, gravity-corrected: the internal knee torque the activation produces,
/// [`crate::ActivationMap::isometric_torque`]). The subject watches the normalised EMG online
/// ([`EmgDisplay`]) and holds it at the level: 3 s relaxed, a 2 s ramp, then a correction of
/// the drive on the displayed error (gain 1/s) against the physiological fluctuation `n(t)` of
/// the subject. The true fatigue index follows eq 8 with the subject's own parameters, driven by
/// the true activation.
///
/// Exhaustion: the subject lets go (0.5 s, then 4 s relaxed) when the true fatigue index reaches
/// 0.993. The simulated muscle *is* eq 8, and the paper's own reading of eq 8 at exhaustion is
/// `V(T_end) = 0.993` ("a fully developed muscle fatigue state", Sec. II-B): the simulator takes
/// that assumption as the subject's physiology, so the trial tests what the lab measures (the
/// normalised EMG level and the endurance time), not the assumption. A real muscle's endurance
/// curve is not exactly eq 9's `T_end ~ 1 / M_ref` (Frey Law and Avin 2010 fit power laws per
/// joint), which is why eq 10 averages over several levels.
pub fn record_endurance(
    subject: &SubjectSpec,
    template_urdf: &str,
    folder: &Path,
    options: &EnduranceOptions,
) -> Result<EnduranceSummary, RecordError> {
    use exo_core::fatigue::{DEFAULT_V_END, FatigueModel};
    subject.validate().map_err(SimError::from)?;
    if options.levels.is_empty() {
        return Err(RecordError::Level { level: f64::NAN, reason: "no levels given" });
    }
    let mut ids = Vec::new();
    for &level in &options.levels {
        if !(level > 0.0 && level <= 1.0) {
            return Err(RecordError::Level { level, reason: "must be in (0, 1]" });
        }
        let id = endurance_trial_id(level);
        if ids.contains(&id) {
            return Err(RecordError::Level { level, reason: "repeats a level (levels are told apart to 0.01)" });
        }
        ids.push(id);
    }
    std::fs::create_dir_all(folder).map_err(|source| RecordError::Io { path: folder.to_path_buf(), source })?;
    let fs = 1.0 / DT;
    let (mut bytes, mvc_trials) = mvc_and_rest_trials(subject, folder, options.seed)?;
    let mvc = mvc_trials.mvc()?;
    let rest = (mvc_trials.rest * 1e3).round() / 1e3;
    // The leg's scale factor of the activation map (the moment arm scales with height).
    let (_, lambda) = crate::subject::leg_model(template_urdf, &subject.body, false).map_err(SimError::from)?;
    let map = crate::ActivationMap::new(subject.physiology, lambda);
    let p = &subject.physiology;
    let theta = ENDURANCE_FLEXION_DEG.to_radians();
    let mut seeds = subject.stream_seed(options.seed) ^ 0xE4D0_0001;
    let mut trials = Vec::new();
    let mut table = Csv::create(folder, ENDURANCE_TABLE, ENDURANCE_TABLE_HEADER)?;
    for (&level, id) in options.levels.iter().zip(&ids) {
        let seed = splitmix64(&mut seeds);
        let mut fatigue =
            FatigueModel::new(map.fatigue_params().map_err(|e| SimError::from(crate::subject::SubjectError::from(e)))?);
        let mut synth =
            EmgSynth::new(p.emg_rms_at_mvc_uv, p.emg_baseline_uv, fs, Rng::stream(seed, stream_endurance::EMG))?;
        let mut noise_rng = Rng::stream(seed, stream_endurance::ACTIVATION);
        let mut noise = p.activation_fluctuation(DT, &mut noise_rng);
        let mut sensor_rng = Rng::stream(seed, stream_endurance::DYNAMOMETER);
        let mut display = EmgDisplay::new(fs, mvc, rest)?;
        let mut emg_csv = Csv::create(folder, &format!("{id}_emg.csv"), "t,emg")?;
        let mut knee_csv =
            Csv::create(folder, &format!("{id}_knee.csv"), "t,knee_angle,knee_torque,knee_internal_torque")?;
        let mut truth_csv = if options.truth {
            Some(Csv::create(folder, &format!("{id}_truth.csv"), "t,activation,fatigue,drive")?)
        } else {
            None
        };
        let mut emg_t = Vec::new();
        let mut emg_x = Vec::new();
        let (mut correction, mut shown) = (0.0, 0.0);
        let contraction_start = ENDURANCE_REST_BEFORE_S;
        let mut released_at: Option<f64> = None;
        let (mut act_sum, mut act_n) = (0.0, 0usize);
        let mut k: u64 = 0;
        loop {
            let t = k as f64 * DT;
            let since = t - contraction_start;
            // The subject's drive: relaxed, ramp, hold with correction, let go, relaxed.
            let drive = match released_at {
                Some(r) => level * (1.0 - (t - r) / ENDURANCE_RELEASE_S).max(0.0),
                None if since < 0.0 => 0.0,
                None => {
                    let ramp = (since / ENDURANCE_RAMP_S).min(1.0);
                    if since >= ENDURANCE_RAMP_S {
                        correction += ENDURANCE_FEEDBACK_GAIN * (level - shown) * DT;
                    }
                    (level * ramp + correction).clamp(0.0, 1.0)
                }
            };
            let fluctuation = noise.step(&mut noise_rng);
            let activation = crate::subject::fluctuated(drive, fluctuation);
            let v = fatigue.step(activation, DT).unwrap_or(fatigue.v());
            let x = synth.sample(activation);
            shown = display.step(x);
            emg_csv.numbers(&[(t, 3), (x, 1)])?;
            emg_t.push(t);
            emg_x.push((x * 10.0).round() / 10.0);
            if k.is_multiple_of(u64::from(KNEE_DIVISOR)) {
                let tau = map.isometric_torque(drive, theta, v);
                // A dynamometer's torque noise (about 0.2 N m) and a fixed, slightly noisy angle.
                let measured = tau + 0.2 * sensor_rng.normal();
                let angle = theta + 0.002 * sensor_rng.normal();
                knee_csv.numbers(&[(t, 3), (angle, 5), (measured, 3), (measured, 3)])?;
                if let Some(c) = &mut truth_csv {
                    c.numbers(&[(t, 3), (activation, 5), (v, 5), (drive, 5)])?;
                }
            }
            if released_at.is_none() && since >= ENDURANCE_RAMP_S {
                act_sum += activation;
                act_n += 1;
            }
            if released_at.is_none() && since >= 0.0 && (v >= DEFAULT_V_END || since >= ENDURANCE_MAX_HOLD_S) {
                if v < DEFAULT_V_END {
                    return Err(RecordError::NotExhausted { level, seconds: ENDURANCE_MAX_HOLD_S, v });
                }
                released_at = Some(t);
            }
            if let Some(r) = released_at
                && t >= r + ENDURANCE_RELEASE_S + ENDURANCE_REST_AFTER_S
            {
                break;
            }
            k += 1;
        }
        bytes += emg_csv.finish()? + knee_csv.finish()?;
        if let Some(c) = truth_csv {
            bytes += c.finish()?;
        }
        let env = training_envelope(&emg_x, fs)?;
        let m = emg_normalization(mvc, rest)?.normalize(&env)?;
        let measured =
            measure_hold(&emg_t, &m, level).map_err(|source| RecordError::Hold { trial: id.clone(), source })?;
        table.line(format_args!(
            "{id},{level},{:.4},{:.3},{:.3},{:.3}",
            measured.m_ref,
            measured.start,
            measured.end,
            measured.t_end()
        ))?;
        let true_hold_s = released_at.map_or(0.0, |r| r - contraction_start);
        trials.push(EnduranceTrial {
            id: id.clone(),
            level,
            measured,
            true_hold_s,
            true_activation: act_sum / act_n.max(1) as f64,
        });
    }
    bytes += table.finish()?;

    let motions: Vec<serde_json::Value> = trials
        .iter()
        .map(|tr| {
            serde_json::json!({
                "id": tr.id,
                "description": format!(
                    "endurance: seated isometric knee extension at {ENDURANCE_FLEXION_DEG} degrees, normalised EMG held at {} until exhaustion",
                    tr.level
                ),
            })
        })
        .collect();
    let notes = serde_json::json!({
        "protocol": "endurance trials of eq 10 (exo sim record --endurance); the trial table is endurance.csv",
        "simulator": format!("exo-sim, seed {}; the subject lets go when its true fatigue index reaches 0.993", options.seed),
    });
    let meta = RecordingMeta { subject, emg_rate: fs, rest, knee_rate: fs / f64::from(KNEE_DIVISOR), motions, notes };
    bytes += write_meta(folder, &meta)?;
    Ok(EnduranceSummary { folder: folder.to_path_buf(), mvc, rest, trials, bytes })
}

/// Streams of the PRNG of an endurance trial.
mod stream_endurance {
    pub const EMG: u64 = 30;
    pub const ACTIVATION: u64 = 31;
    pub const DYNAMOMETER: u64 = 40;
}

// ---------------------------------------------------------------------------------------------
// Reading endurance recordings (what `exo calibrate-cf` measures)
// ---------------------------------------------------------------------------------------------

/// Largest `meta.json` and trial table read, bytes.
const MAX_SMALL_FILE: u64 = 1 << 20;
/// Largest EMG file read, bytes (an hour at 1 kHz is about 50 MB).
const MAX_EMG_FILE: u64 = 256 << 20;
/// Most trials in a table.
const MAX_TRIALS: usize = 64;

/// Why an endurance recording cannot be read; each names the file (and the line) and the value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnduranceReadError {
    /// The file cannot be read (missing, not a regular file, too large, not UTF-8).
    #[error(transparent)]
    File(#[from] exo_core::bounded_file::BoundedReadError),
    /// The file is malformed.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the value.
        message: String,
    },
    /// A line of a CSV file is malformed.
    #[error("{} line {line}: {message}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: usize,
        /// What is wrong, with the value.
        message: String,
    },
    /// The EMG processing failed.
    #[error("{}: {source}", path.display())]
    Signal {
        /// The file.
        path: PathBuf,
        /// Why.
        source: exo_core::signal::SignalError,
    },
    /// A trial shows no usable hold.
    #[error("{}: trial {trial} (level {level}): {source}", path.display())]
    Hold {
        /// The trial's EMG file.
        path: PathBuf,
        /// The trial id.
        trial: String,
        /// Its instructed level.
        level: f64,
        /// Why.
        source: HoldError,
    },
}

/// One trial of an endurance recording as read and measured.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredTrial {
    /// Trial id.
    pub id: String,
    /// The instructed level (the table's `level`).
    pub level: f64,
    /// The table's `m_ref`.
    pub table_m_ref: f64,
    /// The table's `t_end`, s.
    pub table_t_end: f64,
    /// The hold measured from the trial's EMG ([`measure_hold`]).
    pub hold: Hold,
}

/// An endurance recording measured from its files.
#[derive(Debug, Clone, PartialEq)]
pub struct EnduranceRecording {
    /// The MVC of eq 7 (`emg.mvc`, or the max envelope of `emg.mvc_trial`).
    pub mvc: f64,
    /// The rest envelope (`emg.rest`).
    pub rest: f64,
    /// The EMG rate, Hz.
    pub rate_hz: f64,
    /// The trials, in the table's order.
    pub trials: Vec<MeasuredTrial>,
}

/// Reads the endurance recording in `folder` (`meta.json`, [`ENDURANCE_TABLE`], each trial's
/// `<id>_emg.csv`, the MVC trial) and measures each trial's hold from its EMG: the chain of
/// Fig. 5 ([`training_envelope`], as `exo-train` applies it), eq 7 with the recording's MVC and
/// rest (clipped to [0, 1]), then [`measure_hold`] at the table's level. Every file is read with
/// a size cap; the knee files are not needed.
pub fn read_endurance(folder: &Path) -> Result<EnduranceRecording, EnduranceReadError> {
    let meta = read_endurance_meta(&folder.join("meta.json"))?;
    let mvc = match &meta.mvc {
        MvcSource::Value(v) => *v,
        MvcSource::Trial(name) => {
            let path = folder.join(name);
            let (_, x) = read_emg_csv(&path, meta.rate_hz)?;
            let env =
                training_envelope(&x, meta.rate_hz).map_err(|source| EnduranceReadError::Signal { path, source })?;
            env.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        }
    };
    if !(mvc.is_finite() && mvc > meta.rest) {
        return Err(EnduranceReadError::Invalid {
            path: folder.join("meta.json"),
            message: format!("the MVC ({mvc}) must exceed emg.rest ({})", meta.rest),
        });
    }
    let rows = read_endurance_table(&folder.join(ENDURANCE_TABLE), &meta.motions)?;
    let mut trials = Vec::with_capacity(rows.len());
    for (id, level, table_m_ref, table_t_end) in rows {
        let path = folder.join(format!("{id}_emg.csv"));
        let (t, x) = read_emg_csv(&path, meta.rate_hz)?;
        let signal = |source| EnduranceReadError::Signal { path: path.clone(), source };
        let env = training_envelope(&x, meta.rate_hz).map_err(signal)?;
        let m = emg_normalization(mvc, meta.rest).and_then(|n| n.normalize(&env)).map_err(signal)?;
        let hold = measure_hold(&t, &m, level).map_err(|source| EnduranceReadError::Hold {
            path: path.clone(),
            trial: id.clone(),
            level,
            source,
        })?;
        trials.push(MeasuredTrial { id, level, table_m_ref, table_t_end, hold });
    }
    Ok(EnduranceRecording { mvc, rest: meta.rest, rate_hz: meta.rate_hz, trials })
}

enum MvcSource {
    Value(f64),
    Trial(String),
}

struct EnduranceMeta {
    rate_hz: f64,
    mvc: MvcSource,
    rest: f64,
    motions: Vec<String>,
}

fn valid_id(id: &str) -> bool {
    (1..=32).contains(&id.len()) && id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// `meta.json`: the EMG settings and the motion (trial) ids of the format.
fn read_endurance_meta(path: &Path) -> Result<EnduranceMeta, EnduranceReadError> {
    use serde_json::Value;
    let invalid = |message: String| EnduranceReadError::Invalid { path: path.to_path_buf(), message };
    let text = exo_core::bounded_file::read_bounded_to_string(path, MAX_SMALL_FILE)?;
    let meta: Value = serde_json::from_str(&text).map_err(|e| invalid(format!("not JSON: {e}")))?;
    let shown = |v: Option<&Value>| v.map_or_else(|| "nothing".to_owned(), Value::to_string);
    if meta.get("format").and_then(Value::as_str) != Some("exo-recording") {
        return Err(invalid(format!("format must be \"exo-recording\" (got {})", shown(meta.get("format")))));
    }
    if meta.get("format_version").and_then(Value::as_u64) != Some(1) {
        return Err(invalid(format!("format_version must be 1 (got {})", shown(meta.get("format_version")))));
    }
    let emg = meta.get("emg").and_then(Value::as_object).ok_or_else(|| invalid("missing section emg".to_owned()))?;
    let rate_hz = emg
        .get("sample_rate_hz")
        .and_then(Value::as_f64)
        .filter(|r| r.is_finite() && *r > 900.0 && *r <= 100_000.0)
        .ok_or_else(|| {
            invalid(format!(
                "emg.sample_rate_hz must be a number in (900, 100000] Hz (got {})",
                shown(emg.get("sample_rate_hz"))
            ))
        })?;
    let rest = match emg.get("rest") {
        None => 0.0,
        Some(v) => v
            .as_f64()
            .filter(|r| r.is_finite() && *r >= 0.0)
            .ok_or_else(|| invalid(format!("emg.rest must be a number >= 0 (got {v})")))?,
    };
    let mvc = match (emg.get("mvc"), emg.get("mvc_trial")) {
        (Some(v), None) => MvcSource::Value(
            v.as_f64()
                .filter(|m| m.is_finite() && *m > 0.0)
                .ok_or_else(|| invalid(format!("emg.mvc must be a positive number (got {v})")))?,
        ),
        (None, Some(v)) => {
            let name = v
                .as_str()
                .filter(|n| !n.is_empty() && n.len() <= 255 && !n.contains(['/', '\\']) && *n != "." && *n != "..")
                .ok_or_else(|| invalid(format!("emg.mvc_trial must be a CSV file name in the folder (got {v})")))?;
            MvcSource::Trial(name.to_owned())
        }
        _ => return Err(invalid("give exactly one of emg.mvc (a number) or emg.mvc_trial (a CSV file)".to_owned())),
    };
    let list = meta
        .get("motions")
        .and_then(Value::as_array)
        .filter(|l| !l.is_empty() && l.len() <= MAX_TRIALS)
        .ok_or_else(|| invalid(format!("motions must be a list of 1 to {MAX_TRIALS} trials")))?;
    let mut motions = Vec::with_capacity(list.len());
    for (i, m) in list.iter().enumerate() {
        let id = m.get("id").and_then(Value::as_str).filter(|id| valid_id(id)).ok_or_else(|| {
            invalid(format!("motions[{i}].id must match [A-Za-z0-9_-]{{1,32}} (got {})", shown(m.get("id"))))
        })?;
        motions.push(id.to_owned());
    }
    Ok(EnduranceMeta { rate_hz, mvc, rest, motions })
}

/// A finite number of a CSV cell.
fn csv_number(text: &str, path: &Path, line: usize, column: &str) -> Result<f64, EnduranceReadError> {
    let err = |message| EnduranceReadError::Line { path: path.to_path_buf(), line, message };
    let v: f64 = text.trim().parse().map_err(|_| err(format!("{column} is not a number ('{text}')")))?;
    if v.is_finite() { Ok(v) } else { Err(err(format!("{column} must be finite (got '{text}')"))) }
}

/// [`ENDURANCE_TABLE`]: rows of (trial, level, m_ref, t_end), each trial a motion of meta.json.
fn read_endurance_table(path: &Path, motions: &[String]) -> Result<Vec<(String, f64, f64, f64)>, EnduranceReadError> {
    let text = exo_core::bounded_file::read_bounded_to_string(path, MAX_SMALL_FILE)?;
    let line_err = |line, message| EnduranceReadError::Line { path: path.to_path_buf(), line, message };
    let mut lines = text.lines().enumerate();
    let header = lines.next().map_or("", |(_, l)| l.trim_end_matches('\r'));
    if header != ENDURANCE_TABLE_HEADER {
        return Err(line_err(1, format!("the header must be '{ENDURANCE_TABLE_HEADER}' (got '{header}')")));
    }
    let columns: Vec<&str> = ENDURANCE_TABLE_HEADER.split(',').collect();
    let mut rows: Vec<(String, f64, f64, f64)> = Vec::new();
    for (i, l) in lines {
        let n = i + 1;
        let l = l.trim_end_matches('\r');
        if l.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = l.split(',').collect();
        if cells.len() != columns.len() {
            return Err(line_err(
                n,
                format!("expected {} columns ({ENDURANCE_TABLE_HEADER}), got {}", columns.len(), cells.len()),
            ));
        }
        if rows.len() == MAX_TRIALS {
            return Err(line_err(n, format!("more than {MAX_TRIALS} trials")));
        }
        let id = cells[0].trim();
        if !motions.iter().any(|m| m == id) {
            return Err(line_err(n, format!("trial '{id}' is not a motion of meta.json")));
        }
        if rows.iter().any(|r| r.0 == id) {
            return Err(line_err(n, format!("trial '{id}' is listed twice")));
        }
        let mut values = [0.0; 5];
        for (k, v) in values.iter_mut().enumerate() {
            *v = csv_number(cells[k + 1], path, n, columns[k + 1])?;
        }
        let [level, m_ref, _, _, t_end] = values;
        if !(level > 0.0 && level <= 1.0) {
            return Err(line_err(n, format!("level must be in (0, 1] (got {level})")));
        }
        rows.push((id.to_owned(), level, m_ref, t_end));
    }
    if rows.is_empty() {
        return Err(EnduranceReadError::Invalid { path: path.to_path_buf(), message: "no trials".to_owned() });
    }
    Ok(rows)
}

/// A raw EMG file `t,emg` at `rate_hz`: `t` strictly increasing with each spacing within 50 % of
/// the period, every value finite.
fn read_emg_csv(path: &Path, rate_hz: f64) -> Result<(Vec<f64>, Vec<f64>), EnduranceReadError> {
    let text = exo_core::bounded_file::read_bounded_to_string(path, MAX_EMG_FILE)?;
    let line_err = |line, message| EnduranceReadError::Line { path: path.to_path_buf(), line, message };
    let mut lines = text.lines().enumerate();
    let header = lines.next().map_or("", |(_, l)| l.trim_end_matches('\r'));
    if header != "t,emg" {
        return Err(line_err(1, format!("the header must be 't,emg' (got '{header}')")));
    }
    // A sample line is at least 4 bytes ("0,0\n"): the size read bounds the samples.
    let capacity = text.len() / 4;
    let (mut t, mut x) = (Vec::with_capacity(capacity), Vec::with_capacity(capacity));
    let period = 1.0 / rate_hz;
    for (i, l) in lines {
        let n = i + 1;
        let l = l.trim_end_matches('\r');
        if l.trim().is_empty() {
            continue;
        }
        let Some((a, b)) = l.split_once(',').filter(|(_, b)| !b.contains(',')) else {
            return Err(line_err(n, format!("expected 2 columns (t,emg), got {} ('{l}')", l.split(',').count())));
        };
        let ti = csv_number(a, path, n, "t")?;
        let xi = csv_number(b, path, n, "emg")?;
        if let Some(&prev) = t.last() {
            let dt: f64 = ti - prev;
            if !(dt > 0.5 * period && dt < 1.5 * period) {
                return Err(line_err(
                    n,
                    format!(
                        "t = {ti} is {dt:.6} s after the previous sample; samples must be {period} s apart (within 50 %)"
                    ),
                ));
            }
        }
        t.push(ti);
        x.push(xi);
    }
    if t.len() < 2 {
        return Err(EnduranceReadError::Invalid {
            path: path.to_path_buf(),
            message: format!("{} samples; at least 2 needed", t.len()),
        });
    }
    Ok((t, x))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// 1 kHz: 3 s rest, 2 s ramp to `level`, hold until `release`, 0.5 s down, 4 s rest.
    fn trial(level: f64, release: f64) -> (Vec<f64>, Vec<f64>) {
        let n = ((release + 4.5) * 1000.0) as usize;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let m = t
            .iter()
            .map(|&t| match t {
                t if t < 3.0 => 0.0,
                t if t < 5.0 => level * (t - 3.0) / 2.0,
                t if t < release => level,
                t => level * (1.0 - (t - release) / 0.5).max(0.0),
            })
            .collect();
        (t, m)
    }

    #[test]
    fn a_hold_is_measured_between_the_half_level_crossings() {
        let (t, m) = trial(0.5, 80.0);
        let h = measure_hold(&t, &m, 0.5).unwrap();
        assert!((h.start - 4.0).abs() < 2e-3 && (h.end - 80.25).abs() < 2e-3, "{h:?}");
        assert!((h.t_end() - 76.25).abs() < 4e-3);
        assert!((h.m_ref - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_trial_without_a_usable_hold_is_refused() {
        let (t, m) = trial(0.5, 80.0);
        assert_eq!(measure_hold(&t, &m, 1.5), Err(HoldError::Level { level: 1.5 }));
        assert!(matches!(measure_hold(&t, &m, f64::NAN), Err(HoldError::Level { .. })));
        assert!(matches!(measure_hold(&t[..10], &m, 0.5), Err(HoldError::Lengths { .. })));
        // Never reaches half of 0.5 / 0.4 ... a level of 1 needs 0.5.
        let low: Vec<f64> = m.iter().map(|x| x * 0.5).collect();
        assert!(matches!(measure_hold(&t, &low, 1.0), Err(HoldError::NoContraction { .. })));
        // Cut while holding.
        assert!(matches!(measure_hold(&t[..40_000], &m[..40_000], 0.5), Err(HoldError::NotReleased { .. })));
        let (t, m) = trial(0.5, 5.5);
        assert!(matches!(measure_hold(&t, &m, 0.5), Err(HoldError::TooShort { .. })));
    }

    #[test]
    fn endurance_trials_measure_the_level_and_the_time_to_exhaustion() {
        let dir = std::env::temp_dir().join(format!("exo-endurance-unit-{}", std::process::id()));
        let subject = SubjectSpec::preset(crate::Preset::S1);
        let options = EnduranceOptions { levels: vec![0.7], ..EnduranceOptions::default() };
        let summary = record_endurance(&subject, crate::TEMPLATE_URDF, &dir, &options).unwrap();
        let trial = &summary.trials[0];
        assert_eq!(trial.id, "E070");
        // The subject held the displayed level; the hold ended when the true V reached 0.993
        // (eq 9: T = -C_F ln(0.007) / M for the true activation M).
        assert!((trial.measured.m_ref - 0.7).abs() < 0.01, "{trial:?}");
        let expected = -subject.physiology.c_f * (1.0f64 - 0.993).ln() / trial.true_activation;
        assert!((trial.true_hold_s - expected).abs() < 0.03 * expected, "{trial:?} vs {expected}");
        assert!((trial.measured.t_end() - trial.true_hold_s).abs() < 2.0, "{trial:?}");
        // What the files hold reads back to the same measurement.
        let read = read_endurance(&dir).unwrap();
        let (a, b) = (read.trials[0].hold, trial.measured);
        assert!(
            (a.start - b.start).abs() < 1e-6 && (a.end - b.end).abs() < 1e-6 && (a.m_ref - b.m_ref).abs() < 1e-6,
            "{a:?} {b:?}"
        );
        assert!(matches!(
            record_endurance(
                &subject,
                crate::TEMPLATE_URDF,
                &dir,
                &EnduranceOptions { levels: vec![0.7, 0.701], ..options }
            ),
            Err(RecordError::Level { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
