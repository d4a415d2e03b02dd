//! The MFAC paper's experiments of Sec. IV on the simulated subjects, each one command:
//!
//! - `static-squat` (Fig. 7): the held squat with no assistance, constant 15 % and MFAC until
//!   V-GPR reaches 0.8; the time it takes, V-GPR beside V-EMG and the subject's true V;
//! - `periodic-squat` and `stairs` (Figs. 9-10): eight stand-squat-stand (stair step) cycles
//!   with constant 15 % and MFAC; per-cycle mean electrical power and peak tension.
//!
//! Each writes under `OUT/<experiment>/`: per trial `<subject>/<law>.csv` (the series, 100 Hz)
//! and `<subject>/<law>.json` (what ran, a digest of its inputs, its measures); `summary.csv`
//! and `summary.json` (one row per trial; `cycles.csv` for the periodic ones); the figures as
//! SVG and PNG; and `report.md`, the paper's values beside the simulation's with the reason of
//! every gap over 25 %. A re-run reuses every trial whose digest is unchanged.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::ExperimentError;
use crate::figures::{Bars, Figure, Line, Mark, Panel, save};
use crate::files::{
    TRIAL_FORMAT, TrialFile, digest, parse_series_csv, read_bounded, series_csv, write_atomic, write_json,
};
use crate::paper;
use crate::parallel::{parallel_map, workers};
use crate::trial::{
    Base, LawSpec, Metrics, PAPER_FATIGUE_STOP, Series, SubjectModel, TrialSpec, motion_duration, run_trial,
};

/// Standing after the periodic motions' last cycle, s: the paper's longest rest.
const PERIODIC_TAIL_S: f64 = 3.0;

/// One of the paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Experiment {
    /// Fig. 7.
    StaticSquat,
    /// Figs. 9-10, squats.
    PeriodicSquat,
    /// Figs. 9-10, stair stepping.
    Stairs,
}

impl Experiment {
    /// Every experiment, in the paper's order.
    pub const ALL: [Self; 3] = [Self::StaticSquat, Self::PeriodicSquat, Self::Stairs];

    /// Its command name.
    pub fn name(self) -> &'static str {
        match self {
            Self::StaticSquat => "static-squat",
            Self::PeriodicSquat => "periodic-squat",
            Self::Stairs => "stairs",
        }
    }

    /// Parses a command name.
    pub fn parse(text: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == text)
    }

    /// The simulator's motion.
    fn motion(self) -> &'static str {
        match self {
            Self::StaticSquat => "static_squat",
            Self::PeriodicSquat => "periodic_squat",
            Self::Stairs => "stair_stepping",
        }
    }

    /// The laws it compares.
    fn laws(self) -> Vec<LawSpec> {
        let constant = LawSpec::Constant { fraction: exo_mfac::PAPER_CONSTANT_FRACTION };
        match self {
            Self::StaticSquat => vec![LawSpec::None, constant, LawSpec::Mfac],
            // `none` is not in the paper's periodic trials: it measures the power the drive spends
            // following the knee at pretension, the floor under both laws' power.
            Self::PeriodicSquat | Self::Stairs => vec![LawSpec::None, constant, LawSpec::Mfac],
        }
    }

    /// The paper's figure.
    fn figure(self) -> &'static str {
        match self {
            Self::StaticSquat => "Fig. 7",
            Self::PeriodicSquat => "Figs. 9-10a",
            Self::Stairs => "Figs. 9-10b",
        }
    }
}

/// How the experiments run.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Subjects (`s1`, `s2`, `s3`).
    pub subjects: Vec<String>,
    /// Seed of every trial.
    pub seed: u64,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// The configuration every trial starts from.
    pub base: Base,
    /// Per subject: its GPR model and `C_F` (a subject missing here runs S1's bundled model if it
    /// is S1, else the model `table1` trained under `out`, else is an error).
    pub models: BTreeMap<String, SubjectModel>,
    /// The static squat's stop level of V-GPR (the paper's 0.8).
    pub stop_v: f64,
    /// The longest static squat, s.
    pub max_static_s: f64,
    /// The periodic trials' length, s; `None`: the motion's eight cycles.
    pub periodic_s: Option<f64>,
    /// MFAC's `w_r`; `None`: the configuration's.
    pub w_r: Option<f64>,
    /// Print progress on stderr.
    pub progress: bool,
}

