//! Eq 10 end to end: `exo sim record --endurance` (the simulated subject holds levels of
//! normalised EMG until exhaustion), `exo calibrate-cf` (M_ref and T_end from the recording, C_F
//! by eq 10, a configuration with it), then the deployed controller on an unassisted static
//! squat: with that C_F the estimated fatigue index V (eq 8 driven by the GPR's estimate E) must
//! reach 0.8 within 5 % of the time the subject's true V does.
//!
//! S1's check runs here with the bundled model. S2's and S3's need their own models (trained by
//! the Python `exo-train`; `EXO_CF_MODEL_S2`, `EXO_CF_MODEL_S3` name the files), so they are
//! ignored tests, run by `scripts/calibrate_cf_all.sh`; `scripts/eq10_seeds.sh` measures the
//! check over seeds, each subject with its own model. What eq 10 itself promises runs here too:
//! the C_F of each level agree, and V driven by the subject's normalised EMG (V-EMG) with that
//! C_F reaches 0.8 within 2 % of the true V.
//! The bad-input tests check that a broken recording is refused with the file, the line and
//! the value.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod controller_support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use controller_support::{config_text, path_str, repo};
use exo_runtime::{Config, RunOptions, run_observed};

fn exo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_exo")).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = exo(args);
    assert!(
        out.status.success(),
        "exo {args:?}:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails(args: &[&str]) -> String {
    let out = exo(args);
    assert!(!out.status.success(), "exo {args:?} succeeded:\n{}", String::from_utf8_lossy(&out.stdout));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The unassisted static squat of `subject` with `model`, the default configuration otherwise,
/// the session ending when the estimated V reaches 0.95 (past 0.8 for both) or after 400 s.
fn base_config(dir: &Path, subject: &str, model: &Path) -> PathBuf {
    let text = config_text(
        &[
            ("subject = \"s1\"", &format!("subject = {subject:?}")),
            ("gpr_model = \"../models/s1-default.gpr.json\"", &format!("gpr_model = {:?}", path_str(model))),
            ("kind = \"mfac\"", "kind = \"none\""),
            ("stop_at_fatigue = 0.8", "stop_at_fatigue = 0.95"),
            ("duration_s = 300.0", "duration_s = 400.0"),
        ],
        "",
    );
    let path = dir.join(format!("{subject}-base.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Records `subject`'s endurance trials and calibrates C_F into a configuration; returns it and
/// the calibrated C_F.
fn calibrate(dir: &Path, subject: &str, model: &Path) -> (Config, String) {
    let rec = dir.join(format!("{subject}-endurance"));
    let rec = path_str(&rec);
    let recorded = ok(&["sim", "record", "--subject", subject, "--endurance", "--out", &rec]);
    assert!(recorded.contains("E020") && recorded.contains("E070"), "{recorded}");
    let base = base_config(dir, subject, model);
    let out = dir.join(format!("{subject}-calibrated.toml"));
    let printed = ok(&["calibrate-cf", &rec, "--config", &path_str(&base), "--write-config", &path_str(&out)]);
    (Config::load(&out).unwrap(), printed)
}

/// First times (s) the estimated and the true fatigue index reach 0.8.
fn times_to_08(config: &Config) -> (f64, f64) {
    let (mut est, mut truth) = (None, None);
    let mut observe = |r: &exo_record::TickRecord, t: Option<&exo_sim::Truth>| {
        let time = r.time_ns as f64 * 1e-9;
        if est.is_none() && r.fatigue >= 0.8 {
            est = Some(time);
        }
        if let Some(t) = t
            && truth.is_none()
            && t.fatigue >= 0.8
        {
            truth = Some(time);
        }
    };
    let options = RunOptions { pace: Some(exo_sim::Pace::Fast), no_log: true, ..RunOptions::default() };
    // The session's controller lives on the stack, more than a test thread's 2 MiB in a debug build.
    std::thread::scope(|scope| {
        std::thread::Builder::new()
            .stack_size(64 << 20)
            .spawn_scoped(scope, || run_observed(config, &options, &mut observe).unwrap())
            .unwrap()
            .join()
            .unwrap()
    });
    (est.expect("the estimated V never reached 0.8"), truth.expect("the true V never reached 0.8"))
}

fn check_subject(subject: &str, model: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let (config, printed) = calibrate(dir.path(), subject, model);
    let c_f = config.subject.c_f;
    // The printed result is the written one.
    assert!(printed.contains(&format!("C_F = {c_f:.2} s")), "{printed}");
    let (est, truth) = times_to_08(&config);
    let error = (est - truth).abs() / truth;
    println!(
        "{subject}: C_F {c_f:.2} s; V = 0.8 estimated at {est:.2} s, true at {truth:.2} s ({:.1} %)",
        100.0 * error
    );
    assert!(
        error <= 0.05,
        "{subject}: C_F {c_f}: estimated V reaches 0.8 at {est:.2} s, true V at {truth:.2} s ({:.1} %)\n{printed}",
        100.0 * error
    );
}

#[test]
fn s1_calibrated_c_f_tracks_the_true_fatigue() {
    check_subject("s1", &repo().join("models/s1-default.gpr.json"));
}

/// The C_F of every level and its mean, as `exo calibrate-cf` prints them.
fn printed_c_f(printed: &str) -> (Vec<f64>, f64) {
    let levels = printed
        .lines()
        .filter(|l| l.starts_with('E'))
        .map(|l| l.split_whitespace().last().unwrap().parse::<f64>().unwrap())
        .collect();
    let mean = printed.split("C_F = ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    (levels, mean)
}

#[test]
fn eq10_c_f_agrees_across_levels_and_v_from_emg_tracks_the_true_fatigue() {
    let dir = tempfile::tempdir().unwrap();
    let (config, printed) = calibrate(dir.path(), "s1", &repo().join("models/s1-default.gpr.json"));
    let (levels, mean) = printed_c_f(&printed);
    assert_eq!(levels.len(), 3, "{printed}");
    // Eq 9 holds at every level once the rest level is taken off in power: one C_F.
    for c in &levels {
        assert!((c - mean).abs() <= 0.01 * mean, "C_F {c} s of a level against the mean {mean} s:\n{printed}");
    }
    assert!((config.subject.c_f - mean).abs() <= 0.005, "{} against {mean}", config.subject.c_f);
    // V-EMG of the unassisted static squat with it, against the subject's true V.
    let out = dir.path().join("squat");
    let c_f = format!("s1={}", config.subject.c_f);
    ok(&[
        "experiment",
        "static-squat",
        "--subjects",
        "s1",
        "--stop-v",
        "0.95",
        "--c-f",
        &c_f,
        "--out",
        &path_str(&out),
    ]);
    let summary = std::fs::read_to_string(out.join("static-squat/summary.csv")).unwrap();
    let header: Vec<&str> = summary.lines().next().unwrap().split(',').collect();
    let none: Vec<&str> = summary.lines().find(|l| l.starts_with("s1,none,")).unwrap().split(',').collect();
    let column = |name: &str| none[header.iter().position(|h| *h == name).unwrap()].parse::<f64>().unwrap();
    let (emg, truth) = (column("time_to_v08_emg_s"), column("time_to_v08_true_s"));
    let error = (emg - truth).abs() / truth;
    println!("s1: C_F {mean} s; V-EMG reaches 0.8 at {emg:.2} s, the true V at {truth:.2} s ({:.1} %)", 100.0 * error);
    assert!(error <= 0.02, "V-EMG at {emg} s, true V at {truth} s\n{printed}\n{summary}");
}

/// The model file of an ignored subject test, from `var`.
fn model_from_env(var: &str) -> PathBuf {
    let path = std::env::var_os(var)
        .unwrap_or_else(|| panic!("set {var} to the subject's GPR model (scripts/calibrate_cf_all.sh trains it)"));
    PathBuf::from(path)
}

#[test]
#[ignore = "needs S2's GPR model from exo-train: scripts/calibrate_cf_all.sh"]
fn s2_calibrated_c_f_tracks_the_true_fatigue() {
    check_subject("s2", &model_from_env("EXO_CF_MODEL_S2"));
}

#[test]
#[ignore = "needs S3's GPR model from exo-train: scripts/calibrate_cf_all.sh"]
fn s3_calibrated_c_f_tracks_the_true_fatigue() {
    check_subject("s3", &model_from_env("EXO_CF_MODEL_S3"));
}

/// A short, valid endurance recording (one trial at 0.7, the subject's shortest) to break.
fn small_recording(dir: &Path) -> PathBuf {
    let rec = dir.join("rec");
    ok(&["sim", "record", "--subject", "s1", "--endurance", "--levels", "0.7", "--out", &path_str(&rec)]);
    rec
}

fn replace_line(path: &Path, line: usize, with: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[line - 1] = with;
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

#[test]
fn broken_recordings_are_refused_naming_the_file_line_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let rec = small_recording(dir.path());
    let rec_s = path_str(&rec);
    // The intact recording calibrates.
    assert!(ok(&["calibrate-cf", &rec_s]).contains("C_F = "));

    // A missing file.
    let missing = dir.path().join("missing");
    std::fs::create_dir_all(&missing).unwrap();
    let e = fails(&["calibrate-cf", &path_str(&missing)]);
    assert!(e.contains("meta.json") && e.contains("No such file"), "{e}");

    // NaN in the EMG.
    let emg = rec.join("E070_emg.csv");
    let original = std::fs::read_to_string(&emg).unwrap();
    replace_line(&emg, 12, "0.010,nan");
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("E070_emg.csv line 12: emg must be finite (got 'nan')"), "{e}");

    // A truncated CSV: cut in the middle of a line.
    let cut = original.len() / 2;
    let cut = original[..cut].rfind(',').unwrap();
    std::fs::write(&emg, &original[..cut]).unwrap();
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("E070_emg.csv line") && e.contains("expected 2 columns (t,emg), got 1"), "{e}");

    // A truncated CSV at a line end: the subject never lets go in what is left.
    let cut = original[..original.len() / 2].rfind('\n').unwrap() + 1;
    std::fs::write(&emg, &original[..cut]).unwrap();
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("E070_emg.csv: trial E070 (level 0.7)") && e.contains("did not let go"), "{e}");
    std::fs::write(&emg, &original).unwrap();

    // A level outside (0, 1] in the table, and at recording.
    let table = rec.join("endurance.csv");
    let table_text = std::fs::read_to_string(&table).unwrap();
    let row = table_text.lines().nth(1).unwrap();
    replace_line(&table, 2, &row.replacen(",0.7,", ",1.5,", 1));
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("endurance.csv line 2: level must be in (0, 1] (got 1.5)"), "{e}");
    replace_line(&table, 2, &row.replacen(",0.7,", ",0,", 1));
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("endurance.csv line 2: level must be in (0, 1] (got 0)"), "{e}");
    for bad in ["0", "1.2", "nan", "-0.3"] {
        let e = fails(&[
            "sim",
            "record",
            "--subject",
            "s1",
            "--endurance",
            "--levels",
            bad,
            "--out",
            &path_str(&dir.path().join("bad")),
        ]);
        assert!(
            e.contains(&format!("endurance level {bad}: must be in (0, 1]")) || e.contains("must be in (0, 1]"),
            "{bad}: {e}"
        );
    }
    std::fs::write(&table, &table_text).unwrap();

    // A bad header and a bad --v-end.
    replace_line(&table, 1, "trial,level");
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("endurance.csv line 1: the header must be"), "{e}");
    std::fs::write(&table, &table_text).unwrap();
    let e = fails(&["calibrate-cf", &rec_s, "--v-end", "1.0"]);
    assert!(e.contains("--v-end must be in (0, 1), got 1"), "{e}");

    // A meta.json that is not the format.
    let meta = rec.join("meta.json");
    let meta_text = std::fs::read_to_string(&meta).unwrap();
    std::fs::write(&meta, meta_text.replace("\"format_version\": 1", "\"format_version\": 7")).unwrap();
    let e = fails(&["calibrate-cf", &rec_s]);
    assert!(e.contains("meta.json: format_version must be 1 (got 7)"), "{e}");
    std::fs::write(&meta, &meta_text).unwrap();
    assert!(ok(&["calibrate-cf", &rec_s]).contains("C_F = "));
}
