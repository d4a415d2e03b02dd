//! Population sweeps: the question the MFAC paper's three subjects could not answer, how the
//! laws do across a population of wearers and across MFAC's weight `w_r` (eq 26).
//!
//! A sweep draws `population` wearers ([`exo_sim::population`]: bodies from ANSUR II, eq 8's
//! `C_F` and `R` and the EMG-force map within published ranges), calibrates each wearer's `C_F`
//! by eq 10 from the wearer's own simulated endurance trials (as `exo calibrate-cf` does, the
//! lab's procedure of Sec. II-B), and runs every (wearer, law, `w_r`) trial with the controller
//! `exo-controller` deploys, lock-step, on every core. Every wearer runs the bundled S1 GPR
//! model: a subject-specific model needs `exo-train` per wearer, so the sweep measures the
//! laws with a generic activation model, and its V-GPR beside the true V shows what that costs.
//! A trial that fails is a row with its error, never dropped.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use exo_sim::SubjectSpec;
use exo_sim::population::{Member, Population};
use serde::{Deserialize, Serialize};

use crate::ExperimentError;
use crate::figures::{BarSeries, Bars, Figure, Panel, save};
use crate::files::write_atomic;
use crate::parallel::{parallel_map, workers};
use crate::trial::{Base, LawSpec, SubjectModel, TrialSpec, run_trial_of};

/// What a sweep runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSpec {
    /// Wearers drawn from the population.
    pub population: usize,
    /// Seed of the population and of every trial.
    pub seed: u64,
    /// The laws.
    pub laws: Vec<LawSpec>,
    /// MFAC's `w_r` values (the other laws run once per wearer).
    pub w_r: Vec<f64>,
    /// The motion (`static_squat`, `periodic_squat`, `stair_stepping`).
    pub motion: String,
    /// Length of every trial, s (fixed, so energies compare).
    pub duration_s: f64,
}

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            population: 10,
            seed: 0,
            laws: vec![LawSpec::None, LawSpec::Constant { fraction: exo_mfac::PAPER_CONSTANT_FRACTION }, LawSpec::Mfac],
            w_r: vec![0.5, 0.8, 0.95],
            motion: "static_squat".to_owned(),
            duration_s: 100.0,
        }
    }
}

/// One trial of a sweep: a wearer, a law and a `w_r`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepTrial {
    /// The wearer's index in the population.
    pub wearer: usize,
    /// The law.
    pub law: LawSpec,
    /// MFAC's `w_r` (`None` for the other laws).
    pub w_r: Option<f64>,
}

/// One row of a sweep's table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// The wearer's index.
    pub wearer: usize,
    /// The wearer's id.
    pub subject: String,
    /// `female` or `male`.
    pub sex: String,
    /// Height, m.
    pub height_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// The wearer's true `C_F` (eq 8), s.
    pub c_f_true: f64,
    /// The wearer's recovery rate `R`.
    pub recovery_rate: f64,
    /// `C_F` calibrated by eq 10 from the wearer's endurance trials, s (what the controller ran).
    #[serde(deserialize_with = "nan_if_null")]
    pub c_f: f64,
    /// The law.
    pub law: String,
    /// MFAC's `w_r`.
    pub w_r: Option<f64>,
    /// When V-GPR reached 0.8, s.
    pub time_to_v08_gpr_s: Option<f64>,
    /// When the true V reached 0.8, s.
    pub time_to_v08_true_s: Option<f64>,
    /// V-GPR at the end.
    #[serde(deserialize_with = "nan_if_null")]
    pub v_gpr_end: f64,
    /// True V at the end.
    #[serde(deserialize_with = "nan_if_null")]
    pub v_true_end: f64,
    /// Electrical energy, J.
    #[serde(deserialize_with = "nan_if_null")]
    pub energy_j: f64,
    /// Mean assistance level while loaded.
    #[serde(deserialize_with = "nan_if_null")]
    pub mean_p: f64,
    /// Why the trial failed, if it did.
    pub error: Option<String>,
}