impl ExperimentOptions {
    /// The defaults on the bundled configuration: S1, seed 0, every core, the paper's settings.
    pub fn new(out: impl Into<PathBuf>) -> Result<Self, ExperimentError> {
        Ok(Self {
            out: out.into(),
            subjects: vec!["s1".to_owned()],
            seed: 0,
            threads: 0,
            base: Base::bundled()?,
            models: BTreeMap::new(),
            stop_v: PAPER_FATIGUE_STOP,
            max_static_s: 400.0,
            periodic_s: None,
            w_r: None,
            progress: true,
        })
    }

    /// Refuses options no experiment can run, naming the setting and its value.
    pub fn check(&self) -> Result<(), ExperimentError> {
        let bad = |setting: &str, allowed: &'static str, value: String| {
            Err(ExperimentError::Invalid { setting: setting.to_owned(), value, allowed })
        };
        if self.subjects.is_empty() {
            return bad("subjects", "at least one of s1, s2, s3", String::new());
        }
        for s in &self.subjects {
            crate::paper_subject(s, "subject")?;
        }
        if !(self.stop_v.is_finite() && self.stop_v > 0.0 && self.stop_v < 1.0) {
            return bad("stop_v", "in (0, 1)", self.stop_v.to_string());
        }
        if !(self.max_static_s.is_finite() && self.max_static_s > 0.0) {
            return bad("max_static_s", "> 0 s", self.max_static_s.to_string());
        }
        if let Some(s) = self.periodic_s.filter(|s| !(s.is_finite() && *s > 0.0)) {
            return bad("periodic_s", "> 0 s", s.to_string());
        }
        if let Some(w) = self.w_r.filter(|w| !(w.is_finite() && (0.0..=1.0).contains(w))) {
            return bad("w_r", "within [0, 1]", w.to_string());
        }
        for (subject, model) in &self.models {
            crate::paper_subject(subject, "model's subject")?;
            if let Some(c) = model.c_f.filter(|c| !(c.is_finite() && *c > 0.0)) {
                return bad(&format!("C_F of {subject}"), "> 0 s", c.to_string());
            }
        }
        Ok(())
    }

    fn model_of(&self, subject: &str) -> Result<SubjectModel, ExperimentError> {
        let mut model = self.gpr_model_of(subject)?;
        // C_F belongs to the (subject, model) pair: the configuration's serves its own subject;
        // another subject without one is calibrated by eq 10, as `exo calibrate-cf` does.
        let configured = self.base.config.sim.as_ref().and_then(|s| s.subject.preset()).map(|p| p.id());
        if model.c_f.is_none() && configured != Some(subject) {
            model.c_f = Some(self.calibrated_c_f(subject)?);
        }
        Ok(model)
    }

    /// `subject`'s `C_F` by eq 10 from its simulated endurance trials at the paper's levels,
    /// kept under `OUT/calibration/` and reused while the subject and seed are unchanged.
    fn calibrated_c_f(&self, subject: &str) -> Result<f64, ExperimentError> {
        #[derive(Serialize, serde::Deserialize, PartialEq)]
        struct Calibrated {
            key: String,
            c_f: f64,
        }
        let preset = crate::paper_subject(subject, "subject")?;
        let dir = self.out.join("calibration");
        let path = dir.join(format!("{subject}.json"));
        let key = digest(&[subject.as_bytes(), &self.seed.to_le_bytes(), env!("CARGO_PKG_VERSION").as_bytes()]);
        if let Some(c) = read_bounded(&path).ok().and_then(|t| serde_json::from_str::<Calibrated>(&t).ok())
            && c.key == key
            && c.c_f.is_finite()
            && c.c_f > 0.0
        {
            return Ok(c.c_f);
        }
        if self.progress {
            eprintln!("exo experiment: calibrating {subject}'s C_F (eq 10) from its endurance trials");
        }
        let c_f = crate::sweep::calibrate_subject(&exo_sim::SubjectSpec::preset(preset), self.seed, &dir)?;
        write_json(&path, &Calibrated { key, c_f })?;
        Ok(c_f)
    }

    fn gpr_model_of(&self, subject: &str) -> Result<SubjectModel, ExperimentError> {
        if let Some(m) = self.models.get(subject) {
            return Ok(m.clone());
        }
        if subject == "s1" {
            return Ok(SubjectModel { gpr_model: None, c_f: None });
        }
        let trained = self.out.join("table1").join("models").join(format!("{subject}.gpr.json"));
        if trained.is_file() {
            return Ok(SubjectModel { gpr_model: Some(trained), c_f: None });
        }
        Err(ExperimentError::NoModel {
            subject: subject.to_owned(),
            hint: format!(
                "record and train one (`exo sim record --subject {subject} --out DIR`, `exo-train DIR --out MODEL`) and pass --model {subject}=MODEL"
            ),
        })
    }
}

