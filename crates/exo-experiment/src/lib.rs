#![doc = include_str!("../README.md")]

mod emg;
pub mod experiments;
pub mod figures;
mod files;
mod model_cache;
pub mod overview;
pub mod paper;
mod parallel;
pub mod stiffness;
pub mod sweep;
pub mod table1;
pub mod trial;
pub mod upper_limb;

use std::path::PathBuf;

pub use emg::EmgReference;
pub use experiments::{Experiment, ExperimentOptions, Outcome, run_experiment};
pub use overview::plot_log;
pub use parallel::{on_worker, parallel_map, workers};
pub use stiffness::{StiffnessOptions, StiffnessOutcome, run_stiffness};
pub use sweep::{
    SweepRow, SweepSpec, SweepTrial, calibrate_member, run_sweep, run_sweep_trial, sweep_member, sweep_row, sweep_rows,
    sweep_trials, write_sweep,
};
pub use table1::{Table1Options, Table1Outcome, Table1Row, find_exo_train, run_table1};
pub use trial::{Base, Cycle, LawSpec, Metrics, Series, SubjectModel, Trial, TrialSpec, run_trial, run_trial_of};
pub use upper_limb::{UpperLimbLaw, UpperLimbOptions, UpperLimbOutcome, UpperLimbRow, run_upper_limb};

/// The paper's subject named `subject` exactly (`s1`, `s2`, `s3`: the name is also a file and a
/// key, so no other spelling), else the error that says which are.
pub(crate) fn paper_subject(subject: &str, setting: &str) -> Result<exo_sim::Preset, ExperimentError> {
    exo_sim::Preset::parse(subject).filter(|p| p.id() == subject).ok_or_else(|| ExperimentError::Invalid {
        setting: setting.to_owned(),
        value: subject.to_owned(),
        allowed: "s1, s2, s3",
    })
}

/// Why an experiment could not run or write its results.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// A trial's setting is not one the experiments know.
    #[error("unknown {field} '{value}'")]
    Spec {
        /// The setting.
        field: String,
        /// Its value.
        value: String,
    },
    /// A setting is outside what it may be.
    #[error("{setting} must be {allowed}, got '{value}'")]
    Invalid {
        /// The setting.
        setting: String,
        /// Its value.
        value: String,
        /// What it may be.
        allowed: &'static str,
    },
    /// The configuration a trial starts from is invalid.
    #[error("configuration: {0}")]
    Config(String),
    /// The controller stopped with an error.
    #[error("trial {trial}: {reason}")]
    Run {
        /// Which trial.
        trial: String,
        /// The controller's error.
        reason: String,
    },
    /// The EMG processing failed.
    #[error("EMG processing: {0}")]
    Signal(String),
    /// A file could not be written.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file of an earlier run could not be read back.
    #[error("cannot read {path}: {reason}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A subject has no GPR model to run with.
    #[error("no GPR model for subject {subject}: {hint}")]
    NoModel {
        /// The subject.
        subject: String,
        /// What to do.
        hint: String,
    },
}
