//! Bindings of exo-experiment as the submodule `exo._exo._experiment` (wrapped by the Python
//! modules `exo.experiments` and `exo.sweep`, which make the pandas DataFrames and schedule the
//! sweep's trials on threads or on Ray).
//!
//! Every call that runs trials releases the GIL and runs on a worker thread with a trial's
//! stack, so Python threads and Ray tasks run trials in parallel. Specs and rows cross as JSON,
//! the format exo-experiment writes (`sweep.json`): one schema, serde's, on both sides. A
//! refused setting raises ValueError naming it; a failed trial is a row with its error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use exo_experiment::{
    Base, Experiment, ExperimentError, ExperimentOptions, LawSpec, SubjectModel, SweepRow, SweepSpec, SweepTrial,
};
use pyo3::prelude::*;

use crate::value_error;

fn json<T: serde::Serialize>(value: &T) -> PyResult<String> {
    serde_json::to_string(value).map_err(value_error)
}

fn parse<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> PyResult<T> {
    serde_json::from_str(text).map_err(|e| value_error(format!("{what}: {e}")))
}

/// The configuration trials start from: a file, a text sent to a worker (its relative paths
/// resolved against `base_dir`), or the bundled default.
fn base(config: Option<&Path>, text: Option<&str>, base_dir: Option<&Path>) -> Result<Base, ExperimentError> {
    match (config, text) {
        (Some(path), _) => Base::from_file(path),
        (None, Some(text)) => Base::from_text(text, base_dir.unwrap_or(Path::new("."))),
        (None, None) => Base::bundled(),
    }
}

/// Runs `f` without the GIL on a worker with a trial's stack.
fn on_worker<R: Send>(py: Python<'_>, f: impl Fn() -> R + Sync + Send) -> PyResult<R> {
    py.detach(|| exo_experiment::on_worker(f)).ok_or_else(|| value_error("the trial's worker stored no result"))
}

/// One experiment's results as Python gets them: `(name, folder, files, report)`.
type Ran = (String, PathBuf, Vec<PathBuf>, String);

/// `run(names, out, subjects, seed, threads, config, models, c_f, stop_v, periodic_s, w_r,
/// progress)`: runs the named experiments into `out`; per experiment `(name, folder, files,
/// report)`.
#[pyfunction]
#[pyo3(signature = (names, out, subjects, seed, threads, config, models, c_f, stop_v, periodic_s, w_r, progress))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    names: Vec<String>,
    out: PathBuf,
    subjects: Vec<String>,
    seed: u64,
    threads: usize,
    config: Option<PathBuf>,
    models: HashMap<String, PathBuf>,
    c_f: HashMap<String, f64>,
    stop_v: f64,
    periodic_s: Option<f64>,
    w_r: Option<f64>,
    progress: bool,
) -> PyResult<Vec<Ran>> {
    let experiments = names
        .iter()
        .map(|n| {
            Experiment::parse(n).ok_or_else(|| {
                value_error(format!("experiment must be static-squat, periodic-squat or stairs, got '{n}'"))
            })
        })
        .collect::<PyResult<Vec<_>>>()?;
    let mut options = ExperimentOptions::new(&out).map_err(value_error)?;
    options.base = base(config.as_deref(), None, None).map_err(value_error)?;
    options.subjects = subjects;
    options.seed = seed;
    options.threads = threads;
    options.stop_v = stop_v;
    options.periodic_s = periodic_s;
    options.w_r = w_r;
    options.progress = progress;
    for (subject, path) in models {
        options.models.entry(subject).or_insert(SubjectModel { gpr_model: None, c_f: None }).gpr_model = Some(path);
    }
    for (subject, value) in c_f {
        options.models.entry(subject).or_insert(SubjectModel { gpr_model: None, c_f: None }).c_f = Some(value);
    }
    options.check().map_err(value_error)?;
    let outcomes = on_worker(py, || {
        experiments.iter().map(|&e| exo_experiment::run_experiment(e, &options)).collect::<Result<Vec<_>, _>>()
    })?
    .map_err(value_error)?;
    Ok(outcomes
        .into_iter()
        .map(|o| (o.experiment.name().to_owned(), out.join(o.experiment.name()), o.files, o.report))
        .collect())
}

