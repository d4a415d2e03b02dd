//! Ali & Tokhi's upper-limb experiment (`upper-limb-extended-fuzzy.md`, Sec. 3) as one command,
//! `exo experiment upper-limb`: the exoskeleton's PID and extended fuzzy controllers at the three
//! strength conditions of Table 9 on the Fig. 11 raise-and-hold of the shoulder, plus the human
//! alone (no exoskeleton torque) at conditions 1 and 2 as the reference, on the simulated arm of
//! [`exo_sim::arm`].
//!
//! Writes under `OUT/upper-limb/`: per trial `<law>-c<k>.csv` (100 Hz: desired and actual
//! flexion, error, the human's and the exoskeleton's shoulder torque); `summary.csv` and
//! `summary.json` (one row per trial: RMSE, eq 8; MAE, eq 9, the maximum absolute error; MAT,
//! eq 10, the largest |torque| of the static hold, and the mean hold torques); `fig12-pid` and
//! `fig14-fuzzy` (the paper's Figs. 12 and 14: trajectory, error, torque, one line per
//! condition) and `tables` (Tables 12-13 beside the paper's) as SVG and PNG; and `report.md`,
//! the paper's values and statements beside the simulation's, with the reason of every gap over
//! 25 %. The arm is deterministic and a trial takes well under a second, so a re-run recomputes
//! everything.
//!
//! Beyond the paper (its stated future work), condition 4: a human whose shoulder strength falls
//! with eq 8's fatigue over repeated raise-hold-lower-rest cycles ([`exo_sim::arm::experiment::
//! run_fatigue_trial`]), alone, with the exoskeleton assisting only the growing deficit, and with
//! each law plus the deficit: `fatigue-<variant>.csv` (10 Hz, with V and the strength),
//! `fatigue-cycles.csv` (per cycle) and `fig-fatigue` (SVG and PNG), and a section of the report.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use exo_sim::arm::control::{ExtendedFuzzyGains, PidGains};
use exo_sim::arm::experiment::{ExoLaw, FatigueCondition, FatigueTrial, Trial, run_fatigue_trial, run_trial};
use exo_sim::arm::{ArmSettings, Condition, FIG_11_DURATION, FlexionTrajectory};
use serde::Serialize;

use crate::ExperimentError;
use crate::figures::{Bars, Figure, Line, Mark, Panel, save};
use crate::files::{write_atomic, write_json};
use crate::paper::{EXPLAIN_ABOVE, upper_limb as paper};
use crate::parallel::{parallel_map, workers};

/// The static hold starts where Fig. 11's movement ends ("no joint movement from second 10").
const HOLD_FROM_S: f64 = 10.0;

/// The last part of the hold, over which the mean torques are taken (the stop's transient over;
/// PID's integral still shifts the load onto the exoskeleton there).
const SETTLED_FROM_S: f64 = 15.0;

/// Series kept every this many 1 ms steps (100 Hz).
const DECIMATE: usize = 10;

/// What to run.
#[derive(Debug, Clone)]
pub struct UpperLimbOptions {
    /// Output folder; the experiment writes into `out/upper-limb`.
    pub out: PathBuf,
    /// Length of each trial, s (at most Fig. 11's 20 s; shorter ones end in the movement or early
    /// in the hold).
    pub duration_s: f64,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Cycles of condition 4, the fatiguing human (0: not run).
    pub fatigue_cycles: u32,
}

impl UpperLimbOptions {
    /// The paper's experiment into `out`.
    pub fn new(out: &Path) -> Self {
        Self { out: out.to_owned(), duration_s: FIG_11_DURATION, threads: 0, fatigue_cycles: 8 }
    }
}

/// The exoskeleton laws of the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UpperLimbLaw {
    /// No exoskeleton torque: the human alone.
    None,
    /// The PID baseline (Table 10's role; [`PidGains::FLEXION`]).
    Pid,
    /// The extended fuzzy controller (Table 11's role; [`ExtendedFuzzyGains::FLEXION`]).
    Fuzzy,
}