/// A number that JSON wrote as `null` (serde_json's NaN) read back as NaN, so a failed trial's
/// row survives the round trip.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Every trial of `spec`, wearer by wearer.
pub fn sweep_trials(spec: &SweepSpec) -> Vec<SweepTrial> {
    let mut out = Vec::new();
    for wearer in 0..spec.population {
        for &law in &spec.laws {
            if law == LawSpec::Mfac {
                out.extend(spec.w_r.iter().map(|&w| SweepTrial { wearer, law, w_r: Some(w) }));
            } else {
                out.push(SweepTrial { wearer, law, w_r: None });
            }
        }
    }
    out
}

/// `C_F` of `member` by eq 10 from its simulated endurance trials at the paper's levels,
/// recorded into `scratch` (removed afterwards).
pub fn calibrate_member(member: &Member, seed: u64, scratch: &Path) -> Result<f64, ExperimentError> {
    calibrate_subject(&member.spec, seed, scratch)
}

/// `C_F` of `subject` by eq 10 from its simulated endurance trials at the paper's levels (the
/// lab's procedure of Sec. II-B, as `exo calibrate-cf` does it), recorded into
/// `scratch/<id>-endurance` and removed afterwards.
pub fn calibrate_subject(subject: &SubjectSpec, seed: u64, scratch: &Path) -> Result<f64, ExperimentError> {
    use exo_sim::record::{EnduranceOptions, record_endurance};
    let folder = scratch.join(format!("{}-endurance", subject.id));
    let fail = |e: String| ExperimentError::Run { trial: format!("{} endurance", subject.id), reason: e };
    let options = EnduranceOptions { seed, ..EnduranceOptions::default() };
    let summary = record_endurance(subject, exo_sim::TEMPLATE_URDF, &folder, &options).map_err(|e| fail(e.to_string()));
    // The recording served its purpose: the result is kept, not its megabytes.
    let _ = std::fs::remove_dir_all(&folder);
    let pairs: Vec<(f64, f64)> = summary?.trials.iter().map(|t| (t.measured.m_ref, t.measured.t_end())).collect();
    exo_core::fatigue::calibrate_cf(&pairs).map_err(|e| fail(e.to_string()))
}

/// Runs one trial of a sweep for `member` with its calibrated `c_f`: one call, no shared state,
/// so any scheduler (threads here, Ray from Python) can run trials anywhere.
pub fn run_sweep_trial(base: &Base, spec: &SweepSpec, trial: &SweepTrial, member: &Member, c_f: f64) -> SweepRow {
    let mut row = base_row(member, trial, c_f);
    let trial_spec = TrialSpec {
        subject: member.spec.id.clone(),
        motion: spec.motion.clone(),
        law: trial.law,
        w_r: trial.w_r,
        seed: spec.seed,
        duration_s: spec.duration_s,
        stop_at_fatigue: None,
    };
    match run_trial_of(base, &trial_spec, &SubjectModel { gpr_model: None, c_f: Some(c_f) }, Some(&member.spec)) {
        Ok(t) => {
            let m = &t.metrics;
            row.time_to_v08_gpr_s = m.time_to_v08_gpr_s;
            row.time_to_v08_true_s = m.time_to_v08_true_s;
            row.v_gpr_end = t.series.v_gpr.last().copied().unwrap_or(f64::NAN);
            row.v_true_end = t.series.v_true.last().copied().unwrap_or(f64::NAN);
            row.energy_j = m.energy_j;
            row.mean_p = m.mean_p;
        }
        Err(e) => row.error = Some(e.to_string()),
    }
    row
}

/// A sweep's result.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// One row per trial, in [`sweep_trials`] order.
    pub rows: Vec<SweepRow>,
    /// The files written.
    pub files: Vec<PathBuf>,
}

