//! Table I of the MFAC paper (Sec. III-B): the RMSE between the measured muscle activation (the
//! normalised EMG envelope, eq 7) and the GPR's estimate (eq 18), per subject and motion M1-M4,
//! on the training and the test half of each motion.
//!
//! For each subject it records the four training motions with the simulator (`exo sim record`,
//! device not worn), fits the subject's model with the Python pipeline (`exo-train`: Fig. 5's
//! processing, scikit-learn's GPR, 250 points per motion and half), and reads the RMSEs from
//! the report `exo-train` writes beside the model. The model is left under
//! `OUT/table1/models/<subject>.gpr.json`, where the other experiments find it for S2 and S3.
//! A re-run reuses a subject whose model, report and inputs (subject, seed, trainer) are
//! unchanged.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use exo_sim::SubjectSpec;
use serde::{Deserialize, Serialize};

use crate::ExperimentError;
use crate::figures::{Bars, Figure, Panel, save};
use crate::files::{digest, read_bounded, stamp_matches, write_atomic, write_json, write_stamp};
use crate::paper::{self, EXPLAIN_ABOVE, TABLE_I};
use crate::parallel::{parallel_map, workers};

/// The motions of Table I, in its column order, and the pooled total.
pub const MOTIONS: [&str; 4] = ["M1", "M2", "M3", "M4"];

/// How Table I runs.
#[derive(Debug, Clone)]
pub struct Table1Options {
    /// Output folder (the table goes into `OUT/table1/`).
    pub out: PathBuf,
    /// Subjects (`s1`, `s2`, `s3`).
    pub subjects: Vec<String>,
    /// Seed of the recordings and of the optimiser's restarts.
    pub seed: u64,
    /// The `exo-train` executable.
    pub exo_train: PathBuf,
    /// Worker threads (0: one per core).
    pub threads: usize,
    /// Print progress on stderr.
    pub progress: bool,
}

/// Where `exo-train` is: `$EXO_TRAIN`, else `exo-train` on `PATH`.
pub fn find_exo_train() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("EXO_TRAIN") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("exo-train")).find(|p| p.is_file())
}

/// One cell pair of Table I: a subject's RMSE for one motion (or the total) and split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Row {
    /// `s1`, `s2`, `s3`.
    pub subject: String,
    /// `M1` ... `M4`, or `total`.
    pub motion: String,
    /// `train` or `test`.
    pub split: String,
    /// The RMSE of the subject's model here.
    pub rmse: f64,
    /// The paper's.
    pub rmse_paper: f64,
}

/// What Table I wrote.
#[derive(Debug, Clone)]
pub struct Table1Outcome {
    /// Its cells.
    pub rows: Vec<Table1Row>,
    /// Per subject, the model file.
    pub models: Vec<(String, PathBuf)>,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// `report.md`.
    pub report: String,
}

/// The part of `exo-train`'s report Table I reads.
#[derive(Debug, Deserialize)]
struct TrainReport {
    motions: std::collections::BTreeMap<String, Rmse>,
    total: Rmse,
    kernel: String,
}

#[derive(Debug, Deserialize)]
struct Rmse {
    rmse_train: f64,
    rmse_test: f64,
}