/// `table1(out, subjects, seed, exo_train, threads, progress)`: records and trains every
/// subject with `exo_train` and tabulates Table I into `OUT/table1`; `(folder, files, report)`.
#[pyfunction]
#[pyo3(signature = (out, subjects, seed, exo_train, threads, progress))]
fn table1(
    py: Python<'_>,
    out: PathBuf,
    subjects: Vec<String>,
    seed: u64,
    exo_train: PathBuf,
    threads: usize,
    progress: bool,
) -> PyResult<(PathBuf, Vec<PathBuf>, String)> {
    let options = exo_experiment::Table1Options { out: out.clone(), subjects, seed, exo_train, threads, progress };
    let outcome = py.detach(|| exo_experiment::run_table1(&options)).map_err(value_error)?;
    Ok((out.join("table1"), outcome.files, outcome.report))
}

/// `upper_limb(out, threads)`: the upper-limb paper's trials (both laws at Table 9's conditions,
/// the human alone) into `OUT/upper-limb`; `(folder, files, report)`.
#[pyfunction]
#[pyo3(signature = (out, threads))]
fn upper_limb(py: Python<'_>, out: PathBuf, threads: usize) -> PyResult<(PathBuf, Vec<PathBuf>, String)> {
    let mut options = exo_experiment::UpperLimbOptions::new(&out);
    options.threads = threads;
    let outcome = py.detach(|| exo_experiment::run_upper_limb(&options)).map_err(value_error)?;
    Ok((out.join("upper-limb"), outcome.files, outcome.report))
}

/// `stiffness(out, seed, participants, evaluations, threads, python)`: the stiffness-command
/// study's five sessions on the simulated participants into `OUT/stiffness`, its statistics run
/// by `python -m exo.stiffness_stats` (`python`: the interpreter, this one from Python);
/// `(folder, files, report, statistics_ran)`.
#[pyfunction]
#[pyo3(signature = (out, seed, participants, evaluations, threads, python))]
fn stiffness(
    py: Python<'_>,
    out: PathBuf,
    seed: u64,
    participants: usize,
    evaluations: usize,
    threads: usize,
    python: Option<PathBuf>,
) -> PyResult<(PathBuf, Vec<PathBuf>, String, bool)> {
    let mut options = exo_experiment::StiffnessOptions::new(&out);
    options.seed = seed;
    options.participants = participants;
    options.evaluations = evaluations;
    options.threads = threads;
    options.python = python;
    let outcome = py.detach(|| exo_experiment::run_stiffness(&options)).map_err(value_error)?;
    Ok((out.join("stiffness"), outcome.files, outcome.report, outcome.statistics))
}

/// `sweep_spec(population, seed, laws, w_r, motion, duration_s)`: the sweep's spec as JSON,
/// checked (laws as `exo experiment sweep --laws` names them).
#[pyfunction]
#[pyo3(signature = (population, seed, laws, w_r, motion, duration_s))]
fn sweep_spec(
    population: usize,
    seed: u64,
    laws: Vec<String>,
    w_r: Vec<f64>,
    motion: String,
    duration_s: f64,
) -> PyResult<String> {
    let laws = laws
        .iter()
        .map(|l| {
            LawSpec::parse(l)
                .ok_or_else(|| value_error(format!("law must be none, constant, constant:P or mfac, got '{l}'")))
        })
        .collect::<PyResult<Vec<_>>>()?;
    let spec = SweepSpec { population, seed, laws, w_r, motion, duration_s };
    spec.check().map_err(value_error)?;
    json(&spec)
}

/// `sweep_trials(spec)`: every trial of the spec as JSON, in the table's order.
#[pyfunction]
fn sweep_trials(spec: &str) -> PyResult<Vec<String>> {
    let spec: SweepSpec = parse("sweep spec", spec)?;
    spec.check().map_err(value_error)?;
    exo_experiment::sweep_trials(&spec).iter().map(json).collect()
}