impl SweepSpec {
    /// Refuses a spec no sweep can run, naming the field and its value.
    pub fn check(&self) -> Result<(), ExperimentError> {
        let bad = |setting: &str, allowed: &'static str, value: String| {
            Err(ExperimentError::Invalid { setting: setting.to_owned(), value, allowed })
        };
        if self.population == 0 {
            return bad("population", "at least 1", self.population.to_string());
        }
        if self.laws.is_empty() {
            return bad("laws", "at least one", String::new());
        }
        for law in &self.laws {
            if let LawSpec::Constant { fraction } = law
                && !(fraction.is_finite() && (0.0..=1.0).contains(fraction))
            {
                return bad("constant law's fraction", "within [0, 1]", fraction.to_string());
            }
        }
        if self.laws.contains(&LawSpec::Mfac) && self.w_r.is_empty() {
            return bad("w_r", "at least one value for mfac", String::new());
        }
        if let Some(w) = self.w_r.iter().find(|w| !(w.is_finite() && (0.0..=1.0).contains(*w))) {
            return bad("w_r", "within [0, 1]", w.to_string());
        }
        if !matches!(self.motion.as_str(), "static_squat" | "periodic_squat" | "stair_stepping") {
            return bad("motion", "static_squat, periodic_squat, stair_stepping", self.motion.clone());
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return bad("duration_s", "in (0, 3600] s", self.duration_s.to_string());
        }
        Ok(())
    }
}

/// Wearer `index` of `spec`'s population (the same whatever else is drawn, so a worker anywhere
/// draws only its own).
pub fn sweep_member(spec: &SweepSpec, index: usize) -> Result<Member, ExperimentError> {
    Population::new(spec.seed).member(index).map_err(|e| ExperimentError::Config(e.to_string()))
}

/// The row of `trial` for `member`: the trial run with the wearer's calibrated `C_F`, or, when
/// the calibration failed, the row with that error.
pub fn sweep_row(
    base: &Base,
    spec: &SweepSpec,
    trial: &SweepTrial,
    member: &Member,
    c_f: &Result<f64, String>,
) -> SweepRow {
    match c_f {
        Ok(c_f) => run_sweep_trial(base, spec, trial, member, *c_f),
        Err(e) => SweepRow { error: Some(e.clone()), ..base_row(member, trial, f64::NAN) },
    }
}

/// Every row of `spec` on `threads` workers (0: every core), the endurance recordings of the
/// calibration written under `scratch` and removed.
pub fn sweep_rows(
    base: &Base,
    spec: &SweepSpec,
    scratch: &Path,
    threads: usize,
    progress: bool,
) -> Result<Vec<SweepRow>, ExperimentError> {
    spec.check()?;
    let population = Population::new(spec.seed);
    let members = population.draw(spec.population).map_err(|e| ExperimentError::Config(e.to_string()))?;
    let threads = workers(threads);
    let started = std::time::Instant::now();
    let c_fs: Vec<Result<f64, String>> =
        parallel_map(&members, threads, |m| calibrate_member(m, spec.seed, scratch).map_err(|e| e.to_string()));
    let _ = std::fs::remove_dir(scratch);
    if progress {
        eprintln!(
            "exo experiment sweep: {} wearers calibrated (eq 10) in {:.1} s",
            members.len(),
            started.elapsed().as_secs_f64()
        );
    }
    let trials = sweep_trials(spec);
    let done = std::sync::atomic::AtomicUsize::new(0);
    Ok(parallel_map(&trials, threads, |t| {
        let row = sweep_row(base, spec, t, &members[t.wearer], &c_fs[t.wearer]);
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if progress && (n.is_multiple_of(10) || n == trials.len()) {
            eprintln!("exo experiment sweep: {n}/{} trials", trials.len());
        }
        row
    }))
}