impl UpperLimbLaw {
    fn id(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Pid => "pid",
            Self::Fuzzy => "fuzzy",
        }
    }

    fn label(self) -> &'static str {
        match self {
            Self::None => "human alone",
            Self::Pid => "PID",
            Self::Fuzzy => "extended fuzzy",
        }
    }

    fn law(self) -> ExoLaw {
        match self {
            Self::None => ExoLaw::None,
            Self::Pid => ExoLaw::Pid(PidGains::FLEXION),
            Self::Fuzzy => ExoLaw::ExtendedFuzzy(ExtendedFuzzyGains::FLEXION),
        }
    }
}

/// One trial's measures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UpperLimbRow {
    /// The law.
    pub law: UpperLimbLaw,
    /// Table 9's condition, 1-3.
    pub condition: u8,
    /// The human's strength, fraction of full.
    pub human_strength: f64,
    /// Eq 8 over the trial, deg.
    pub rmse_deg: f64,
    /// Eq 9 (the largest |error|) over the trial, deg.
    pub mae_deg: f64,
    /// The mean |error| over the trial, deg (not the paper's).
    pub mean_abs_error_deg: f64,
    /// Eq 10 of the human's shoulder over the static hold, N m.
    pub mat_human_nm: f64,
    /// Eq 10 of the exoskeleton over the static hold, N m.
    pub mat_exo_nm: f64,
    /// The human's mean shoulder torque from 15 s, N m.
    pub hold_mean_human_nm: f64,
    /// The exoskeleton's mean torque from 15 s, N m.
    pub hold_mean_exo_nm: f64,
    /// The trial's series file, relative to the experiment's folder.
    pub series: String,
}

/// What the experiment wrote.
#[derive(Debug, Clone)]
pub struct UpperLimbOutcome {
    /// One row per trial.
    pub rows: Vec<UpperLimbRow>,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// The report's text (also in `report.md`).
    pub report: String,
}

/// The trials: the two laws at each condition, the human alone at conditions 1 and 2 (at 3 it
/// is condition 2: without a law there is no assistive torque either).
fn trials() -> Vec<(UpperLimbLaw, Condition)> {
    let mut v = vec![(UpperLimbLaw::None, Condition::FullStrength), (UpperLimbLaw::None, Condition::Weakened)];
    for law in [UpperLimbLaw::Pid, UpperLimbLaw::Fuzzy] {
        v.extend(Condition::ALL.map(|c| (law, c)));
    }
    v
}

fn condition_number(c: Condition) -> u8 {
    match c {
        Condition::FullStrength => 1,
        Condition::Weakened => 2,
        Condition::WeakenedAssisted => 3,
    }
}