/// A fresh scratch folder for one calibration's endurance recordings.
fn scratch() -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    std::env::temp_dir().join(format!(
        "exo-sweep-{}-{nanos}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ))
}

/// `sweep_calibrate(spec, wearer)`: the wearer's `C_F` by eq 10 from its simulated endurance
/// trials (written to a temporary folder and removed); raises ValueError if it fails.
#[pyfunction]
fn sweep_calibrate(py: Python<'_>, spec: &str, wearer: usize) -> PyResult<f64> {
    let spec: SweepSpec = parse("sweep spec", spec)?;
    spec.check().map_err(value_error)?;
    let member = exo_experiment::sweep_member(&spec, wearer).map_err(value_error)?;
    let dir = scratch();
    let c_f = on_worker(py, || exo_experiment::calibrate_member(&member, spec.seed, &dir))?;
    let _ = std::fs::remove_dir_all(&dir);
    c_f.map_err(value_error)
}

/// `sweep_row(spec, trial, c_f, calibration_error, config, config_text, config_dir)`: one trial
/// run with its wearer's calibrated `C_F` (or, when the calibration failed, the row with that
/// error), as JSON. A trial that fails is a row with its error, not an exception.
#[pyfunction]
#[pyo3(signature = (spec, trial, c_f, calibration_error=None, config=None, config_text=None, config_dir=None))]
#[allow(clippy::too_many_arguments)]
fn sweep_row(
    py: Python<'_>,
    spec: &str,
    trial: &str,
    c_f: Option<f64>,
    calibration_error: Option<String>,
    config: Option<PathBuf>,
    config_text: Option<String>,
    config_dir: Option<PathBuf>,
) -> PyResult<String> {
    let spec: SweepSpec = parse("sweep spec", spec)?;
    spec.check().map_err(value_error)?;
    let trial: SweepTrial = parse("sweep trial", trial)?;
    if trial.wearer >= spec.population {
        return Err(value_error(format!(
            "trial's wearer {} is not in a population of {}",
            trial.wearer, spec.population
        )));
    }
    let base = base(config.as_deref(), config_text.as_deref(), config_dir.as_deref()).map_err(value_error)?;
    let member = exo_experiment::sweep_member(&spec, trial.wearer).map_err(value_error)?;
    let c_f = match (c_f, calibration_error) {
        (_, Some(e)) => Err(e),
        (Some(c), None) => Ok(c),
        (None, None) => return Err(value_error("sweep_row needs c_f or calibration_error")),
    };
    let row = on_worker(py, || exo_experiment::sweep_row(&base, &spec, &trial, &member, &c_f))?;
    json(&row)
}

/// `read_config(path)`: the device configuration in `path`, validated (bounded read, every
/// setting checked), as `(text, folder)`: what a worker elsewhere needs to rebuild it.
#[pyfunction]
fn read_config(path: PathBuf) -> PyResult<(String, PathBuf)> {
    let base = Base::from_file(&path).map_err(value_error)?;
    let folder = std::fs::canonicalize(&path).map_err(value_error)?.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok((base.text, folder))
}

/// `sweep_write(out, spec, rows)`: writes `sweep.csv`, `sweep.json` and the summary figures
/// into `out`, as `exo experiment sweep` does; the files written.
#[pyfunction]
fn sweep_write(py: Python<'_>, out: PathBuf, spec: &str, rows: &str) -> PyResult<Vec<PathBuf>> {
    let spec: SweepSpec = parse("sweep spec", spec)?;
    let rows: Vec<SweepRow> = parse("sweep rows", rows)?;
    py.detach(|| exo_experiment::write_sweep(&out, &spec, &rows)).map_err(value_error)
}

/// Creates the submodule `_experiment` and adds it to `parent`.
pub fn register(py: Python<'_>, parent: &Bound<'_, PyModule>) -> PyResult<()> {
    let m = PyModule::new(py, "_experiment")?;
    m.add_function(wrap_pyfunction!(run, &m)?)?;
    m.add_function(wrap_pyfunction!(table1, &m)?)?;
    m.add_function(wrap_pyfunction!(upper_limb, &m)?)?;
    m.add_function(wrap_pyfunction!(stiffness, &m)?)?;
    m.add_function(wrap_pyfunction!(sweep_spec, &m)?)?;
    m.add_function(wrap_pyfunction!(sweep_trials, &m)?)?;
    m.add_function(wrap_pyfunction!(sweep_calibrate, &m)?)?;
    m.add_function(wrap_pyfunction!(sweep_row, &m)?)?;
    m.add_function(wrap_pyfunction!(read_config, &m)?)?;
    m.add_function(wrap_pyfunction!(sweep_write, &m)?)?;
    parent.add_submodule(&m)?;
    Ok(())
}
