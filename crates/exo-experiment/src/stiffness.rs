//! Borzelli et al.'s stiffness-command study (`emg-stiffness-command-strategies.md`) as one
//! command, `exo experiment stiffness`: nine simulated participants ([`exo_sim::wrist`]), five
//! sessions each (Baseline, Proportional, Integral 1 s, Integral 2 s, Control; Baseline on day 1,
//! the aided sessions shuffled per participant, Control on day 5), the protocol of Fig. 1F.
//!
//! Writes under `OUT/stiffness/`:
//! - `tracking.csv` (participant, session, day, repetition: task error, metabolic cost, mean
//!   co-contraction and perturbation scale), `isometric.csv` (each isometric block's median
//!   frequency of each muscle in each task), `borg.csv` (perceived fatigue at the start and the
//!   end), `mvt.csv` (initial and final MVTs), `slopes.csv` (the median-frequency slope of FCR in
//!   flexion and ECR in extension, Sec. 2.7) and `example-p1.csv` (participant 1's second
//!   tracking block of every session at 100 Hz, Fig. 5);
//! - `fig5-example`, `fig8-task-error`, `fig9-metabolic-cost`, `fig10-fatigue` (SVG and PNG);
//! - `statistics.json` and `statistics.md`, the study's tests (Sec. 2.8), by the Python
//!   `exo.stiffness_stats` (SciPy, statsmodels) when it can be run;
//! - `report.md`: each finding of the study beside the simulation's, and why where they differ.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use exo_core::cocontraction::StiffnessLaw;
use exo_core::signal::stiffness::regression_slope;
use exo_sim::wrist::session::{SESSIONS, SessionOutcome, SessionSettings, run_session, session_order};
use exo_sim::wrist::{Participant, participants};

use crate::ExperimentError;
use crate::figures::{Bars, Figure, Line, Mark, Panel, save};
use crate::files::write_atomic;
use crate::parallel::{parallel_map, workers};

/// What to run.
#[derive(Debug, Clone)]
pub struct StiffnessOptions {
    /// Output folder; the experiment writes into `out/stiffness`.
    pub out: PathBuf,
    /// The population's and the sessions' seed.
    pub seed: u64,
    /// How many of the nine participants (1-9).
    pub participants: usize,
    /// The participant's scorings of their internal model per repetition.
    pub evaluations: usize,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// The Python that runs `exo.stiffness_stats` (`None`: `$EXO_PYTHON`, else `python3`); the
    /// statistics are skipped, and the report says so, when it cannot.
    pub python: Option<PathBuf>,
}

impl StiffnessOptions {
    /// The study into `out`.
    pub fn new(out: &Path) -> Self {
        Self {
            out: out.to_owned(),
            seed: 1,
            participants: 9,
            evaluations: SessionSettings::default().evaluations,
            threads: 0,
            python: None,
        }
    }
}

/// The experiment's results.
#[derive(Debug, Clone)]
pub struct StiffnessOutcome {
    /// Every session, by participant then day.
    pub sessions: Vec<SessionOutcome>,
    /// The files written.
    pub files: Vec<PathBuf>,
    /// `report.md`.
    pub report: String,
    /// Whether the Python statistics ran.
    pub statistics: bool,
}

