//! Training recordings (Sec. III-A of the MFAC paper) in the format of
//! `docs/recording-format.md` (`exo-recording`, version 1), which `exo-train` reads.
//!
//! The subject performs M1-M4 without the device, as in the paper. Each motion is its own run
//! (its own seed stream), processed as the lab does it: the IMUs are zeroed on the upright
//! stance at the start, then at 200 Hz the knee flexion angle comes from the IMUs (eq 1) and the
//! knee torque from the FT sensors (eq 3) through [`Session`] and the foundation's pipeline,
//! while the raw EMG is sampled at 1000 Hz. An MVC trial (`MVC_emg.csv`: rest, ramp to full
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

use exo_core::signal::{Band, Phase, butter, envelope, sosfilt};

use super::motion::{CALIBRATION_STANCE_S, MotionKind};
use super::rng::{Rng, splitmix64};
use super::sensors::EmgSynth;
use super::session::{Session, SessionError, SessionSettings};
use super::subject::SubjectSpec;
use super::{DT, SimConfig, Simulator};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// The simulation.
    #[error(transparent)]
    Session(#[from] SessionError),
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
}

impl Csv {
    fn create(folder: &Path, name: &str, header: &str) -> Result<Self, RecordError> {
        let path = folder.join(name);
        let file = File::create(&path).map_err(|source| RecordError::Io { path: path.clone(), source })?;
        let mut csv = Self { path, out: BufWriter::new(file), bytes: 0 };
        csv.line(format_args!("{header}"))?;
        Ok(csv)
    }

    fn line(&mut self, args: std::fmt::Arguments<'_>) -> Result<(), RecordError> {
        let mut s = String::with_capacity(64);
        std::fmt::write(&mut s, args).map_err(|_| RecordError::Io {
            path: self.path.clone(),
            source: std::io::Error::other("formatting failed"),
        })?;
        s.push('\n');
        self.bytes += s.len() as u64;
        self.out.write_all(s.as_bytes()).map_err(|source| RecordError::Io { path: self.path.clone(), source })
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
const REST_TRIAL_S: f64 = 6.0;

/// The envelope of Fig. 5 as `exo-train` computes it (band-pass N = 4 causal, rectify, 1 Hz
/// N = 2 zero phase).
pub fn training_envelope(emg: &[f64], fs: f64) -> Result<Vec<f64>, exo_core::signal::SignalError> {
    let band = butter(4, Band::BandPass(20.0, 450.0), Some(fs))?;
    let low = butter(2, Band::LowPass(1.0), Some(fs))?;
    envelope(&sosfilt(&band, emg)?, &low, Phase::Zero)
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
        let sim = Simulator::new(config).map_err(SessionError::from)?;
        let settings = SessionSettings { control_divisor: 5, ..SessionSettings::default() };
        let id = motion_file_id(kind);
        let mut emg = Csv::create(folder, &format!("{id}_emg.csv"), "t,emg")?;
        let mut knee = Csv::create(folder, &format!("{id}_knee.csv"), "t,knee_angle,knee_torque,knee_internal_torque")?;
        let mut truth_csv = if options.truth {
            Some(Csv::create(folder, &format!("{id}_truth.csv"), "t,activation,fatigue,knee_angle,knee_torque")?)
        } else {
            None
        };
        let mut session = Session::new(sim, settings)?;
        let (mut n_emg, mut n_knee) = (0, 0);
        let mut first_emg = None;
        // Both files start where the session hands over after calibrating (t = 0.9 s).
        let mut law = |_: &super::session::ControlInput| 0.0;
        while !session.sim().finished() {
            let truth = *session.step(&mut law)?;
            emg.line(format_args!("{:.3},{:.1}", truth.time, truth.emg_uv))?;
            n_emg += 1;
            let first_emg = *first_emg.get_or_insert(truth.time);
            if truth.sensors_sampled
                && let Some(t) = &mut truth_csv
            {
                t.line(format_args!(
                    "{:.3},{:.5},{:.5},{:.5},{:.3}",
                    truth.time,
                    truth.activation,
                    truth.fatigue,
                    truth.body.knee.flexion,
                    truth.body.knee.tau_kf
                ))?;
            }
            // The control tick before this step read the sensors sampled at its start.
            // Knee samples lie within the EMG's time span.
            let tick = session.last_tick().filter(|k| (k.time - (truth.time - DT)).abs() < 0.5 * DT && k.time >= first_emg);
            if let Some(tick) = tick
                && let Some(k) = tick.knee
            {
                knee.line(format_args!("{:.3},{:.5},{:.3},{:.3}", tick.time, k.flexion, k.tau_kf, k.tau_hat))?;
                n_knee += 1;
            }
        }
        summary.bytes += emg.finish()? + knee.finish()?;
        if let Some(t) = truth_csv {
            summary.bytes += t.finish()?;
        }
        summary.motions.push((id.clone(), session.sim().truth().time - CALIBRATION_STANCE_S, n_knee, n_emg));
        descriptions.push((id, kind.description()));
    }

    // MVC and rest trials of the same subject's EMG.
    let p = &subject.physiology;
    let mut synth = EmgSynth::new(p.emg_rms_at_mvc_uv, p.emg_baseline_uv, 1.0 / DT, Rng::stream(options.seed, 0x3c_0001))?;
    let mut mvc = Csv::create(folder, "MVC_emg.csv", "t,emg")?;
    let n_mvc = (MVC_TRIAL_S / DT).round() as usize;
    for k in 0..n_mvc {
        let t = k as f64 * DT;
        mvc.line(format_args!("{:.3},{:.1}", t, synth.sample(mvc_profile(t))))?;
    }
    summary.bytes += mvc.finish()?;
    let rest_samples: Vec<f64> = (0..(REST_TRIAL_S / DT).round() as usize).map(|_| synth.sample(0.0)).collect();
    let env = training_envelope(&rest_samples, 1.0 / DT)?;
    let middle = &env[env.len() / 4..3 * env.len() / 4];
    let rest = middle.iter().sum::<f64>() / middle.len().max(1) as f64;

    let motions: Vec<serde_json::Value> =
        descriptions.iter().map(|(id, d)| serde_json::json!({"id": id, "description": d})).collect();
    let meta = serde_json::json!({
        "format": "exo-recording",
        "format_version": 1,
        "subject": {"id": subject.id, "height_m": subject.body.height_m, "mass_kg": subject.body.mass_kg},
        "emg": {
            "muscle": "vastus_lateralis",
            "unit": "uV",
            "sample_rate_hz": 1.0 / DT,
            "mvc_trial": "MVC_emg.csv",
            "rest": (rest * 1e3).round() / 1e3,
        },
        "knee": {"sample_rate_hz": knee_rate, "angle_unit": "rad", "torque_unit": "N*m"},
        "motions": motions,
        "notes": format!(
            "simulated by exo-hal (exo sim record), seed {}; device not worn; knee angle and torque from the simulated IMUs and FT sensors through eqs 1 and 3",
            options.seed
        ),
    });
    let text = serde_json::to_string_pretty(&meta).map_err(|e| RecordError::Io {
        path: folder.join("meta.json"),
        source: std::io::Error::other(e.to_string()),
    })? + "\n";
    let meta_path = folder.join("meta.json");
    std::fs::write(&meta_path, &text).map_err(|source| RecordError::Io { path: meta_path, source })?;
    summary.bytes += text.len() as u64;
    Ok(summary)
}