/// One trial's row of an experiment's summary.
#[derive(Debug, Clone, Serialize)]
pub struct TrialRow {
    /// What ran.
    pub spec: TrialSpec,
    /// What it measured.
    pub metrics: Metrics,
    /// Whether it was reused from an earlier run.
    pub reused: bool,
}

/// What an experiment wrote.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Which experiment.
    pub experiment: Experiment,
    /// Its trials.
    pub trials: Vec<TrialRow>,
    /// Every file it wrote.
    pub files: Vec<PathBuf>,
    /// Its report's Markdown (also in `report.md`).
    pub report: String,
}

/// A trial with everything it needs.
struct Job {
    spec: TrialSpec,
    model: SubjectModel,
    /// The digest of the model's bytes, read once per subject.
    model_digest: String,
    dir: PathBuf,
}

/// Runs `experiment` for every subject of `options` and writes its files.
pub fn run_experiment(experiment: Experiment, options: &ExperimentOptions) -> Result<Outcome, ExperimentError> {
    options.check()?;
    let dir = options.out.join(experiment.name());
    let mut jobs = Vec::new();
    let mut models = Vec::new();
    for subject in &options.subjects {
        let model = options.model_of(subject)?;
        models.push((subject.clone(), model.clone()));
        let model_digest = match &model.gpr_model {
            Some(p) => digest(&[read_bounded(p)?.as_bytes()]),
            None => digest(&[options.base.embedded_model.unwrap_or("").as_bytes()]),
        };
        for law in experiment.laws() {
            let (duration_s, stop) = match experiment {
                Experiment::StaticSquat => (options.max_static_s, Some(options.stop_v)),
                // The eight cycles and one more rest, so the last cycle is as long as the others.
                _ => (
                    options.periodic_s.map_or_else(
                        || motion_duration(experiment.motion(), subject, options.seed).map(|d| d + PERIODIC_TAIL_S),
                        Ok,
                    )?,
                    None,
                ),
            };
            let spec = TrialSpec {
                subject: subject.clone(),
                motion: experiment.motion().to_owned(),
                law,
                w_r: options.w_r,
                seed: options.seed,
                duration_s,
                stop_at_fatigue: stop,
            };
            jobs.push(Job { spec, model: model.clone(), model_digest: model_digest.clone(), dir: dir.join(subject) });
        }
    }
    let results = parallel_map(&jobs, workers(options.threads), |job| run_or_reuse(job, options));
    let mut trials = Vec::new();
    let mut series = Vec::new();
    let mut files = Vec::new();
    for r in results {
        let (row, s, written) = r?;
        files.extend(written);
        trials.push(row);
        series.push(s);
    }
    files.extend(write_summary(&dir, &trials)?);
    files.extend(draw_figures(experiment, &dir, &options.subjects, &trials, &series)?);
    let report = report(experiment, &trials, &models, options);
    let report_path = dir.join("report.md");
    write_atomic(&report_path, report.as_bytes())?;
    files.push(report_path);
    Ok(Outcome { experiment, trials, files, report })
}

/// The digest of a job's inputs.
fn key_of(job: &Job, options: &ExperimentOptions) -> Result<String, ExperimentError> {
    let spec = serde_json::to_vec(&job.spec).map_err(|e| ExperimentError::Config(e.to_string()))?;
    let c_f = format!("{:?}", job.model.c_f);
    Ok(digest(&[
        env!("CARGO_PKG_VERSION").as_bytes(),
        &spec,
        options.base.text.as_bytes(),
        job.model_digest.as_bytes(),
        c_f.as_bytes(),
    ]))
}