fn mean_from(trial: &Trial, values: &[f64], from: f64) -> f64 {
    let (sum, n) = trial
        .time
        .iter()
        .zip(values)
        .filter(|(t, _)| **t >= from)
        .fold((0.0, 0_usize), |(s, n), (_, v)| (s + v, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

fn series_csv(trial: &Trial) -> String {
    let mut s = String::from("t_s,desired_deg,flexion_deg,error_deg,human_torque_nm,exo_torque_nm\n");
    for k in 0..trial.time.len() {
        let _ = writeln!(
            s,
            "{:.3},{:.6},{:.6},{:.6},{:.6},{:.6}",
            trial.time[k],
            trial.desired_deg[k],
            trial.flexion_deg[k],
            trial.desired_deg[k] - trial.flexion_deg[k],
            trial.human_torque[k],
            trial.exo_torque[k]
        );
    }
    s
}

/// Runs the experiment and writes its files; the first failing trial is the error.
pub fn run_upper_limb(options: &UpperLimbOptions) -> Result<UpperLimbOutcome, ExperimentError> {
    let d = options.duration_s;
    if !(d.is_finite() && d > 0.0 && d <= FIG_11_DURATION) {
        return Err(ExperimentError::Invalid {
            setting: "the upper-limb trial length".into(),
            value: d.to_string(),
            allowed: "in (0, 20] s (Fig. 11)",
        });
    }
    let dir = options.out.join("upper-limb");
    let specs = trials();
    let results = parallel_map(&specs, workers(options.threads), |&(law, condition)| {
        let name = format!("{}-c{}", law.id(), condition_number(condition));
        eprintln!("upper-limb {} condition {}: running", law.label(), condition_number(condition));
        run_trial(condition, law.law(), ArmSettings::default(), d, HOLD_FROM_S, DECIMATE)
            .map(|t| (name.clone(), t))
            .map_err(|e| ExperimentError::Run { trial: format!("upper-limb {name}"), reason: e.to_string() })
    });
    let mut files = Vec::new();
    let mut rows = Vec::new();
    let mut series = Vec::new();
    for (&(law, condition), result) in specs.iter().zip(results) {
        let (name, trial) = result?;
        let file = format!("{name}.csv");
        let path = dir.join(&file);
        write_atomic(&path, series_csv(&trial).as_bytes())?;
        files.push(path);
        rows.push(UpperLimbRow {
            law,
            condition: condition_number(condition),
            human_strength: condition.human_strength(),
            rmse_deg: trial.rmse_deg,
            mae_deg: trial.mae_deg,
            mean_abs_error_deg: trial.mean_abs_error_deg,
            mat_human_nm: trial.hold_human_torque,
            mat_exo_nm: trial.hold_exo_torque,
            hold_mean_human_nm: mean_from(&trial, &trial.human_torque, SETTLED_FROM_S),
            hold_mean_exo_nm: mean_from(&trial, &trial.exo_torque, SETTLED_FROM_S),
            series: file,
        });
        series.push((law, condition_number(condition), trial));
    }
    let summary = dir.join("summary.json");
    write_json(&summary, &rows)?;
    files.push(summary);
    let csv = dir.join("summary.csv");
    write_atomic(&csv, summary_csv(&rows).as_bytes())?;
    files.push(csv);
    for (law, stem, figure) in
        [(UpperLimbLaw::Pid, "fig12-pid", "Fig. 12"), (UpperLimbLaw::Fuzzy, "fig14-fuzzy", "Fig. 14")]
    {
        files.extend(save(&trial_figure(law, figure, &series), &dir.join(stem))?);
    }
    files.extend(save(&tables_figure(&rows), &dir.join("tables"))?);
    let mut report = report(&rows, d);
    if options.fatigue_cycles > 0 {
        let (written, section) = fatigue(options, &dir)?;
        files.extend(written);
        report.push_str(&section);
    }
    let path = dir.join("report.md");
    write_atomic(&path, report.as_bytes())?;
    files.push(path);
    Ok(UpperLimbOutcome { rows, files, report })
}

fn summary_csv(rows: &[UpperLimbRow]) -> String {
    let mut s = String::from(
        "law,condition,human_strength,rmse_deg,mae_deg,mean_abs_error_deg,mat_human_nm,mat_exo_nm,hold_mean_human_nm,hold_mean_exo_nm,series\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{}",
            r.law.id(),
            r.condition,
            r.human_strength,
            r.rmse_deg,
            r.mae_deg,
            r.mean_abs_error_deg,
            r.mat_human_nm,
            r.mat_exo_nm,
            r.hold_mean_human_nm,
            r.hold_mean_exo_nm,
            r.series
        );
    }
    s
}

/// Figs. 12 / 14: (a) trajectory, (b) error, (c) torque, one colour per condition.
fn trial_figure(law: UpperLimbLaw, figure: &str, series: &[(UpperLimbLaw, u8, Trial)]) -> Figure {
    let mine: Vec<_> = series.iter().filter(|(l, _, _)| *l == law).collect();
    let mut trajectory = Panel {
        title: "(a) trajectory tracking".into(),
        x_label: "time [s]".into(),
        y_label: "shoulder flexion [deg]".into(),
        ..Panel::default()
    };
    let mut error = Panel {
        title: "(b) error, desired - actual".into(),
        x_label: "time [s]".into(),
        y_label: "error [deg]".into(),
        legend_up: true,
        ..Panel::default()
    };
    let mut torque = Panel {
        title: "(c) shoulder flexion torque (solid: human, dashed: exoskeleton)".into(),
        x_label: "time [s]".into(),
        y_label: "torque [N m]".into(),
        legend_up: true,
        ..Panel::default()
    };
    if let Some((_, _, first)) = mine.first() {
        trajectory.lines.push(Line {
            label: "desired (Fig. 11)".into(),
            x: first.time.clone(),
            y: first.desired_deg.clone(),
            color: 7,
            dashed: true,
        });
    }
    for (_, c, t) in &mine {
        let color = usize::from(*c) - 1;
        let line = |label: String, y: Vec<f64>, dashed: bool| Line { label, x: t.time.clone(), y, color, dashed };
        trajectory.lines.push(line(format!("condition {c}"), t.flexion_deg.clone(), false));
        let error_deg = t.desired_deg.iter().zip(&t.flexion_deg).map(|(d, a)| d - a).collect();
        error.lines.push(line(format!("condition {c}"), error_deg, false));
        torque.lines.push(line(format!("human, condition {c}"), t.human_torque.clone(), false));
        torque.lines.push(line(format!("exoskeleton, condition {c}"), t.exo_torque.clone(), true));
    }
    let hold = |label: &str| Mark::Vertical { x: HOLD_FROM_S, label: label.into(), color: 7 };
    trajectory.marks.push(hold("hold from 10 s"));
    torque.marks.push(Mark::Horizontal {
        y: paper::HOLD_HUMAN_UNASSISTED_NM,
        label: "paper: human hold, conditions 1-2".into(),
    });
    if law == UpperLimbLaw::Pid {
        torque.marks.push(Mark::Horizontal {
            y: paper::HOLD_HUMAN_ASSISTED_PID_NM,
            label: "paper: human hold, condition 3".into(),
        });
        torque
            .marks
            .push(Mark::Horizontal { y: paper::HOLD_EXO_PID_NM, label: "paper: exoskeleton hold, condition 3".into() });
    }
    Figure {
        title: format!("{figure}: the exoskeleton with {} at Table 9's three conditions (simulated)", law.label()),
        columns: 1,
        panels: vec![trajectory, error, torque],
        panel_size: (1100, 360),
    }
}

/// Tables 12-13 as bars: exo beside the paper, per (law, condition).
fn tables_figure(rows: &[UpperLimbRow]) -> Figure {
    let laws = [UpperLimbLaw::Pid, UpperLimbLaw::Fuzzy];
    let mut categories = Vec::new();
    let (mut rmse, mut rmse_paper, mut mae, mut mae_paper) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut human, mut exo) = (Vec::new(), Vec::new());
    for law in laws {
        for c in 1..=3_u8 {
            let Some(r) = rows.iter().find(|r| r.law == law && r.condition == c) else { continue };
            categories.push(format!("{} c{c}", if law == UpperLimbLaw::Pid { "PID" } else { "fuzzy" }));
            let (p_rmse, p_mae) = paper::table_12(law == UpperLimbLaw::Pid, c);
            rmse.push(r.rmse_deg);
            rmse_paper.push(p_rmse);
            mae.push(r.mae_deg);
            mae_paper.push(p_mae);
            human.push(r.mat_human_nm);
            exo.push(r.mat_exo_nm);
        }
    }
    let bars = |title: &str, y: &str, series: Vec<(String, usize, Vec<f64>)>| Panel {
        title: title.into(),
        x_label: "law, condition".into(),
        y_label: y.into(),
        bars: Some(Bars { categories: categories.clone(), series }),
        legend_up: true,
        ..Panel::default()
    };
    Figure {
        title: "Tables 12-13: tracking error and holding torque, simulation beside the paper".into(),
        columns: 3,
        panels: vec![
            bars("RMSE, eq 8", "RMSE [deg]", vec![("exo".into(), 0, rmse), ("paper (Table 12)".into(), 1, rmse_paper)]),
            bars(
                "MAE, eq 9 (maximum)",
                "MAE [deg]",
                vec![("exo".into(), 0, mae), ("paper (Table 12)".into(), 1, mae_paper)],
            ),
            bars(
                "MAT, eq 10, over the static hold",
                "torque [N m]",
                vec![("human".into(), 2, human), ("exoskeleton".into(), 4, exo)],
            ),
        ],
        panel_size: (560, 420),
    }
}

fn row(rows: &[UpperLimbRow], law: UpperLimbLaw, condition: u8) -> Option<&UpperLimbRow> {
    rows.iter().find(|r| r.law == law && r.condition == condition)
}

fn difference(exo: f64, paper: f64) -> Option<f64> {
    (paper != 0.0 && exo.is_finite()).then(|| (exo - paper) / paper)
}

fn pct(d: Option<f64>) -> String {
    d.map_or_else(|| "-".into(), |d| format!("{:+.1} %", d * 100.0))
}

fn report(rows: &[UpperLimbRow], duration: f64) -> String {
    let mut md = String::new();
    let _ =
        writeln!(md, "# `upper-limb`: Ali & Tokhi's upper-limb exoskeleton (Sec. 3, Tables 12-13, Figs. 12 and 14)\n");
    let _ = writeln!(
        md,
        "The simulated arm of `exo_sim::arm` (de Leva segments of a 1.75 m, 75 kg subject, aluminium exoskeleton links, \
         the human as the fuzzy PD of Sec. 2.5 scaled by Table 9's strength), the Fig. 11 shoulder flexion from 0 to 90 deg \
         in 10 s (minimum jerk), held to {duration:.0} s. Sec. 2.5's signal flow: each law's command is added to the human's \
         and sent to the human, the sum scaled by the strength; the exoskeleton's own torque is the assistive block, \
         Table 9's share of that command (30 % in condition 3). 'Human' below is the shoulder's torque (the law's \
         command in it), 'exoskeleton' the assistive block's, as the paper's Table 13 has them. Written by `exo experiment \
         upper-limb`; every number below is computed from `summary.json` in this folder. MAE is eq 9, the paper's \
         *maximum* absolute error; MAT is eq 10, the largest |torque| of the static hold (from 10 s).\n"
    );
    let _ = writeln!(md, "## Table 12: tracking\n");
    let _ = writeln!(md, "| condition | law | RMSE paper | RMSE exo | difference | MAE paper | MAE exo | difference |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let mut gaps = Vec::new();
    for law in [UpperLimbLaw::Pid, UpperLimbLaw::Fuzzy] {
        for c in 1..=3_u8 {
            let Some(r) = row(rows, law, c) else { continue };
            let (p_rmse, p_mae) = paper::table_12(law == UpperLimbLaw::Pid, c);
            let (d_rmse, d_mae) = (difference(r.rmse_deg, p_rmse), difference(r.mae_deg, p_mae));
            for d in [d_rmse, d_mae] {
                if d.is_some_and(|d| d.abs() > EXPLAIN_ABOVE) && !gaps.contains(&paper::notes::TRACKING) {
                    gaps.push(paper::notes::TRACKING);
                }
            }
            let _ = writeln!(
                md,
                "| {c} | {} | {p_rmse:.4} | {:.4} | {} | {p_mae:.3} | {:.4} | {} |",
                law.label(),
                r.rmse_deg,
                pct(d_rmse),
                r.mae_deg,
                pct(d_mae)
            );
        }
    }
    let _ = writeln!(md, "\nTable 12 is damaged in the text: {}\n", paper::notes::TABLE_12_RECONSTRUCTION);
    let _ = writeln!(md, "## Table 13: torque of the static hold\n");
    let _ = writeln!(
        md,
        "| condition | law | MAT human | MAT exoskeleton | mean human from 15 s | mean exoskeleton from 15 s |\n|---|---|---|---|---|---|"
    );
    for law in [UpperLimbLaw::None, UpperLimbLaw::Pid, UpperLimbLaw::Fuzzy] {
        for c in 1..=3_u8 {
            let Some(r) = row(rows, law, c) else { continue };
            let _ = writeln!(
                md,
                "| {c} | {} | {:.2} N m | {:.2} N m | {:.2} N m | {:.2} N m |",
                law.label(),
                r.mat_human_nm,
                r.mat_exo_nm,
                r.hold_mean_human_nm,
                r.hold_mean_exo_nm
            );
        }
    }
    let _ = writeln!(md, "\n## The paper's statements\n");
    let _ = writeln!(md, "| statement | paper | exo | holds here |\n|---|---|---|---|");
    let yes = |b: bool| if b { "yes" } else { "no" };
    for law in [UpperLimbLaw::Pid, UpperLimbLaw::Fuzzy] {
        let r: Vec<_> = (1..=3).filter_map(|c| row(rows, law, c)).collect();
        if let [c1, c2, c3] = r.as_slice() {
            // Better by more than 1 %: condition 3 restoring condition 1 exactly is a tie.
            let best = c3.rmse_deg < 0.99 * c1.rmse_deg && c3.rmse_deg < 0.99 * c2.rmse_deg;
            let tie = (c3.rmse_deg - c1.rmse_deg).abs() <= 0.01 * c1.rmse_deg;
            let worst = c2.rmse_deg > c1.rmse_deg
                && c2.rmse_deg > c3.rmse_deg
                && c2.mae_deg > c1.mae_deg
                && c2.mae_deg > c3.mae_deg;
            let _ = writeln!(
                md,
                "| {}: condition 3 tracks best (RMSE) | yes | c1 {:.4}, c2 {:.4}, c3 {:.4} deg | {} |",
                law.label(),
                c1.rmse_deg,
                c2.rmse_deg,
                c3.rmse_deg,
                if best {
                    "yes"
                } else if tie {
                    "no: ties with condition 1 (within 1 %)"
                } else {
                    "no"
                }
            );
            let _ = writeln!(
                md,
                "| {}: condition 2 tracks worst (RMSE and MAE) | yes | MAE c1 {:.4}, c2 {:.4}, c3 {:.4} deg | {} |",
                law.label(),
                c1.mae_deg,
                c2.mae_deg,
                c3.mae_deg,
                yes(worst)
            );
            if !best && !gaps.contains(&paper::notes::CONDITION_3) {
                gaps.push(paper::notes::CONDITION_3);
            }
        }
    }
    let ratio = |f: fn(&UpperLimbRow) -> f64| {
        let r: Vec<f64> = (1..=3)
            .filter_map(|c| Some(f(row(rows, UpperLimbLaw::Pid, c)?) / f(row(rows, UpperLimbLaw::Fuzzy, c)?)))
            .collect();
        (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
    };
    for (what, value) in [("RMSE", ratio(|r| r.rmse_deg)), ("MAE", ratio(|r| r.mae_deg))] {
        if let Some(v) = value {
            let d = difference(v - 1.0, paper::PID_OVER_FUZZY_ERROR - 1.0);
            let close = d.is_some_and(|d| d.abs() <= EXPLAIN_ABOVE);
            let _ = writeln!(
                md,
                "| PID's {what} above the fuzzy controller's (mean over the conditions) | about +50 % | {:+.0} % | {} |",
                (v - 1.0) * 100.0,
                yes(close)
            );
            if !close && !gaps.contains(&paper::notes::TRACKING) {
                gaps.push(paper::notes::TRACKING);
            }
        }
    }
    if let (Some(p), Some(f)) = (row(rows, UpperLimbLaw::Pid, 3), row(rows, UpperLimbLaw::Fuzzy, 3)) {
        let v = f.mat_exo_nm / p.mat_exo_nm - 1.0;
        let d = difference(v, paper::FUZZY_OVER_PID_EXO_TORQUE - 1.0);
        let _ = writeln!(
            md,
            "| the fuzzy controller's exoskeleton torque above PID's (MAT, condition 3) | about +29 % | {:+.0} % | {} |",
            v * 100.0,
            yes(d.is_some_and(|d| d.abs() <= EXPLAIN_ABOVE))
        );
        if d.is_some_and(|d| d.abs() > EXPLAIN_ABOVE) {
            gaps.push(paper::notes::EXO_TORQUE_RATIO);
        }
    }
    for (what, law, c, paper_value, exo) in [
        ("human hold torque, condition 1 (PID)", UpperLimbLaw::Pid, 1, paper::HOLD_HUMAN_UNASSISTED_NM, true),
        ("human hold torque, condition 2 (PID)", UpperLimbLaw::Pid, 2, paper::HOLD_HUMAN_UNASSISTED_NM, true),
        ("human hold torque, condition 3 (PID)", UpperLimbLaw::Pid, 3, paper::HOLD_HUMAN_ASSISTED_PID_NM, true),
        ("exoskeleton hold torque, condition 3 (PID)", UpperLimbLaw::Pid, 3, paper::HOLD_EXO_PID_NM, false),
        ("human alone, hold torque, condition 1", UpperLimbLaw::None, 1, paper::HOLD_HUMAN_UNASSISTED_NM, true),
    ] {
        let Some(r) = row(rows, law, c) else { continue };
        let v = if exo { r.mat_human_nm } else { r.mat_exo_nm };
        let d = difference(v, paper_value);
        let close = d.is_some_and(|d| d.abs() <= EXPLAIN_ABOVE);
        let _ = writeln!(md, "| {what} | {paper_value} N m | {v:.2} N m ({}) | {} |", pct(d), yes(close));
        if !close && !gaps.contains(&paper::notes::HOLD_TORQUE) {
            gaps.push(paper::notes::HOLD_TORQUE);
        }
    }
    let _ = writeln!(md);
    if !gaps.is_empty() {
        let _ = writeln!(md, "## Why the simulation differs from the paper\n");
        for g in gaps {
            let _ = writeln!(md, "- {g}\n");
        }
    }
    md
}

/// Condition 4's variants: (file id, label, law, assist the deficit).
const FATIGUE_VARIANTS: [(&str, &str, UpperLimbLaw, bool); 4] = [
    ("alone", "human alone", UpperLimbLaw::None, false),
    ("deficit", "deficit only", UpperLimbLaw::None, true),
    ("pid", "PID + deficit", UpperLimbLaw::Pid, true),
    ("fuzzy", "extended fuzzy + deficit", UpperLimbLaw::Fuzzy, true),
];

/// Runs condition 4; its files and its report section.
fn fatigue(options: &UpperLimbOptions, dir: &Path) -> Result<(Vec<PathBuf>, String), ExperimentError> {
    if options.fatigue_cycles > 1000 {
        return Err(ExperimentError::Invalid {
            setting: "the fatigue cycles".into(),
            value: options.fatigue_cycles.to_string(),
            allowed: "at most 1000",
        });
    }
    let fail = |what: &str, e: exo_sim::arm::ArmError| ExperimentError::Run {
        trial: format!("upper-limb fatigue {what}"),
        reason: e.to_string(),
    };
    let condition = FatigueCondition::shoulder().map_err(|e| fail("model", e))?;
    let trajectory = FlexionTrajectory { repetitions: options.fatigue_cycles, ..FlexionTrajectory::default() };
    let settings = ArmSettings { trajectory, ..ArmSettings::default() };
    let results = parallel_map(&FATIGUE_VARIANTS, workers(options.threads), |&(id, label, law, assist)| {
        eprintln!("upper-limb fatigue, {label}: running {} cycles", options.fatigue_cycles);
        run_fatigue_trial(law.law(), assist, settings, condition, 100).map_err(|e| fail(id, e))
    });
    let mut files = Vec::new();
    let mut runs: Vec<(&str, &str, FatigueTrial)> = Vec::new();
    let mut cycles =
        String::from("variant,cycle,rmse_deg,mae_deg,mat_human_nm,mat_exo_nm,v_end_of_hold,strength_end_of_hold\n");
    for (&(id, label, _, _), result) in FATIGUE_VARIANTS.iter().zip(results) {
        let run = result?;
        let mut csv =
            String::from("t_s,desired_deg,flexion_deg,error_deg,human_torque_nm,exo_torque_nm,fatigue,strength\n");
        let t = &run.trial;
        for k in 0..t.time.len() {
            let _ = writeln!(
                csv,
                "{:.3},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                t.time[k],
                t.desired_deg[k],
                t.flexion_deg[k],
                t.desired_deg[k] - t.flexion_deg[k],
                t.human_torque[k],
                t.exo_torque[k],
                run.fatigue[k],
                run.strength[k]
            );
        }
        let path = dir.join(format!("fatigue-{id}.csv"));
        write_atomic(&path, csv.as_bytes())?;
        files.push(path);
        for (k, c) in run.cycles.iter().enumerate() {
            let _ = writeln!(
                cycles,
                "{id},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                k + 1,
                c.rmse_deg,
                c.mae_deg,
                c.hold_human_torque,
                c.hold_exo_torque,
                c.v_end_of_hold,
                c.strength_end_of_hold
            );
        }
        runs.push((id, label, run));
    }
    let path = dir.join("fatigue-cycles.csv");
    write_atomic(&path, cycles.as_bytes())?;
    files.push(path);
    files.extend(save(&fatigue_figure(&runs), &dir.join("fig-fatigue"))?);
    Ok((files, fatigue_report(&runs, &condition, &trajectory)))
}

fn fatigue_figure(runs: &[(&str, &str, FatigueTrial)]) -> Figure {
    let panel = |title: &str, y: &str, pick: &dyn Fn(&FatigueTrial) -> Vec<f64>| Panel {
        title: title.into(),
        x_label: "time [s]".into(),
        y_label: y.into(),
        lines: runs
            .iter()
            .enumerate()
            .map(|(i, (_, label, run))| Line {
                label: (*label).into(),
                x: run.trial.time.clone(),
                y: pick(run),
                color: i,
                dashed: false,
            })
            .collect(),
        legend_up: true,
        ..Panel::default()
    };
    let categories: Vec<String> =
        runs.first().map_or_else(Vec::new, |(_, _, r)| (1..=r.cycles.len()).map(|k| k.to_string()).collect());
    let rmse = Panel {
        title: "tracking per cycle, eq 8".into(),
        x_label: "cycle".into(),
        y_label: "RMSE [deg]".into(),
        bars: Some(Bars {
            categories,
            series: runs
                .iter()
                .enumerate()
                .map(|(i, (_, label, r))| ((*label).to_owned(), i, r.cycles.iter().map(|c| c.rmse_deg).collect()))
                .collect(),
        }),
        legend_up: true,
        ..Panel::default()
    };
    Figure {
        title: "Condition 4 (beyond the paper): a human tiring over repeated raise-and-hold cycles".into(),
        columns: 2,
        panels: vec![
            panel("fatigue index V (eq 8)", "V", &|r| r.fatigue.clone()),
            panel("the human's shoulder strength", "fraction of full", &|r| r.strength.clone()),
            panel("the human's shoulder torque", "torque [N m]", &|r| r.trial.human_torque.clone()),
            panel("the exoskeleton's torque", "torque [N m]", &|r| r.trial.exo_torque.clone()),
            panel("error, desired - actual", "error [deg]", &|r| {
                r.trial.desired_deg.iter().zip(&r.trial.flexion_deg).map(|(d, a)| d - a).collect()
            }),
            rmse,
        ],
        panel_size: (700, 340),
    }
}

fn fatigue_report(runs: &[(&str, &str, FatigueTrial)], condition: &FatigueCondition, t: &FlexionTrajectory) -> String {
    let mut md = String::new();
    let p = &condition.params;
    let _ = writeln!(md, "## Beyond the paper: a fatiguing human (condition 4)\n");
    let _ = writeln!(
        md,
        "The paper's future work: the human's shoulder strength falls with fatigue, s = 1 - {:.1} V, V from eq 8 of the \
         MFAC paper (C_F = {:.1} s, R = {}, M_th = {}) on the shoulder's activation |tau_h| / (s * Table 8's capacity); \
         {} cycles of a {:.0} s raise to 90 deg, a {:.0} s hold, a {:.0} s lowering and a {:.0} s rest. 'Deficit' is the \
         exoskeleton giving condition 3's (1 - s) / s of the human's torque as s falls. Data: `fatigue-cycles.csv`, \
         `fatigue-*.csv`, `fig-fatigue.png`.\n",
        condition.strength_loss,
        p.c_f(),
        p.r(),
        p.m_th(),
        t.repetitions,
        t.rise_time,
        t.hold_time,
        t.rise_time,
        t.rest_time
    );
    let _ = writeln!(
        md,
        "| variant | RMSE cycle 1 | RMSE last | MAT human cycle 1 | MAT human last | MAT exoskeleton last | V end of last hold | strength |\n|---|---|---|---|---|---|---|---|"
    );
    for (_, label, run) in runs {
        let (Some(first), Some(last)) = (run.cycles.first(), run.cycles.last()) else { continue };
        let _ = writeln!(
            md,
            "| {label} | {:.4} deg | {:.4} deg | {:.2} N m | {:.2} N m | {:.2} N m | {:.3} | {:.3} |",
            first.rmse_deg,
            last.rmse_deg,
            first.hold_human_torque,
            last.hold_human_torque,
            last.hold_exo_torque,
            last.v_end_of_hold,
            last.strength_end_of_hold
        );
    }
    let _ = writeln!(
        md,
        "\nAlone, the human tires over the first cycles until the rests' recovery balances the holds (eq 8's periodic \
         steady state), loses strength and tracks worse each cycle. Assisting the deficit keeps the tracking the same every \
         cycle and lowers the human's torque, the exoskeleton's share growing with V; the human still tires (its \
         activation stays the fresh one's, where alone it rises as the strength falls), only slower. With a law the \
         command at the hold is the same static load, so the fatigue is the deficit-only one; the laws differ in \
         tracking, as in conditions 1-3.\n"
    );
    md
}