/// Runs the study and writes its files.
pub fn run_stiffness(options: &StiffnessOptions) -> Result<StiffnessOutcome, ExperimentError> {
    if !(1..=9).contains(&options.participants) {
        return Err(ExperimentError::Invalid {
            setting: "the stiffness study's participants".into(),
            value: options.participants.to_string(),
            allowed: "in [1, 9] (the study's nine)",
        });
    }
    if !(10..=10_000).contains(&options.evaluations) {
        return Err(ExperimentError::Invalid {
            setting: "the participant's evaluations".into(),
            value: options.evaluations.to_string(),
            allowed: "in [10, 10000]",
        });
    }
    let dir = options.out.join("stiffness");
    let people: Vec<Participant> = participants(options.seed).into_iter().take(options.participants).collect();
    let settings = SessionSettings { evaluations: options.evaluations, ..SessionSettings::default() };
    let jobs: Vec<(Participant, StiffnessLaw, u32)> = people
        .iter()
        .flat_map(|p| {
            session_order(p.id, options.seed).into_iter().enumerate().map(|(d, law)| (p.clone(), law, d as u32 + 1))
        })
        .collect();
    let results = parallel_map(&jobs, workers(options.threads), |(p, law, day)| {
        eprintln!("stiffness: participant {} day {day} ({})", p.id, law.name());
        run_session(p, *law, *day, &settings, options.seed).map_err(|e| ExperimentError::Run {
            trial: format!("stiffness p{} {}", p.id, law.name()),
            reason: e.to_string(),
        })
    });
    let sessions = results.into_iter().collect::<Result<Vec<_>, _>>()?;

    let mut files = Vec::new();
    let mut write = |name: &str, text: String| -> Result<(), ExperimentError> {
        let path = dir.join(name);
        write_atomic(&path, text.as_bytes())?;
        files.push(path);
        Ok(())
    };
    write("tracking.csv", tracking_csv(&sessions))?;
    write("isometric.csv", isometric_csv(&sessions))?;
    write("borg.csv", borg_csv(&sessions))?;
    write("mvt.csv", mvt_csv(&sessions))?;
    let slopes = slopes(&sessions)?;
    write("slopes.csv", slopes_csv(&slopes))?;
    write("example-p1.csv", example_csv(&sessions))?;
    let summary = Summary::of(&sessions, &slopes);
    for (stem, figure) in [
        ("fig5-example", fig5(&sessions)),
        ("fig8-task-error", per_repetition_figure(&sessions, &summary, Measure::TaskError)),
        ("fig9-metabolic-cost", per_repetition_figure(&sessions, &summary, Measure::MetabolicCost)),
        ("fig10-fatigue", fig10(&sessions, &summary)),
    ] {
        files.extend(save(&figure, &dir.join(stem))?);
    }
    let statistics = run_statistics(options, &dir);
    let (stats_md, statistics_ran) = match &statistics {
        Ok(md) => {
            files.push(dir.join("statistics.json"));
            files.push(dir.join("statistics.md"));
            (md.clone(), true)
        }
        Err(why) => (
            format!(
                "The statistics were not run: {why}. Run `python -m exo.stiffness_stats {}` with the `exo[stats]` extra installed.\n",
                dir.display()
            ),
            false,
        ),
    };
    let report = report(options, &summary, &stats_md);
    let path = dir.join("report.md");
    write_atomic(&path, report.as_bytes())?;
    files.push(path);
    Ok(StiffnessOutcome { sessions, files, report, statistics: statistics_ran })
}

/// `python -m exo.stiffness_stats DIR`: its Markdown, or why it could not run.
fn run_statistics(options: &StiffnessOptions, dir: &Path) -> Result<String, String> {
    let python = options
        .python
        .clone()
        .or_else(|| std::env::var_os("EXO_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| PathBuf::from("python3"));
    let out = std::process::Command::new(&python)
        .args(["-m", "exo.stiffness_stats"])
        .arg(dir)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message");
        return Err(format!("{} -m exo.stiffness_stats failed ({}): {last}", python.display(), out.status));
    }
    crate::files::read_bounded(&dir.join("statistics.md")).map_err(|e| e.to_string())
}

/// One participant's slopes in one session: (FCR in flexion, ECR in extension), Hz per block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slopes {
    /// The participant.
    pub participant: u32,
    /// The session.
    pub law: StiffnessLaw,
    /// FCR's median frequency over the flexion blocks, Hz per block.
    pub fcr: f64,
    /// ECR's over the extension blocks.
    pub ecr: f64,
}

fn slopes(sessions: &[SessionOutcome]) -> Result<Vec<Slopes>, ExperimentError> {
    sessions
        .iter()
        .map(|s| {
            let fcr: Vec<f64> = s.isometric.iter().map(|b| b.flexion[0]).collect();
            let ecr: Vec<f64> = s.isometric.iter().map(|b| b.extension[1]).collect();
            Ok(Slopes {
                participant: s.participant,
                law: s.law,
                fcr: regression_slope(&fcr).map_err(|e| ExperimentError::Signal(e.to_string()))?,
                ecr: regression_slope(&ecr).map_err(|e| ExperimentError::Signal(e.to_string()))?,
            })
        })
        .collect()
}