fn run_or_reuse(job: &Job, options: &ExperimentOptions) -> Result<(TrialRow, Series, Vec<PathBuf>), ExperimentError> {
    let stem = job.dir.join(job.spec.law.name());
    let json_path = stem.with_extension("json");
    let csv_path = stem.with_extension("csv");
    let key = key_of(job, options)?;
    let label = crate::trial::describe(&job.spec);
    if let Some((metrics, series)) = reuse(&json_path, &csv_path, &key) {
        if options.progress {
            eprintln!("exo experiment: {label}: done earlier, reusing {}", json_path.display());
        }
        return Ok((TrialRow { spec: job.spec.clone(), metrics, reused: true }, series, vec![csv_path, json_path]));
    }
    if options.progress {
        eprintln!("exo experiment: {label}: running");
    }
    let trial = run_trial(&options.base, &job.spec, &job.model)?;
    write_atomic(&csv_path, series_csv(&trial.series).as_bytes())?;
    let file =
        TrialFile { format: TRIAL_FORMAT.to_owned(), key, spec: job.spec.clone(), metrics: trial.metrics.clone() };
    write_json(&json_path, &file)?;
    if options.progress {
        let v = trial.metrics.time_to_v08_gpr_s.map_or_else(|| "not reached".to_owned(), |t| format!("{t:.2} s"));
        eprintln!(
            "exo experiment: {label}: {:.1} s simulated in {:.2} s; V-GPR 0.8 {v}",
            trial.metrics.duration_s, trial.metrics.wall_s
        );
    }
    Ok((TrialRow { spec: trial.spec, metrics: trial.metrics, reused: false }, trial.series, vec![csv_path, json_path]))
}

/// An earlier run's result, if its files are whole and its digest matches.
fn reuse(json_path: &Path, csv_path: &Path, key: &str) -> Option<(Metrics, Series)> {
    let file: TrialFile = serde_json::from_str(&read_bounded(json_path).ok()?).ok()?;
    if file.format != TRIAL_FORMAT || file.key != key {
        return None;
    }
    let series = parse_series_csv(csv_path, &read_bounded(csv_path).ok()?).ok()?;
    Some((file.metrics, series))
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map_or_else(String::new, |v| format!("{v:.3}"))
}

fn write_summary(dir: &Path, trials: &[TrialRow]) -> Result<Vec<PathBuf>, ExperimentError> {
    let mut csv = String::from(
        "subject,law,motion,seed,w_r,duration_s,time_to_v08_gpr_s,time_to_v08_emg_s,time_to_v08_true_s,v_gpr_emg_rms,e_gpr_emg_rms,mean_p,mean_tension_n,energy_j,mean_power_w,c_f\n",
    );
    let mut cycles = String::from("subject,law,cycle,start_s,end_s,mean_power_w,peak_tension_n,v_gpr_end,v_true_end\n");
    for t in trials {
        let (s, m) = (&t.spec, &t.metrics);
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:.3},{},{},{},{:.5},{:.5},{:.5},{:.3},{:.3},{:.4},{}",
            s.subject,
            s.law.label().replace(' ', ""),
            s.motion,
            s.seed,
            s.w_r.map_or_else(String::new, |w| w.to_string()),
            m.duration_s,
            fmt_opt(m.time_to_v08_gpr_s),
            fmt_opt(m.time_to_v08_emg_s),
            fmt_opt(m.time_to_v08_true_s),
            m.v_gpr_emg_rms,
            m.e_gpr_emg_rms,
            m.mean_p,
            m.mean_tension_n,
            m.energy_j,
            m.mean_power_w,
            m.c_f
        );
        for c in &m.cycles {
            let _ = writeln!(
                cycles,
                "{},{},{},{:.3},{:.3},{:.4},{:.3},{:.5},{:.5}",
                s.subject,
                s.law.label().replace(' ', ""),
                c.index,
                c.start_s,
                c.end_s,
                c.mean_power_w,
                c.peak_tension_n,
                c.v_gpr_end,
                c.v_true_end
            );
        }
    }
    let mut files = vec![dir.join("summary.csv"), dir.join("summary.json")];
    write_atomic(&files[0], csv.as_bytes())?;
    write_json(&files[1], &trials)?;
    if trials.iter().any(|t| !t.metrics.cycles.is_empty()) {
        let path = dir.join("cycles.csv");
        write_atomic(&path, cycles.as_bytes())?;
        files.push(path);
    }
    Ok(files)
}