/// Records and trains `subject` under `dir` (or reuses what is there); its cells and kernel.
fn subject_cells(
    subject: &str,
    options: &Table1Options,
    dir: &Path,
) -> Result<(Vec<Table1Row>, String), ExperimentError> {
    let preset = crate::paper_subject(subject, "subject")?;
    let model = dir.join("models").join(format!("{subject}.gpr.json"));
    let report = dir.join(format!("{subject}.train.json"));
    let stamp_path = dir.join(format!("{subject}.stamp.json"));
    let key = digest(&[
        subject.as_bytes(),
        &options.seed.to_le_bytes(),
        options.exo_train.to_string_lossy().as_bytes(),
        env!("CARGO_PKG_VERSION").as_bytes(),
    ]);
    let reusable = model.is_file() && report.is_file() && stamp_matches(&stamp_path, &key);
    if !reusable {
        let rec_name = format!("{subject}-rec");
        let rec = dir.join(&rec_name);
        // The recording depends on the subject and seed only: kept across a failed or changed fit.
        let rec_key = digest(&[subject.as_bytes(), &options.seed.to_le_bytes(), env!("CARGO_PKG_VERSION").as_bytes()]);
        let rec_stamp = dir.join(format!("{subject}-rec.stamp.json"));
        if !stamp_matches(&rec_stamp, &rec_key) {
            if options.progress {
                eprintln!("table1: recording {subject}'s motions M1-M4 (seed {})", options.seed);
            }
            let _ = std::fs::remove_dir_all(&rec);
            let spec = SubjectSpec::preset(preset);
            let record_options = exo_sim::record::RecordOptions { seed: options.seed, ..Default::default() };
            exo_sim::record::record(&spec, exo_sim::TEMPLATE_URDF, &rec, &record_options)
                .map_err(|e| ExperimentError::Run { trial: format!("{subject} recording"), reason: e.to_string() })?;
            write_stamp(&rec_stamp, &rec_key)?;
        }
        if options.progress {
            eprintln!("table1: fitting {subject}'s GPR with {}", options.exo_train.display());
        }
        // Relative paths, from the table's folder: the model's provenance names no absolute path.
        let model_rel = format!("models/{subject}.gpr.json");
        let report_rel = format!("{subject}.train.json");
        let seed = options.seed.to_string();
        // The trainer runs from the table's folder, so a path relative to ours is made absolute
        // (a bare name is still looked up on PATH).
        let program = if options.exo_train.components().count() > 1 {
            std::path::absolute(&options.exo_train).unwrap_or_else(|_| options.exo_train.clone())
        } else {
            options.exo_train.clone()
        };
        let run = Command::new(&program)
            .current_dir(dir)
            .args([rec_name.as_str(), "--out", &model_rel, "--report", &report_rel, "--seed", &seed, "--quiet"])
            .output()
            .map_err(|e| ExperimentError::Run {
                trial: format!("{subject} training"),
                reason: format!("cannot run {}: {e}", options.exo_train.display()),
            })?;
        if !run.status.success() {
            let stderr = String::from_utf8_lossy(&run.stderr);
            let tail: Vec<&str> = stderr.lines().rev().take(6).collect();
            return Err(ExperimentError::Run {
                trial: format!("{subject} training"),
                reason: format!(
                    "{} exited with {}: {}",
                    options.exo_train.display(),
                    run.status,
                    tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
                ),
            });
        }
        write_stamp(&stamp_path, &key)?;
    }
    let text = read_bounded(&report)?;
    let parsed: TrainReport = serde_json::from_str(&text)
        .map_err(|e| ExperimentError::Read { path: report.clone(), reason: format!("not an exo-train report: {e}") })?;
    let paper_row = TABLE_I.iter().find(|(s, _, _)| *s == subject).map(|(_, tr, te)| (tr, te));
    let mut rows = Vec::new();
    for (k, motion) in MOTIONS.iter().chain(&["total"]).enumerate() {
        let cell = if *motion == "total" {
            &parsed.total
        } else {
            parsed.motions.get(*motion).ok_or_else(|| ExperimentError::Read {
                path: report.clone(),
                reason: format!("no RMSE for motion {motion}"),
            })?
        };
        for (split, value, paper) in [
            ("train", cell.rmse_train, paper_row.map(|(tr, _)| tr[k])),
            ("test", cell.rmse_test, paper_row.map(|(_, te)| te[k])),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ExperimentError::Read {
                    path: report.clone(),
                    reason: format!("{motion} {split} RMSE must be finite and >= 0, got {value}"),
                });
            }
            rows.push(Table1Row {
                subject: subject.to_owned(),
                motion: (*motion).to_owned(),
                split: split.to_owned(),
                rmse: value,
                rmse_paper: paper.unwrap_or(f64::NAN),
            });
        }
    }
    Ok((rows, parsed.kernel))
}

/// Records, trains and tabulates every subject of `options`, writing `OUT/table1/`.
pub fn run_table1(options: &Table1Options) -> Result<Table1Outcome, ExperimentError> {
    for s in &options.subjects {
        crate::paper_subject(s, "subject")?;
    }
    let dir = options.out.join("table1");
    std::fs::create_dir_all(dir.join("models"))
        .map_err(|e| ExperimentError::Write { path: dir.clone(), reason: e.to_string() })?;
    // scikit-learn's fit is mostly single-threaded: the subjects train side by side.
    let results = parallel_map(&options.subjects, workers(options.threads), |s| subject_cells(s, options, &dir));
    let mut rows = Vec::new();
    let mut kernels = Vec::new();
    for (s, r) in options.subjects.iter().zip(results) {
        let (cells, kernel) = r?;
        rows.extend(cells);
        kernels.push((s.clone(), kernel));
    }
    let mut files = write_table(&dir, &rows)?;
    let report = report(&rows, &kernels, options);
    let report_path = dir.join("report.md");
    write_atomic(&report_path, report.as_bytes())?;
    files.push(report_path);
    let models =
        options.subjects.iter().map(|s| (s.clone(), dir.join("models").join(format!("{s}.gpr.json")))).collect();
    Ok(Table1Outcome { rows, models, files, report })
}