fn tracking_csv(sessions: &[SessionOutcome]) -> String {
    let mut s = String::from(
        "participant,session,day,repetition,task_error_deg,metabolic_cost,mean_co_contraction,mean_scale,pattern_mean,pattern_cos2,pattern_sin2,pattern_cos1,pattern_sin1\n",
    );
    for o in sessions {
        for r in &o.tracking {
            let _ = writeln!(
                s,
                "{},{},{},{},{:.9},{:.9},{:.9},{:.9},{:.6},{:.6},{:.6},{:.6},{:.6}",
                o.participant,
                o.law.name(),
                o.day,
                r.repetition,
                r.task_error_deg,
                r.metabolic_cost,
                r.mean_co_contraction,
                r.mean_scale,
                r.pattern.0[0],
                r.pattern.0[1],
                r.pattern.0[2],
                r.pattern.0[3],
                r.pattern.0[4]
            );
        }
    }
    s
}

fn isometric_csv(sessions: &[SessionOutcome]) -> String {
    let mut s = String::from("participant,session,repetition,task,muscle,median_frequency_hz\n");
    for o in sessions {
        for b in &o.isometric {
            for (task, mdf) in [("flexion", b.flexion), ("extension", b.extension)] {
                for (muscle, f) in [("FCR", mdf[0]), ("ECR", mdf[1])] {
                    let _ = writeln!(s, "{},{},{},{task},{muscle},{f:.9}", o.participant, o.law.name(), b.repetition);
                }
            }
        }
    }
    s
}

fn borg_csv(sessions: &[SessionOutcome]) -> String {
    let mut s = String::from("participant,session,pf_initial,pf_final\n");
    for o in sessions {
        let _ = writeln!(s, "{},{},{},{}", o.participant, o.law.name(), o.pf_initial, o.pf_final);
    }
    s
}

fn mvt_csv(sessions: &[SessionOutcome]) -> String {
    let mut s = String::from(
        "participant,session,mvt_flexion_initial_nm,mvt_extension_initial_nm,mvt_flexion_final_nm,mvt_extension_final_nm\n",
    );
    for o in sessions {
        let _ = writeln!(
            s,
            "{},{},{:.9},{:.9},{:.9},{:.9}",
            o.participant,
            o.law.name(),
            o.mvt_initial.0,
            o.mvt_initial.1,
            o.mvt_final.0,
            o.mvt_final.1
        );
    }
    s
}

fn slopes_csv(slopes: &[Slopes]) -> String {
    let mut s = String::from("participant,session,fcr_flexion_hz_per_block,ecr_extension_hz_per_block\n");
    for r in slopes {
        let _ = writeln!(s, "{},{},{:.9},{:.9}", r.participant, r.law.name(), r.fcr, r.ecr);
    }
    s
}

fn example_csv(sessions: &[SessionOutcome]) -> String {
    let mut s = String::from("session,t_s,target_deg,wrist_deg,m_fcr,m_ecr,co_contraction,scale,motor_nm\n");
    for o in sessions.iter().filter(|o| o.participant == 1) {
        if let Some(e) = &o.example {
            for i in 0..e.t.len() {
                let _ = writeln!(
                    s,
                    "{},{:.2},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                    o.law.name(),
                    e.t[i],
                    e.target_deg[i],
                    e.wrist_deg[i],
                    e.m_fcr[i],
                    e.m_ecr[i],
                    e.co_contraction[i],
                    e.scale[i],
                    e.motor_nm[i]
                );
            }
        }
    }
    s
}

/// Mean and (sample) standard deviation.
fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = x.iter().sum::<f64>() / n;
    let v = if x.len() > 1 { x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (m, v.sqrt())
}

/// Per-session means over participants (and repetitions 2 on, as the study's statistics).
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// By session, in [`SESSIONS`]' order: (mean, std) of the task error, deg.
    pub task_error: [(f64, f64); 5],
    /// Of the metabolic cost.
    pub metabolic_cost: [(f64, f64); 5],
    /// Of the mean co-contraction.
    pub co_contraction: [(f64, f64); 5],
    /// Of the mean perturbation scale.
    pub scale: [(f64, f64); 5],
    /// Of FCR's and ECR's median-frequency slope, Hz per block.
    pub slope_fcr: [(f64, f64); 5],
    /// See `slope_fcr`.
    pub slope_ecr: [(f64, f64); 5],
    /// Of the initial and final perceived fatigue.
    pub pf_initial: [(f64, f64); 5],
    /// See `pf_initial`.
    pub pf_final: [(f64, f64); 5],
    /// Mean task error of Baseline's first repetition and of its others (Fig. 4).
    pub first_vs_rest_error: (f64, f64),
}