/// Runs `spec` on `threads` workers (0: every core) and writes `sweep.csv`, `sweep.json` and the
/// summary figures into `out`.
pub fn run_sweep(
    base: &Base,
    spec: &SweepSpec,
    out: &Path,
    threads: usize,
    progress: bool,
) -> Result<SweepOutcome, ExperimentError> {
    let rows = sweep_rows(base, spec, &out.join("endurance-scratch"), threads, progress)?;
    let files = write_sweep(out, spec, &rows)?;
    Ok(SweepOutcome { rows, files })
}

/// A trial's row before it runs: the wearer, the law, no results.
fn base_row(member: &Member, t: &SweepTrial, c_f: f64) -> SweepRow {
    SweepRow {
        wearer: t.wearer,
        subject: member.spec.id.clone(),
        sex: format!("{:?}", member.sex).to_lowercase(),
        height_m: member.spec.body.height_m,
        mass_kg: member.spec.body.mass_kg,
        c_f_true: member.spec.physiology.c_f,
        recovery_rate: member.spec.physiology.recovery_rate,
        c_f,
        law: t.law.name().to_owned(),
        w_r: t.w_r,
        time_to_v08_gpr_s: None,
        time_to_v08_true_s: None,
        v_gpr_end: f64::NAN,
        v_true_end: f64::NAN,
        energy_j: f64::NAN,
        mean_p: f64::NAN,
        error: None,
    }
}

/// The column names of `sweep.csv`.
pub const SWEEP_COLUMNS: &str = "wearer,subject,sex,height_m,mass_kg,c_f_true,recovery_rate,c_f,law,w_r,time_to_v08_gpr_s,time_to_v08_true_s,v_gpr_end,v_true_end,energy_j,mean_p,error";

/// The rows as CSV (the error quoted, its quotes doubled).
pub fn sweep_csv(rows: &[SweepRow]) -> String {
    let opt = |x: Option<f64>| x.map_or_else(String::new, |v| format!("{v:.4}"));
    let mut csv = format!("{SWEEP_COLUMNS}\n");
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{:.4},{:.3},{:.4},{:.4},{:.4},{},{},{},{},{:.5},{:.5},{:.4},{:.5},{}",
            r.wearer,
            r.subject,
            r.sex,
            r.height_m,
            r.mass_kg,
            r.c_f_true,
            r.recovery_rate,
            r.c_f,
            r.law,
            opt(r.w_r),
            opt(r.time_to_v08_gpr_s),
            opt(r.time_to_v08_true_s),
            r.v_gpr_end,
            r.v_true_end,
            r.energy_j,
            r.mean_p,
            r.error.as_ref().map_or_else(String::new, |e| format!("\"{}\"", e.replace('"', "\"\"")))
        );
    }
    csv
}