/// Every `DECIMATE`-th tick goes into a figure: 10 Hz keeps the SVGs small and is far finer
/// than the plotted dynamics.
const DECIMATE: usize = 10;

fn decimated(t: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    (t.iter().step_by(DECIMATE).copied().collect(), y.iter().step_by(DECIMATE).copied().collect())
}

fn line(label: &str, t: &[f64], y: &[f64], color: usize, dashed: bool) -> Line {
    let (x, y) = decimated(t, y);
    Line { label: label.to_owned(), x, y, color, dashed }
}

/// Series converted for a panel: knee flexion in degrees.
fn degrees(x: &[f64]) -> Vec<f64> {
    x.iter().map(|v| v.to_degrees()).collect()
}

fn time_panels(experiment: Experiment, row: &TrialRow, s: &Series) -> Vec<Panel> {
    let law = row.spec.law.label();
    let t = &s.t;
    let panel = |what: &str, y_label: &str, lines: Vec<Line>| Panel {
        title: format!("{law}: {what}"),
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        lines,
        ..Panel::default()
    };
    let mut v = panel(
        "fatigue index V (eq 8)",
        "V",
        vec![
            line("V-GPR (controller)", t, &s.v_gpr, 0, false),
            line("V-EMG", t, &s.v_emg, 1, true),
            line("V true (simulated)", t, &s.v_true, 2, true),
        ],
    );
    v.y_range = Some((0.0, 1.0));
    if experiment == Experiment::StaticSquat {
        v.marks.push(Mark::Horizontal { y: PAPER_FATIGUE_STOP, label: "V = 0.8".into() });
        if let Some((_, paper_t)) = paper::STATIC_SQUAT_TIME_TO_V08.iter().find(|(l, _)| *l == row.spec.law.name()) {
            v.marks.push(Mark::Vertical { x: *paper_t, label: format!("paper: 0.8 at {paper_t} s"), color: 7 });
        }
    }
    let mut e = panel(
        "muscle activation",
        "activation (normalised EMG)",
        vec![
            line("E (GPR, eq 18)", t, &s.activation_gpr, 0, false),
            line("EMG envelope (eq 7)", t, &s.activation_emg, 1, true),
        ],
    );
    e.y_range = Some((0.0, 1.0));
    e.legend_up = true;
    let mut panels = vec![
        panel("knee flexion", "flexion (deg)", vec![line("knee flexion", t, &degrees(&s.knee_flexion), 0, false)]),
        panel(
            "knee moment",
            "moment (N m)",
            vec![
                line("tau_kf (eq 3)", t, &s.tau_kf, 0, false),
                line("tau_hat = tau_kf - tau_d (eq 4)", t, &s.tau_hat, 1, true),
            ],
        ),
        e,
        v,
        panel(
            "cable tension",
            "tension (N)",
            vec![line("F_ref", t, &s.force_ref, 0, false), line("F measured", t, &s.force_measured, 1, true)],
        ),
    ];
    if experiment != Experiment::StaticSquat {
        panels.push(panel("electrical power", "power (W)", vec![line("power", t, &s.power, 4, false)]));
    }
    panels
}