/// A session law's place in [`SESSIONS`], which orders the figures' bars and colours; a law of
/// no session (none reaches the figures) gets the place after the last, its own colour.
fn index_of(law: StiffnessLaw) -> usize {
    SESSIONS.iter().position(|l| *l == law).unwrap_or(SESSIONS.len())
}

impl Summary {
    fn of(sessions: &[SessionOutcome], slopes: &[Slopes]) -> Self {
        let mut s = Self::default();
        let mut first = Vec::new();
        let mut rest = Vec::new();
        for (k, law) in SESSIONS.iter().enumerate() {
            let mine: Vec<&SessionOutcome> = sessions.iter().filter(|o| o.law == *law).collect();
            let reps = |f: fn(&exo_sim::wrist::session::TrackingBlock) -> f64| -> Vec<f64> {
                mine.iter().flat_map(|o| o.tracking.iter().skip(1).map(f)).collect()
            };
            s.task_error[k] = mean_std(&reps(|r| r.task_error_deg));
            s.metabolic_cost[k] = mean_std(&reps(|r| r.metabolic_cost));
            s.co_contraction[k] = mean_std(&reps(|r| r.mean_co_contraction));
            s.scale[k] = mean_std(&reps(|r| r.mean_scale));
            let sl: Vec<&Slopes> = slopes.iter().filter(|x| x.law == *law).collect();
            s.slope_fcr[k] = mean_std(&sl.iter().map(|x| x.fcr).collect::<Vec<_>>());
            s.slope_ecr[k] = mean_std(&sl.iter().map(|x| x.ecr).collect::<Vec<_>>());
            s.pf_initial[k] = mean_std(&mine.iter().map(|o| o.pf_initial).collect::<Vec<_>>());
            s.pf_final[k] = mean_std(&mine.iter().map(|o| o.pf_final).collect::<Vec<_>>());
            // Fig. 4 is the Baseline's (the first session, the familiarisation).
            for o in mine.iter().filter(|o| o.law == StiffnessLaw::Baseline) {
                if let Some(r) = o.tracking.first() {
                    first.push(r.task_error_deg);
                }
                rest.extend(o.tracking.iter().skip(1).map(|r| r.task_error_deg));
            }
        }
        s.first_vs_rest_error = (mean_std(&first).0, mean_std(&rest).0);
        s
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Measure {
    TaskError,
    MetabolicCost,
}

fn session_color(k: usize) -> usize {
    [7, 1, 2, 0, 4].get(k).copied().unwrap_or(5)
}

/// Fig. 5: participant 1's example block, one colour per session.
fn fig5(sessions: &[SessionOutcome]) -> Figure {
    let panel = |title: &str, y: &str| Panel {
        title: title.into(),
        x_label: "time [s]".into(),
        y_label: y.into(),
        legend_up: true,
        ..Panel::default()
    };
    let mut panels = vec![
        panel("target and wrist angle", "angle [deg]"),
        panel("ECR activation (processed EMG)", "m_ECR"),
        panel("FCR activation (processed EMG)", "m_FCR"),
        panel("co-contraction min(m_FCR, m_ECR)", "co-contraction"),
        panel("wrist angle - target", "error [deg]"),
        panel("metabolic cost rate m_ECR^2 + m_FCR^2", "per sample"),
    ];
    panels[3]
        .marks
        .push(Mark::Horizontal { y: exo_core::cocontraction::PAPER_THRESHOLD, label: "threshold 0.25".into() });
    let mut drew_target = false;
    for o in sessions.iter().filter(|o| o.participant == 1) {
        let Some(e) = &o.example else { continue };
        let k = index_of(o.law);
        let line = |y: Vec<f64>| Line {
            label: o.law.name().into(),
            x: e.t.clone(),
            y,
            color: session_color(k),
            dashed: false,
        };
        if !drew_target {
            panels[0].lines.push(Line {
                label: "target".into(),
                x: e.t.clone(),
                y: e.target_deg.clone(),
                color: 5,
                dashed: true,
            });
            drew_target = true;
        }
        panels[0].lines.push(line(e.wrist_deg.clone()));
        panels[1].lines.push(line(e.m_ecr.clone()));
        panels[2].lines.push(line(e.m_fcr.clone()));
        panels[3].lines.push(line(e.co_contraction.clone()));
        panels[4].lines.push(line(e.wrist_deg.iter().zip(&e.target_deg).map(|(w, t)| w - t).collect()));
        panels[5].lines.push(line(e.m_ecr.iter().zip(&e.m_fcr).map(|(a, b)| a * a + b * b).collect()));
    }
    Figure {
        title: "Fig. 5 (simulated): participant 1, second tracking block of each session".into(),
        columns: 2,
        panels,
        panel_size: (640, 300),
    }
}

/// Figs. 8-9: (A) participant 1 per repetition and session, (B) mean and std over
/// participants and repetitions 2-6.
fn per_repetition_figure(sessions: &[SessionOutcome], summary: &Summary, measure: Measure) -> Figure {
    type Of = fn(&exo_sim::wrist::session::TrackingBlock) -> f64;
    let (name, unit, f, stats): (&str, &str, Of, [(f64, f64); 5]) = match measure {
        Measure::TaskError => ("task error", "task error [deg]", |r| r.task_error_deg, summary.task_error),
        Measure::MetabolicCost => {
            ("metabolic cost", "metabolic cost [-]", |r| r.metabolic_cost, summary.metabolic_cost)
        }
    };
    let mut a = Panel {
        title: format!("(A) participant 1: {name} per repetition"),
        x_label: "repetition".into(),
        y_label: unit.into(),
        legend_up: true,
        ..Panel::default()
    };
    for o in sessions.iter().filter(|o| o.participant == 1) {
        let k = index_of(o.law);
        a.lines.push(Line {
            label: o.law.name().into(),
            x: o.tracking.iter().map(|r| r.repetition as f64).collect(),
            y: o.tracking.iter().map(f).collect(),
            color: session_color(k),
            dashed: false,
        });
    }
    let b = Panel {
        title: format!("(B) {name}: mean and std over participants, repetitions 2-6"),
        x_label: "session".into(),
        y_label: unit.into(),
        bars: Some(Bars {
            categories: SESSIONS.iter().map(|l| l.name().to_owned()).collect(),
            series: vec![
                ("mean".into(), 0, stats.iter().map(|s| s.0).collect()),
                ("std".into(), 5, stats.iter().map(|s| s.1).collect()),
            ],
        }),
        legend_up: false,
        ..Panel::default()
    };
    let fig = if measure == Measure::TaskError { "Fig. 8" } else { "Fig. 9" };
    Figure { title: format!("{fig} (simulated): {name}"), columns: 2, panels: vec![a, b], panel_size: (640, 380) }
}

/// Fig. 10: (A) participant 1's median frequencies, (B) the slopes, (C) perceived fatigue.
fn fig10(sessions: &[SessionOutcome], summary: &Summary) -> Figure {
    let mut ecr = Panel {
        title: "(A) participant 1: ECR median frequency, extension".into(),
        x_label: "isometric block".into(),
        y_label: "median frequency [Hz]".into(),
        legend_up: true,
        ..Panel::default()
    };
    let mut fcr = Panel { title: "(A) participant 1: FCR median frequency, flexion".into(), ..ecr.clone() };
    for o in sessions.iter().filter(|o| o.participant == 1) {
        let k = index_of(o.law);
        let x: Vec<f64> = o.isometric.iter().map(|b| b.repetition as f64).collect();
        let line =
            |y: Vec<f64>| Line { label: o.law.name().into(), x: x.clone(), y, color: session_color(k), dashed: false };
        ecr.lines.push(line(o.isometric.iter().map(|b| b.extension[1]).collect()));
        fcr.lines.push(line(o.isometric.iter().map(|b| b.flexion[0]).collect()));
    }
    let categories: Vec<String> = SESSIONS.iter().map(|l| l.name().to_owned()).collect();
    let bars = |title: &str, y: &str, series: Vec<(String, usize, Vec<f64>)>| Panel {
        title: title.into(),
        x_label: "session".into(),
        y_label: y.into(),
        bars: Some(Bars { categories: categories.clone(), series }),
        legend_up: false,
        ..Panel::default()
    };
    let means = |x: &[(f64, f64); 5]| x.iter().map(|s| s.0).collect::<Vec<f64>>();
    let stds = |x: &[(f64, f64); 5]| x.iter().map(|s| s.1).collect::<Vec<f64>>();
    Figure {
        title: "Fig. 10 (simulated): median frequency and perceived fatigue".into(),
        columns: 2,
        panels: vec![
            ecr,
            fcr,
            bars(
                "(B) ECR slope: mean and std over participants",
                "slope [Hz / block]",
                vec![("mean".into(), 0, means(&summary.slope_ecr)), ("std".into(), 5, stds(&summary.slope_ecr))],
            ),
            bars(
                "(B) FCR slope: mean and std over participants",
                "slope [Hz / block]",
                vec![("mean".into(), 0, means(&summary.slope_fcr)), ("std".into(), 5, stds(&summary.slope_fcr))],
            ),
            bars(
                "(C) perceived fatigue, Borg CR10 (mean over participants)",
                "CR10",
                vec![("initial".into(), 7, means(&summary.pf_initial)), ("final".into(), 0, means(&summary.pf_final))],
            ),
        ],
        panel_size: (640, 340),
    }
}

/// One of the study's findings checked on the simulation's means.
struct Finding {
    paper: &'static str,
    simulated: String,
    holds: bool,
    why_not: &'static str,
}

const BASELINE: usize = 0;
const PROPORTIONAL: usize = 1;
const INTEGRAL_1S: usize = 2;
const INTEGRAL_2S: usize = 3;
const CONTROL: usize = 4;

/// Why the simulation differs where a finding does not hold: what the model does there.
mod why {
    pub const TASK_ERROR: &str = "every aided law lowers the perturbation by the participant's co-contraction, so an aided \
        participant who co-contracts at all meets a smaller perturbation than in Baseline; compare the sessions' perturbation \
        scale and co-contraction in the table below.";
    pub const COST_BASELINE: &str = "the Baseline participant co-contracts to stiffen the wrist against the full perturbation; \
        a session that costs more had its participant trade effort for a lower error than in Baseline (the cost J weighs \
        both): compare its task error and co-contraction below.";
    pub const COST_INTEGRAL_1S: &str = "the simulated participant is optimal for every law; under an Integral law a pattern \
        can place its co-contraction where it adds least to the moving muscle's drive (co-contraction c on a movement drive r \
        costs (r + c)^2 - r^2 = 2rc + c^2) and still lower the perturbation throughout the window. When the two laws' \
        patterns (their coefficients are in `tracking.csv`) come out alike, so do their costs. The internal model also \
        lacks the EMG envelope's noise, which Proportional passes on to the perturbation and the windows average.";
    pub const COST_ORDER: &str = "the simulated participant is optimal with every window; the 2 s window leaves at least as \
        much freedom to place the co-contraction as the 1 s one (it averages over about one half-cycle of the movement, \
        2.1 s), so Integral 2s may cost as little as Integral 1s or less (the study, too, found no difference between them, \
        p > 0.309). Its Discussion ascribes Integral 2s's higher cost and fatigue to a delay too long to relate one's \
        co-contraction to the perturbation's fall, a limit of learning the model does not have.";
    pub const COST_CONTROL: &str = "without perturbation the participant has no reason to co-contract; a session below \
        Control had to come from a movement cheaper than Control's, through fatigue or that day's strength (which varies \
        by 5 %).";
    pub const SLOPE: &str = "the simulated EMG spectrum only compresses with fatigue (conduction velocity falls with eq 8's V), \
        so fatigue can only lower the simulated median frequency: a fatiguing session's slope is negative, the more so the \
        more it fatigues, and this finding cannot hold by construction. The study saw the median frequency rise and reads \
        a higher slope as more fatigue, which its Discussion ascribes to recruiting more (and faster) motor units as \
        low-level contractions fatigue; that recruitment is not modelled (no source gives its size for the wrist), so the \
        simulated fatigue measure is the most negative slope: see the next line.";
    pub const SLOPE_MAGNITUDE: &str = "the isometric blocks are short (a 2 s hold: three 1 s Welch segments), so a median \
        frequency scatters by several hertz between blocks, of the order of what eq 8's fatigue moves it in six blocks.";
    pub const PF: &str = "perceived fatigue is mapped from the highest eq 8 V of the session, so it follows the activation the \
        participant chose, most of all the level of co-contraction (compare the co-contraction column), while the metabolic \
        cost also follows where in the cycle the co-contraction falls; the MVT blocks' maximal efforts, the same in every \
        session, set a floor under every rating. The study ascribes Integral 2s's higher rating to its delay, too long to \
        relate one's co-contraction to the perturbation's fall, a limit of learning the model does not have.";
    pub const FIRST: &str = "the participant starts each session without co-contraction and uses half of the optimum in the \
        first repetition; a first block as good as the rest means the optimum co-contraction is near zero.";
}

fn findings(s: &Summary) -> Vec<Finding> {
    let e = |k: usize| s.task_error[k].0;
    let c = |k: usize| s.metabolic_cost[k].0;
    let aided = [PROPORTIONAL, INTEGRAL_1S, INTEGRAL_2S];
    let others = [PROPORTIONAL, INTEGRAL_1S, INTEGRAL_2S, CONTROL];
    let fmt = |x: &[(f64, f64); 5], unit: &str| {
        SESSIONS.iter().zip(x).map(|(l, v)| format!("{} {:.3}{unit}", l.name(), v.0)).collect::<Vec<_>>().join(", ")
    };
    let slope_fcr_highest = others.iter().all(|&k| s.slope_fcr[BASELINE].0 > s.slope_fcr[k].0);
    let slope_ecr_highest = others.iter().all(|&k| s.slope_ecr[BASELINE].0 > s.slope_ecr[k].0);
    let slope_fcr_lowest = others.iter().all(|&k| s.slope_fcr[BASELINE].0 < s.slope_fcr[k].0);
    let slope_ecr_lowest = others.iter().all(|&k| s.slope_ecr[BASELINE].0 < s.slope_ecr[k].0);
    let pf = |k: usize| s.pf_final[k].0;
    vec![
        Finding {
            paper: "Task error is higher in Baseline than in every other session (Sec. 3.2, p < 0.001)",
            simulated: fmt(&s.task_error, " deg"),
            holds: others.iter().all(|&k| e(BASELINE) > e(k)),
            why_not: why::TASK_ERROR,
        },
        Finding {
            paper: "Metabolic cost is highest in Baseline (Sec. 3.3)",
            simulated: fmt(&s.metabolic_cost, ""),
            holds: others.iter().all(|&k| c(BASELINE) > c(k)),
            why_not: why::COST_BASELINE,
        },
        Finding {
            paper: "Metabolic cost is lowest in Control (Sec. 3.3)",
            simulated: format!(
                "Control {:.3}, lowest other {:.3}",
                c(CONTROL),
                aided.iter().map(|&k| c(k)).fold(c(BASELINE), f64::min)
            ),
            holds: [BASELINE, PROPORTIONAL, INTEGRAL_1S, INTEGRAL_2S].iter().all(|&k| c(CONTROL) < c(k)),
            why_not: why::COST_CONTROL,
        },
        Finding {
            paper: "Metabolic cost is lower with Integral 1s than with Proportional (Sec. 3.3, p < 0.006)",
            simulated: format!("Proportional {:.3}, Integral 1s {:.3}", c(PROPORTIONAL), c(INTEGRAL_1S)),
            holds: c(INTEGRAL_1S) < c(PROPORTIONAL),
            why_not: why::COST_INTEGRAL_1S,
        },
        Finding {
            paper: "Among the aided sessions metabolic cost is highest with Proportional and lowest with Integral 1s (Sec. 3.3, the means; Integral 2s differs from neither, p > 0.063, p > 0.309)",
            simulated: format!(
                "Proportional {:.3}, Integral 1s {:.3}, Integral 2s {:.3}",
                c(PROPORTIONAL),
                c(INTEGRAL_1S),
                c(INTEGRAL_2S)
            ),
            holds: c(PROPORTIONAL) > c(INTEGRAL_1S)
                && c(PROPORTIONAL) > c(INTEGRAL_2S)
                && c(INTEGRAL_1S) <= c(INTEGRAL_2S),
            why_not: why::COST_ORDER,
        },
        Finding {
            paper: "The median-frequency slope of FCR (flexion) and ECR (extension) is highest in Baseline (Sec. 3.4)",
            simulated: format!("FCR: {}; ECR: {}", fmt(&s.slope_fcr, " Hz/block"), fmt(&s.slope_ecr, " Hz/block")),
            holds: slope_fcr_highest && slope_ecr_highest,
            why_not: why::SLOPE,
        },
        Finding {
            paper: "(the simulation's reading of Sec. 3.4 with a compressing spectrum) the slope is most negative in Baseline",
            simulated: format!("FCR most negative in Baseline: {slope_fcr_lowest}; ECR: {slope_ecr_lowest}"),
            holds: slope_fcr_lowest && slope_ecr_lowest,
            why_not: why::SLOPE_MAGNITUDE,
        },
        Finding {
            paper: "Perceived fatigue at the end is highest in Baseline and lowest, among the aided sessions, with Integral 1s (Sec. 3.5)",
            simulated: fmt(&s.pf_final, ""),
            holds: others.iter().all(|&k| pf(BASELINE) > pf(k))
                && pf(INTEGRAL_1S) < pf(PROPORTIONAL)
                && pf(INTEGRAL_1S) < pf(INTEGRAL_2S),
            why_not: why::PF,
        },
        Finding {
            paper: "The first repetition's task error is higher than the later ones' (Fig. 4, Baseline; the reason it is excluded)",
            simulated: format!(
                "first {:.3} deg, later {:.3} deg (Baseline)",
                s.first_vs_rest_error.0, s.first_vs_rest_error.1
            ),
            holds: s.first_vs_rest_error.0 > s.first_vs_rest_error.1,
            why_not: why::FIRST,
        },
    ]
}

fn report(options: &StiffnessOptions, s: &Summary, statistics: &str) -> String {
    let mut r = String::new();
    let _ = writeln!(r, "# The stiffness-command study, simulated\n");
    let _ = writeln!(
        r,
        "Borzelli et al., J. Neural Eng. 2020 (`emg-stiffness-command-strategies.md`), on {} simulated participants \
         (`exo_sim::wrist`, seed {}, {} internal-model scorings per repetition). Every session: the protocol of Fig. 1F; the \
         tracking blocks under the session's law, the device commanding from the raw EMG through the online chain \
         (`exo_core::cocontraction::EmgCommandChain`). Means over participants and repetitions 2-6, as the study's \
         statistics (first repetition excluded).\n",
        options.participants, options.seed, options.evaluations
    );
    let _ = writeln!(r, "## The study's findings beside the simulation's\n");
    let _ = writeln!(r, "| the study | simulated | holds |\n|---|---|---|");
    let found = findings(s);
    for f in &found {
        let _ = writeln!(r, "| {} | {} | {} |", f.paper, f.simulated, if f.holds { "yes" } else { "**no**" });
    }
    let _ = writeln!(r, "\n### Where the simulation differs, and why\n");
    let mut any = false;
    for f in found.iter().filter(|f| !f.holds) {
        any = true;
        let _ = writeln!(r, "- **{}**: {}", f.paper, f.why_not);
    }
    if !any {
        let _ = writeln!(r, "Every finding holds in the simulation's means.");
    }
    let _ = writeln!(r, "\n## Per session (mean ± std)\n");
    let _ = writeln!(
        r,
        "| session | task error [deg] | metabolic cost | co-contraction | perturbation scale | FCR slope [Hz/block] | ECR slope [Hz/block] | PF_i | PF_f |\n|---|---|---|---|---|---|---|---|---|"
    );
    for (k, law) in SESSIONS.iter().enumerate() {
        let ms = |x: (f64, f64)| format!("{:.3} ± {:.3}", x.0, x.1);
        let _ = writeln!(
            r,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            law.name(),
            ms(s.task_error[k]),
            ms(s.metabolic_cost[k]),
            ms(s.co_contraction[k]),
            ms(s.scale[k]),
            ms(s.slope_fcr[k]),
            ms(s.slope_ecr[k]),
            ms(s.pf_initial[k]),
            ms(s.pf_final[k])
        );
    }
    let _ = writeln!(r, "\n## Statistics (Sec. 2.8)\n");
    r.push_str(statistics);
    let _ = writeln!(
        r,
        "\n## Files\n\n`tracking.csv`, `isometric.csv`, `borg.csv`, `mvt.csv`, `slopes.csv`, `example-p1.csv`; \
         `fig5-example`, `fig8-task-error`, `fig9-metabolic-cost`, `fig10-fatigue` (SVG, PNG); `statistics.json`, \
         `statistics.md`."
    );
    r
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_is_the_sample_std() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, 2.5);
        assert!((s - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!(mean_std(&[]).0.is_nan());
    }

    #[test]
    fn bad_options_are_refused_before_anything_runs() {
        let dir = std::env::temp_dir().join("exo-stiffness-bad-options");
        let mut o = StiffnessOptions::new(&dir);
        o.participants = 0;
        assert!(matches!(run_stiffness(&o), Err(ExperimentError::Invalid { .. })));
        o.participants = 10;
        assert!(run_stiffness(&o).is_err());
        o.participants = 9;
        o.evaluations = 1;
        assert!(run_stiffness(&o).is_err());
        assert!(!dir.join("stiffness").exists());
    }
}