fn write_table(dir: &Path, rows: &[Table1Row]) -> Result<Vec<PathBuf>, ExperimentError> {
    let mut csv = String::from("subject,motion,split,rmse,rmse_paper\n");
    for r in rows {
        let _ = writeln!(csv, "{},{},{},{:.4},{:.3}", r.subject, r.motion, r.split, r.rmse, r.rmse_paper);
    }
    let csv_path = dir.join("table1.csv");
    write_atomic(&csv_path, csv.as_bytes())?;
    let json_path = dir.join("table1.json");
    write_json(&json_path, &rows)?;
    let mut files = vec![csv_path, json_path];
    let mut subjects: Vec<&str> = Vec::new();
    for r in rows {
        if !subjects.contains(&r.subject.as_str()) {
            subjects.push(&r.subject);
        }
    }
    let categories: Vec<String> = MOTIONS.iter().map(|m| (*m).to_owned()).chain(["Total".to_owned()]).collect();
    let values = |s: &str, split: &str, paper: bool| -> Vec<f64> {
        rows.iter()
            .filter(|r| r.subject == s && r.split == split)
            .map(|r| if paper { r.rmse_paper } else { r.rmse })
            .collect()
    };
    let top = rows.iter().flat_map(|r| [r.rmse, r.rmse_paper]).filter(|v| v.is_finite()).fold(0.0, f64::max);
    let panels = subjects
        .iter()
        .map(|s| Panel {
            title: format!("{}: RMSE of estimated vs measured activation", s.to_uppercase()),
            x_label: "motion".into(),
            y_label: "RMSE (activation, 0-1)".into(),
            bars: Some(Bars {
                categories: categories.clone(),
                series: vec![
                    ("exo train".into(), 0, values(s, "train", false)),
                    ("exo test".into(), 1, values(s, "test", false)),
                    ("paper train (Table I)".into(), 2, values(s, "train", true)),
                    ("paper test (Table I)".into(), 3, values(s, "test", true)),
                ],
            }),
            y_range: Some((0.0, 1.15 * top.max(0.01))),
            legend_up: true,
            ..Panel::default()
        })
        .collect();
    let figure = Figure {
        title: "Table I: GPR activation estimate (eq 18) against the EMG (eq 7), per motion".into(),
        columns: subjects.len().min(3),
        panels,
        panel_size: (560, 380),
    };
    files.extend(save(&figure, &dir.join("table1"))?);
    Ok(files)
}

fn report(rows: &[Table1Row], kernels: &[(String, String)], options: &Table1Options) -> String {
    let mut md = String::from("# Table I: muscle activation estimation (Sec. III-B)\n\n");
    let _ = writeln!(
        md,
        "RMSE between the normalised EMG envelope (eq 7) and the GPR estimate (eq 18) of each simulated subject's own \
         model (`exo sim record` seed {}, `exo-train`: 250 points per motion and half), exo (paper).\n",
        options.seed
    );
    let _ = writeln!(md, "| subject | split | M1 | M2 | M3 | M4 | Total |\n|---|---|---|---|---|---|---|");
    let mut gaps = 0;
    let mut cells = 0;
    for (subject, _) in kernels {
        for split in ["train", "test"] {
            let of: Vec<&Table1Row> = rows.iter().filter(|r| &r.subject == subject && r.split == split).collect();
            let text: Vec<String> = of
                .iter()
                .map(|r| {
                    cells += 1;
                    if r.rmse_paper.is_finite() && (r.rmse - r.rmse_paper).abs() > EXPLAIN_ABOVE * r.rmse_paper {
                        gaps += 1;
                    }
                    format!("{:.3} ({:.3})", r.rmse, r.rmse_paper)
                })
                .collect();
            let _ = writeln!(md, "| {} | {split} | {} |", subject.to_uppercase(), text.join(" | "));
        }
    }
    let _ = writeln!(md);
    for (subject, kernel) in kernels {
        let _ = writeln!(md, "- {} kernel: `{kernel}`", subject.to_uppercase());
    }
    if gaps > 0 {
        let _ = writeln!(
            md,
            "\n**{gaps} of {cells} cells differ from the paper by more than {:.0} %:** {}",
            100.0 * EXPLAIN_ABOVE,
            paper::notes::TABLE_I
        );
    }
    md
}