fn draw_figures(
    experiment: Experiment,
    dir: &Path,
    subjects: &[String],
    trials: &[TrialRow],
    series: &[Series],
) -> Result<Vec<PathBuf>, ExperimentError> {
    let mut files = Vec::new();
    for subject in subjects {
        let of_subject: Vec<(&TrialRow, &Series)> =
            trials.iter().zip(series).filter(|(t, _)| &t.spec.subject == subject).collect();
        let columns = of_subject.len().max(1);
        let per_column: Vec<Vec<Panel>> = of_subject.iter().map(|(t, s)| time_panels(experiment, t, s)).collect();
        let rows = per_column.first().map_or(0, Vec::len);
        // Row by row: one quantity per row, one law per column, as in the paper.
        let mut panels = Vec::new();
        for r in 0..rows {
            for column in &per_column {
                if let Some(p) = column.get(r) {
                    panels.push(p.clone());
                }
            }
        }
        let fig_name = if experiment == Experiment::StaticSquat { "fig7" } else { "fig9" };
        let figure = Figure {
            title: format!(
                "{}: {} of subject {} ({})",
                experiment.figure(),
                experiment.name(),
                subject.to_uppercase(),
                "simulated"
            ),
            columns,
            panels,
            panel_size: (520, 250),
        };
        files.extend(save(&figure, &dir.join(format!("{fig_name}-{subject}")))?);
        if experiment != Experiment::StaticSquat {
            let n = of_subject.iter().map(|(t, _)| t.metrics.cycles.len()).max().unwrap_or(0);
            let categories: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
            let bars = |f: fn(&crate::trial::Cycle) -> f64| Bars {
                categories: categories.clone(),
                series: of_subject
                    .iter()
                    .enumerate()
                    .map(|(j, (t, _))| (t.spec.law.label(), j, t.metrics.cycles.iter().map(f).collect()))
                    .collect(),
            };
            let figure = Figure {
                title: format!("Fig. 10: per-cycle means, {} of subject {}", experiment.name(), subject.to_uppercase()),
                columns: 2,
                panels: vec![
                    Panel {
                        title: format!(
                            "mean electrical power per cycle (paper: 15 % > {}x MFAC in cycle 1)",
                            first_cycle_ratio_bound(experiment)
                        ),
                        x_label: "motion cycle".into(),
                        y_label: "mean power (W)".into(),
                        bars: Some(bars(|c| c.mean_power_w)),
                        ..Panel::default()
                    },
                    Panel {
                        title: format!(
                            "peak tension per cycle (paper: MFAC cycle 8 ~ {}x cycle 1)",
                            paper::MFAC_PEAK_TENSION_RATIO
                        ),
                        x_label: "motion cycle".into(),
                        y_label: "peak tension (N)".into(),
                        bars: Some(bars(|c| c.peak_tension_n)),
                        ..Panel::default()
                    },
                ],
                panel_size: (560, 340),
            };
            files.extend(save(&figure, &dir.join(format!("fig10-{subject}")))?);
        }
    }
    Ok(files)
}

fn first_cycle_ratio_bound(experiment: Experiment) -> f64 {
    if experiment == Experiment::Stairs {
        paper::STAIRS_FIRST_CYCLE_POWER_RATIO
    } else {
        paper::PERIODIC_SQUAT_FIRST_CYCLE_POWER_RATIO
    }
}

/// A comparison of one figure's value with the paper's.
struct Comparison {
    what: String,
    paper: String,
    exo: String,
    /// (exo - paper) / paper, when both are numbers.
    difference: Option<f64>,
    /// Why they differ, when they differ by more than [`paper::EXPLAIN_ABOVE`].
    why: &'static str,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (b.abs() > 1e-9 && a.is_finite() && b.is_finite()).then(|| a / b)
}