/// Writes the table and the summary figures.
pub fn write_sweep(out: &Path, spec: &SweepSpec, rows: &[SweepRow]) -> Result<Vec<PathBuf>, ExperimentError> {
    let csv = out.join("sweep.csv");
    write_atomic(&csv, sweep_csv(rows).as_bytes())?;
    let json = out.join("sweep.json");
    crate::files::write_json(&json, &serde_json::json!({"spec": spec, "rows": rows}))?;
    let mut files = vec![csv, json];
    // One group per law and w_r.
    let mut groups: Vec<(String, Option<f64>)> = Vec::new();
    for r in rows {
        let g = (r.law.clone(), r.w_r);
        if !groups.contains(&g) {
            groups.push(g);
        }
    }
    let label = |g: &(String, Option<f64>)| {
        let of: Vec<&SweepRow> = rows.iter().filter(|r| (r.law.clone(), r.w_r) == *g).collect();
        let reached = of.iter().filter(|r| r.time_to_v08_gpr_s.is_some()).count();
        let name = g.1.map_or_else(|| g.0.clone(), |w| format!("{} w_r={w}", g.0));
        format!("{name} ({reached}/{} reached V = 0.8)", of.len())
    };
    let histogram = |values: &dyn Fn(&SweepRow) -> Option<f64>, bins: usize| -> (Vec<String>, Vec<BarSeries>) {
        let all: Vec<f64> = rows.iter().filter_map(values).filter(|v| v.is_finite()).collect();
        let (lo, hi) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (0.0, 1.0) };
        let width = (hi - lo) / bins as f64;
        let categories = (0..bins).map(|k| format!("{:.0}", lo + (k as f64 + 0.5) * width)).collect();
        let series = groups
            .iter()
            .enumerate()
            .map(|(j, g)| {
                let mut counts = vec![0.0; bins];
                for r in rows.iter().filter(|r| (r.law.clone(), r.w_r) == *g) {
                    if let Some(v) = values(r).filter(|v| v.is_finite()) {
                        let k = (((v - lo) / width) as usize).min(bins - 1);
                        counts[k] += 1.0;
                    }
                }
                (label(g), j, counts)
            })
            .collect();
        (categories, series)
    };
    let (c1, s1) = histogram(&|r: &SweepRow| r.time_to_v08_gpr_s, 10);
    let (c2, s2) = histogram(&|r: &SweepRow| Some(r.energy_j), 10);
    let figure = Figure {
        title: format!(
            "sweep: {} wearers, {} for {} s, seed {}",
            spec.population, spec.motion, spec.duration_s, spec.seed
        ),
        columns: 2,
        panels: vec![
            Panel {
                title: "time to V-GPR = 0.8 (wearers who reached it)".into(),
                x_label: "time to V = 0.8 (s), bin centre".into(),
                y_label: "wearers".into(),
                bars: Some(Bars { categories: c1, series: s1 }),
                ..Panel::default()
            },
            Panel {
                title: format!("electrical energy over the {} s trial", spec.duration_s),
                x_label: "energy (J), bin centre".into(),
                y_label: "wearers".into(),
                bars: Some(Bars { categories: c2, series: s2 }),
                ..Panel::default()
            },
        ],
        panel_size: (640, 380),
    };
    files.extend(save(&figure, &out.join("sweep"))?);
    Ok(files)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn a_trial_or_a_calibration_that_fails_is_a_row_with_its_error_and_no_measures() {
        let base = Base::bundled().unwrap();
        let spec = SweepSpec { population: 1, laws: vec![LawSpec::None], duration_s: 2.0, ..SweepSpec::default() };
        let member = sweep_member(&spec, 0).unwrap();
        let trial = sweep_trials(&spec).remove(0);
        // A C_F eq 8 refuses: the trial's configuration fails before it runs.
        let failed = run_sweep_trial(&base, &spec, &trial, &member, -1.0);
        let error = failed.error.as_deref().expect("the row carries the trial's error");
        assert!(error.contains("c_f"), "{error}");
        assert!(failed.energy_j.is_nan() && failed.v_true_end.is_nan() && failed.time_to_v08_gpr_s.is_none());
        assert_eq!((failed.wearer, failed.subject.as_str(), failed.law.as_str()), (0, member.spec.id.as_str(), "none"));
        // A failed calibration: the same row, that error, no C_F.
        let why = "endurance trial \"E020\" did not end, at 600 s".to_owned();
        let uncalibrated = sweep_row(&base, &spec, &trial, &member, &Err(why.clone()));
        assert_eq!(uncalibrated.error.as_ref(), Some(&why));
        assert!(uncalibrated.c_f.is_nan() && uncalibrated.energy_j.is_nan());
        // The table keeps both rows, each error one quoted field (its quotes doubled).
        let csv = sweep_csv(&[failed.clone(), uncalibrated]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 3, "{csv}");
        assert!(lines[2].ends_with("\"endurance trial \"\"E020\"\" did not end, at 600 s\""), "{}", lines[2]);
        assert!(lines[1].ends_with(&format!("\"{}\"", error.replace('"', "\"\""))), "{}", lines[1]);
    }
}
