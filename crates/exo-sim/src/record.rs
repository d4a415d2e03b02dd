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
use exo_core::signal::{Band, Phase, butter, envelope, sosfilt};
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
            // Knee samples lie within the EMG's time span.
            if let Some(k) = sensed.filter(|_| time >= first_emg) {
                knee.line(format_args!("{:.3},{:.5},{:.3},{:.3}", time, k.flexion, k.tau_kf, k.tau_hat))?;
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
            "simulated by exo-sim (exo sim record), seed {}; device not worn; knee angle and torque from the simulated IMUs and FT sensors through eqs 1 and 3",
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