/// The measures the paper reports, per subject.
fn comparisons(experiment: Experiment, trials: &[TrialRow], subject: &str) -> Vec<Comparison> {
    let of = |law: &str| trials.iter().find(|t| t.spec.subject == subject && t.spec.law.name() == law);
    let mut out = Vec::new();
    match experiment {
        Experiment::StaticSquat => {
            for (law, paper_t) in paper::STATIC_SQUAT_TIME_TO_V08 {
                let exo_t = of(law).and_then(|t| t.metrics.time_to_v08_gpr_s);
                out.push(Comparison {
                    what: format!("time to V-GPR = 0.8, {law}"),
                    paper: format!("{paper_t} s"),
                    exo: exo_t.map_or_else(|| "not reached".into(), |t| format!("{t:.2} s")),
                    difference: exo_t.map(|t| (t - paper_t) / paper_t),
                    why: crate::paper::notes::STATIC_SQUAT_TIME,
                });
            }
        }
        Experiment::PeriodicSquat | Experiment::Stairs => {
            let first =
                |law: &str, f: fn(&crate::trial::Cycle) -> f64| of(law).and_then(|t| t.metrics.cycles.first()).map(f);
            let bound = first_cycle_ratio_bound(experiment);
            let power_ratio = first("constant", |c| c.mean_power_w)
                .zip(first("mfac", |c| c.mean_power_w))
                .and_then(|(a, b)| ratio(a, b));
            out.push(Comparison {
                what: "1st-cycle mean power, 15 % / MFAC".into(),
                paper: format!("> {bound}x"),
                exo: power_ratio.map_or_else(|| "n/a".into(), |r| format!("{r:.2}x")),
                difference: power_ratio.map(|r| if r >= bound { 0.0 } else { (r - bound) / bound }),
                why: if experiment == Experiment::Stairs {
                    crate::paper::notes::STAIRS_POWER_RATIO
                } else {
                    crate::paper::notes::SQUAT_POWER_RATIO
                },
            });
            let floor = first("none", |c| c.mean_power_w);
            let above = first("constant", |c| c.mean_power_w)
                .zip(first("mfac", |c| c.mean_power_w))
                .zip(floor)
                .and_then(|((a, b), f)| ratio(a - f, b - f));
            out.push(Comparison {
                what: format!(
                    "1st-cycle mean power above the pretension floor ({}), 15 % / MFAC",
                    floor.map_or_else(|| "n/a".into(), |f| format!("{f:.2} W"))
                ),
                paper: format!("> {bound}x"),
                exo: above.map_or_else(|| "n/a".into(), |r| format!("{r:.2}x")),
                difference: above.map(|r| if r >= bound { 0.0 } else { (r - bound) / bound }),
                why: crate::paper::notes::POWER_ABOVE_FLOOR,
            });
            let mfac = of("mfac");
            let tension_ratio = mfac.and_then(|t| {
                let c = &t.metrics.cycles;
                let last = c.get(paper::CYCLES - 1).or(c.last())?;
                ratio(last.peak_tension_n, c.first()?.peak_tension_n).map(|r| (r, last.index))
            });
            out.push(Comparison {
                what: "MFAC peak tension, last / 1st cycle".into(),
                paper: format!("~{}x (8th / 1st)", paper::MFAC_PEAK_TENSION_RATIO),
                exo: tension_ratio.map_or_else(|| "n/a".into(), |(r, k)| format!("{r:.2}x ({k}th / 1st)")),
                difference: tension_ratio
                    .map(|(r, _)| (r - paper::MFAC_PEAK_TENSION_RATIO) / paper::MFAC_PEAK_TENSION_RATIO),
                why: crate::paper::notes::PEAK_TENSION_RATIO,
            });
            let plateau = mfac.and_then(|t| Some((t.metrics.cycles.last()?.v_gpr_end, t.metrics.v_plateau?)));
            out.push(Comparison {
                what: "MFAC: V-GPR at the end of the last cycle; eq 8's cycle-end plateau for this duty cycle".into(),
                paper: "rises over the 8 cycles".into(),
                exo: plateau.map_or_else(|| "n/a".into(), |(v, p)| format!("{v:.3}; plateau {p:.3}")),
                difference: None,
                why: "",
            });
            let flat = of("constant").and_then(|t| {
                let p: Vec<f64> = t.metrics.cycles.iter().map(|c| c.mean_power_w).collect();
                let (lo, hi) = p.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                let mean = p.iter().sum::<f64>() / p.len().max(1) as f64;
                (!p.is_empty()).then(|| (hi - lo) / mean)
            });
            out.push(Comparison {
                what: "15 % law's per-cycle power, (max - min) / mean".into(),
                paper: "nearly flat".into(),
                exo: flat.map_or_else(|| "n/a".into(), |f| format!("{:.1} %", f * 100.0)),
                difference: None,
                why: "",
            });
        }
    }
    out
}

fn report(
    experiment: Experiment,
    trials: &[TrialRow],
    models: &[(String, SubjectModel)],
    options: &ExperimentOptions,
) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# `{}`: {} of the MFAC paper on the simulated subjects\n",
        experiment.name(),
        experiment.figure()
    );
    let _ = writeln!(
        md,
        "Seed {}; the controller `exo-controller` deploys, lock-step, on the bundled configuration{}. \
         Written by `exo experiment {}`; every number below is computed from `summary.json` in this folder.\n",
        options.seed,
        options.w_r.map_or_else(String::new, |w| format!(" with w_r = {w}")),
        experiment.name()
    );
    for subject in &options.subjects {
        let _ = writeln!(md, "## Subject {}\n", subject.to_uppercase());
        if let Some((_, m)) = models.iter().find(|(s, _)| s == subject) {
            let model = m.gpr_model.as_ref().map_or_else(
                || "the bundled S1 model".to_owned(),
                |p| {
                    format!(
                        "`{}`",
                        p.file_name().map_or_else(|| p.display().to_string(), |f| f.to_string_lossy().into_owned())
                    )
                },
            );
            let given = options.models.get(subject).and_then(|g| g.c_f).is_some();
            let c_f = match m.c_f {
                Some(c) if given => format!("C_F = {c:.2} s (given)"),
                Some(c) => format!("C_F = {c:.2} s (eq 10, from the subject's simulated endurance trials)"),
                None => format!("C_F = {:.2} s (the configuration's)", options.base.config.subject.c_f),
            };
            let _ = writeln!(md, "GPR model: {model}; {c_f}.\n");
        }
        let _ = writeln!(md, "| measure | paper | exo | difference |\n|---|---|---|---|");
        let comparisons = comparisons(experiment, trials, subject);
        for c in &comparisons {
            let d = c.difference.map_or_else(|| "-".into(), |d| format!("{:+.1} %", d * 100.0));
            let _ = writeln!(md, "| {} | {} | {} | {d} |", c.what, c.paper, c.exo);
        }
        let _ = writeln!(md);
        let mut explained: Vec<&str> = Vec::new();
        for c in &comparisons {
            if c.difference.is_some_and(|d| d.abs() > paper::EXPLAIN_ABOVE) && !explained.contains(&c.why) {
                explained.push(c.why);
                let _ = writeln!(
                    md,
                    "**{}** differs by more than {:.0} %: {}\n",
                    c.what,
                    paper::EXPLAIN_ABOVE * 100.0,
                    c.why
                );
            }
        }
        let _ = writeln!(
            md,
            "| law | duration s | V-GPR 0.8 at s | V-EMG 0.8 at s | true V 0.8 at s | RMS(V-GPR - V-EMG) | RMS(E - EMG) | mean p | mean tension N | energy J | mean power W |\n|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for t in trials.iter().filter(|t| &t.spec.subject == subject) {
            let m = &t.metrics;
            let opt = |x: Option<f64>| x.map_or_else(|| "-".into(), |v| format!("{v:.2}"));
            let _ = writeln!(
                md,
                "| {} | {:.2} | {} | {} | {} | {:.4} | {:.4} | {:.3} | {:.1} | {:.1} | {:.2} |",
                t.spec.law.label(),
                m.duration_s,
                opt(m.time_to_v08_gpr_s),
                opt(m.time_to_v08_emg_s),
                opt(m.time_to_v08_true_s),
                m.v_gpr_emg_rms,
                m.e_gpr_emg_rms,
                m.mean_p,
                m.mean_tension_n,
                m.energy_j,
                m.mean_power_w
            );
        }
        let _ = writeln!(md);
        if experiment != Experiment::StaticSquat {
            let _ = writeln!(
                md,
                "| law | cycle | mean power W | peak tension N | V-GPR at end | true V at end |\n|---|---|---|---|---|---|"
            );
            for t in trials.iter().filter(|t| &t.spec.subject == subject) {
                for c in &t.metrics.cycles {
                    let _ = writeln!(
                        md,
                        "| {} | {} | {:.2} | {:.1} | {:.3} | {:.3} |",
                        t.spec.law.label(),
                        c.index,
                        c.mean_power_w,
                        c.peak_tension_n,
                        c.v_gpr_end,
                        c.v_true_end
                    );
                }
            }
            let _ = writeln!(md);
        }
        let fig = if experiment == Experiment::StaticSquat { "fig7" } else { "fig9" };
        let _ = writeln!(md, "![{}]({fig}-{subject}.png)\n", experiment.figure());
        if experiment != Experiment::StaticSquat {
            let _ = writeln!(md, "![Fig. 10](fig10-{subject}.png)\n");
        }
    }
    md
}
