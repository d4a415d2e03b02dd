//! `exo experiment`: the MFAC paper's static and periodic squat on S1, the upper-limb paper's
//! trials and the stiffness-command study, through the command line, checked for their files, the orderings the papers report, a
//! report whose numbers are those of the data, the reuse of finished trials, and its refusals of
//! bad arguments.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn exo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_exo")).args(args).output().expect("exo runs")
}

fn summary(dir: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str::<Value>(&text).expect("JSON").as_array().expect("an array").clone()
}

fn trial<'a>(rows: &'a [Value], law: &str) -> &'a Value {
    rows.iter().find(|r| r["spec"]["law"]["kind"] == law).unwrap_or_else(|| panic!("no {law} trial"))
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

/// The cell of `report`'s table row starting with `| what |`, column `column` (0: the label).
fn cell(report: &str, what: &str, column: usize) -> String {
    let line = report
        .lines()
        .find(|l| l.starts_with(&format!("| {what} |")))
        .unwrap_or_else(|| panic!("no row '{what}' in the report"));
    line.split('|').map(str::trim).nth(column + 1).unwrap_or_default().to_owned()
}

#[test]
fn static_and_periodic_squat_reproduce_the_papers_orderings() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = out.path().to_str().expect("utf-8");
    let run = exo(&["experiment", "static-squat", "--subjects", "s1", "--out", o]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("s1 MFAC static_squat seed 0: running"), "progress on stderr: {stderr}");
    let dir = out.path().join("static-squat");
    for f in ["summary.csv", "summary.json", "report.md", "fig7-s1.png", "fig7-s1.svg", "s1/none.csv", "s1/mfac.json"] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    let png = std::fs::read(dir.join("fig7-s1.png")).expect("png");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 50_000, "a figure with content, {} bytes", png.len());
    let rows = summary(&dir);
    let t = |law: &str| num(&trial(&rows, law)["metrics"]["time_to_v08_gpr_s"]);
    // Fig. 7: assistance delays fatigue, MFAC the most.
    assert!(
        t("none") < t("constant") && t("constant") < t("mfac"),
        "none {} < 15 % {} < MFAC {}",
        t("none"),
        t("constant"),
        t("mfac")
    );
    // V-EMG and V-GPR overlap, as in the paper.
    for law in ["none", "constant", "mfac"] {
        let rms = num(&trial(&rows, law)["metrics"]["v_gpr_emg_rms"]);
        assert!(rms < 0.05, "{law}: RMS(V-GPR - V-EMG) = {rms}");
    }
    // The report's numbers are the data's.
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report");
    for law in ["none", "constant", "mfac"] {
        assert_eq!(cell(&report, &format!("time to V-GPR = 0.8, {law}"), 2), format!("{:.2} s", t(law)));
    }
    // A re-run reuses every trial and writes the same summary.
    let before = std::fs::read_to_string(dir.join("summary.csv")).expect("csv");
    let again = exo(&["experiment", "static-squat", "--subjects", "s1", "--out", o]);
    assert!(again.status.success());
    assert_eq!(String::from_utf8_lossy(&again.stderr).matches("done earlier, reusing").count(), 3);
    assert_eq!(std::fs::read_to_string(dir.join("summary.csv")).expect("csv"), before);

    // The paper's eight periodic squat cycles.
    let run = exo(&["experiment", "periodic-squat", "--subjects", "s1", "--out", o]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let dir = out.path().join("periodic-squat");
    for f in ["cycles.csv", "fig9-s1.png", "fig9-s1.svg", "fig10-s1.png", "fig10-s1.svg", "report.md"] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    let rows = summary(&dir);
    let cycles = |law: &str| trial(&rows, law)["metrics"]["cycles"].as_array().expect("cycles").clone();
    let (constant, mfac) = (cycles("constant"), cycles("mfac"));
    assert!(constant.len() >= 2 && mfac.len() >= 2, "{} and {} cycles", constant.len(), mfac.len());
    let p = |c: &[Value], k: usize| num(&c[k]["mean_power_w"]);
    assert!(p(&constant, 0) > p(&mfac, 0), "first-cycle power: 15 % {} > MFAC {}", p(&constant, 0), p(&mfac, 0));
    // MFAC's tension rises with V over the cycles (from one cycle to the next the squat's depth,
    // drawn within 5 %, moves the torque and so the tension as much as V's rise does).
    let peak = |k: usize| num(&mfac[k]["peak_tension_n"]);
    let v = |k: usize| num(&mfac[k]["v_gpr_end"]);
    let last = mfac.len() - 1;
    assert!(mfac.len() == 8, "{} MFAC cycles", mfac.len());
    assert!(
        v(last) > v(0) && peak(last) > 1.2 * peak(0),
        "MFAC: V {} -> {}, peak tension {} -> {}",
        v(0),
        v(last),
        peak(0),
        peak(last)
    );
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report");
    let ratio = p(&constant, 0) / p(&mfac, 0);
    assert_eq!(cell(&report, "1st-cycle mean power, 15 % / MFAC", 2), format!("{ratio:.2}x"));
}

#[test]
fn bad_arguments_are_refused_with_a_reason() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = out.path().to_str().expect("utf-8");
    let cases: [(&[&str], &str); 6] = [
        (
            &["experiment", "squats", "--out", o],
            "the experiment must be table1, static-squat, periodic-squat, stairs, upper-limb, stiffness, all or sweep, got 'squats'",
        ),
        (&["experiment", "static-squat", "--subjects", "s9", "--out", o], "subject must be s1, s2, s3, got 's9'"),
        // A subject's name is also its files' and keys': one spelling.
        (&["experiment", "static-squat", "--subjects", "S1", "--out", o], "subject must be s1, s2, s3, got 'S1'"),
        (&["experiment", "static-squat", "--stop-v", "1.5", "--out", o], "stop_v must be in (0, 1), got '1.5'"),
        (&["experiment", "static-squat", "--subjects", "s2", "--out", o], "no GPR model for subject s2"),
        (&["experiment", "static-squat", "--c-f", "s1", "--out", o], "--c-f must be SUBJECT=VALUE, got 's1'"),
    ];
    for (args, message) in cases {
        let run = exo(args);
        assert_eq!(run.status.code(), Some(1), "{args:?}");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
    // Nothing was written for a refused run.
    assert!(!out.path().join("static-squat").join("summary.json").exists());
}

#[test]
fn a_small_sweep_writes_one_row_per_trial() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = out.path().to_str().expect("utf-8");
    let args = [
        "experiment",
        "sweep",
        "--population",
        "2",
        "--laws",
        "none,mfac",
        "--w-r",
        "0.5,0.95",
        "--duration",
        "15",
        "--out",
        o,
    ];
    let run = exo(&args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let dir = out.path().join("sweep");
    for f in ["sweep.csv", "sweep.json", "sweep.png", "sweep.svg"] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    let text = std::fs::read_to_string(dir.join("sweep.json")).expect("sweep.json");
    let rows = serde_json::from_str::<Value>(&text).expect("JSON")["rows"].as_array().expect("rows").clone();
    // Two wearers, each with `none` and MFAC at two w_r.
    assert_eq!(rows.len(), 6);
    for r in &rows {
        assert!(r["error"].is_null(), "{r}");
        assert!(num(&r["c_f"]) > 0.0 && num(&r["energy_j"]) >= 0.0, "{r}");
    }
    // A larger w_r weighs assistance more (eq 26): more energy for the same wearer.
    for wearer in 0..2 {
        let energy = |w: f64| {
            num(&rows.iter().find(|r| r["wearer"] == wearer && r["w_r"].as_f64() == Some(w)).expect("row")["energy_j"])
        };
        assert!(energy(0.95) > energy(0.5), "wearer {wearer}: {} > {}", energy(0.95), energy(0.5));
    }
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 7);
    // The same seed gives the same table.
    let again = tempfile::tempdir().expect("temp dir");
    let mut args2 = args;
    args2[11] = again.path().to_str().expect("utf-8");
    assert!(exo(&args2).status.success());
    assert_eq!(std::fs::read_to_string(again.path().join("sweep").join("sweep.csv")).expect("csv"), csv);
}

#[test]
fn log_plot_draws_a_session_and_refuses_a_file_that_is_not_a_log() {
    let dir = tempfile::tempdir().expect("temp dir");
    let log = dir.path().join("s.mcap");
    let l = log.to_str().expect("utf-8");
    let run = exo(&["sim", "run", "--duration", "4", "--log", l]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let plot = exo(&["log", "plot", l]);
    assert!(plot.status.success(), "{}", String::from_utf8_lossy(&plot.stderr));
    let png = std::fs::read(dir.path().join("s.png")).expect("png beside the log");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let svg = std::fs::read_to_string(dir.path().join("s.svg")).expect("svg beside the log");
    for title in ["knee flexion", "fatigue index", "cable tension", "supervisor state"] {
        assert!(svg.contains(title), "the overview has '{title}'");
    }
    let not_a_log = dir.path().join("x.mcap");
    std::fs::write(&not_a_log, b"not an mcap file").expect("write");
    let bad = exo(&["log", "plot", not_a_log.to_str().expect("utf-8")]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("x.mcap"), "{}", String::from_utf8_lossy(&bad.stderr));
    assert!(!dir.path().join("x.png").exists());
}

/// A stand-in for `exo-train` (the real one is Python, tested in tests/python): a script that
/// logs its arguments, copies the bundled model and writes a report with fixed RMSEs, or
/// misbehaves as `mode` says.
fn fake_trainer(dir: &Path, mode: &str) -> std::path::PathBuf {
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/s1-default.gpr.json");
    let report = match mode {
        "garbage" => "not json".to_owned(),
        "nan" => r#"{"kernel": "k", "motions": {"M1": {"rmse_train": NaN, "rmse_test": 0.1}}, "total": {"rmse_train": 0.1, "rmse_test": 0.1}}"#.to_owned(),
        _ => {
            let m = |k: f64| format!(r#"{{"rmse_train": {:.3}, "rmse_test": {:.3}}}"#, 0.01 * k, 0.01 * k + 0.005);
            format!(
                r#"{{"kernel": "1**2 * RBF(length_scale=[1, 1])", "motions": {{"M1": {}, "M2": {}, "M3": {}, "M4": {}}}, "total": {}}}"#,
                m(1.0),
                m(2.0),
                m(3.0),
                m(4.0),
                m(2.5)
            )
        }
    };
    let fail = if mode == "fail" { "echo 'ModuleNotFoundError: No module named sklearn' >&2; exit 3" } else { "" };
    let script = format!(
        "#!/bin/sh\necho \"$@\" >> {calls:?}\n{fail}\nrec=$1; shift\nwhile [ $# -gt 0 ]; do case $1 in --out) out=$2; shift;; --report) report=$2; shift;; esac; shift; done\n[ -f \"$rec/meta.json\" ] || exit 9\nmkdir -p \"$(dirname \"$out\")\"\ncp {bundled:?} \"$out\"\ncat > \"$report\" <<'JSON'\n{report}\nJSON\n",
        calls = dir.join("calls.txt"),
    );
    let path = dir.join(format!("exo-train-{mode}"));
    std::fs::write(&path, script).unwrap();
    let mut perms = std::fs::metadata(&path).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&path, perms).unwrap();
    path
}

#[test]
fn table1_records_trains_through_exo_train_and_tabulates_its_report() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let o = tmp.path().join("out");
    let o = o.to_str().unwrap();
    let good = fake_trainer(tmp.path(), "good");
    let good_s = good.to_str().unwrap();
    let run = exo(&["experiment", "table1", "--subjects", "s1", "--out", o, "--exo-train", good_s]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let dir = Path::new(o).join("table1");
    // exo-train ran in the table's folder on the recording, with relative paths and the seed.
    let calls = std::fs::read_to_string(tmp.path().join("calls.txt")).unwrap();
    assert_eq!(calls.trim(), "s1-rec --out models/s1.gpr.json --report s1.train.json --seed 0 --quiet");
    assert!(dir.join("s1-rec/meta.json").is_file() && dir.join("models/s1.gpr.json").is_file());
    // The table is the report's numbers beside Table I's.
    let csv = std::fs::read_to_string(dir.join("table1.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "subject,motion,split,rmse,rmse_paper");
    assert_eq!(lines.len(), 11);
    assert_eq!(lines[1], "s1,M1,train,0.0100,0.029");
    assert_eq!(lines[8], "s1,M4,test,0.0450,0.073");
    assert_eq!(lines[10], "s1,total,test,0.0300,0.066");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        report
            .contains("| S1 | test | 0.015 (0.051) | 0.025 (0.081) | 0.035 (0.065) | 0.045 (0.073) | 0.030 (0.066) |"),
        "{report}"
    );
    assert!(report.contains("differ from the paper by more than 25 %"), "{report}");
    for f in ["table1.json", "table1.png", "table1.svg"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    // A re-run reuses the fit: exo-train is not called again.
    let again = exo(&["experiment", "table1", "--subjects", "s1", "--out", o, "--exo-train", good_s]);
    assert!(again.status.success());
    assert_eq!(std::fs::read_to_string(tmp.path().join("calls.txt")).unwrap().lines().count(), 1);
    assert_eq!(std::fs::read_to_string(dir.join("table1.csv")).unwrap(), csv);
    // A trainer named relative to the caller's folder is found though it runs in the table's.
    let relative = Command::new(env!("CARGO_BIN_EXE_exo"))
        .current_dir(tmp.path())
        .args(["experiment", "table1", "--subjects", "s1", "--out", "out-relative", "--exo-train", "./exo-train-good"])
        .output()
        .unwrap();
    assert!(relative.status.success(), "{}", String::from_utf8_lossy(&relative.stderr));
    assert_eq!(std::fs::read_to_string(tmp.path().join("out-relative/table1/table1.csv")).unwrap(), csv);
}

#[test]
fn table1_names_a_trainer_that_fails_is_missing_or_writes_a_bad_report() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let o = tmp.path().join("out");
    let o = o.to_str().unwrap();
    let table = |trainer: &Path| exo(&["experiment", "table1", "--out", o, "--exo-train", trainer.to_str().unwrap()]);
    let stderr = |run: &std::process::Output| String::from_utf8_lossy(&run.stderr).into_owned();

    let run = table(&fake_trainer(tmp.path(), "fail"));
    assert_eq!(run.status.code(), Some(1));
    let e = stderr(&run);
    assert!(e.contains("s1 training") && e.contains("exit status: 3") && e.contains("No module named sklearn"), "{e}");

    let run = table(&fake_trainer(tmp.path(), "garbage"));
    let e = stderr(&run);
    assert!(!run.status.success() && e.contains("s1.train.json") && e.contains("not an exo-train report"), "{e}");

    let run = table(&fake_trainer(tmp.path(), "nan"));
    let e = stderr(&run);
    assert!(!run.status.success() && e.contains("not an exo-train report"), "{e}");

    let run = table(&tmp.path().join("no-such-exo-train"));
    let e = stderr(&run);
    assert!(!run.status.success() && e.contains("cannot run") && e.contains("no-such-exo-train"), "{e}");
    // The recording was made once, for all four tries.
    assert!(std::fs::read_to_string(Path::new(o).join("table1/s1-rec.stamp.json")).is_ok());

    // Without --exo-train, none on PATH and no EXO_TRAIN: a clear refusal.
    let run = Command::new(env!("CARGO_BIN_EXE_exo"))
        .args(["experiment", "table1", "--out", o])
        .env("PATH", "")
        .env_remove("EXO_TRAIN")
        .output()
        .unwrap();
    let e = stderr(&run);
    assert!(!run.status.success() && e.contains("table1 needs exo-train: pip install 'exo[train]'"), "{e}");
}

#[test]
fn upper_limb_writes_tables_12_13_figures_and_a_report_of_its_own_data() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = out.path().to_str().expect("utf-8");
    let run = exo(&["experiment", "upper-limb", "--out", o, "--fatigue-cycles", "2"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(String::from_utf8_lossy(&run.stderr).contains("upper-limb PID condition 2: running"), "progress on stderr");
    let dir = out.path().join("upper-limb");
    for f in [
        "summary.csv",
        "summary.json",
        "report.md",
        "fig12-pid.png",
        "fig12-pid.svg",
        "fig14-fuzzy.png",
        "tables.svg",
        "none-c1.csv",
        "pid-c3.csv",
        "fuzzy-c2.csv",
    ] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    let rows = summary(&dir);
    let get = |law: &str, c: u64| {
        rows.iter().find(|r| r["law"] == law && r["condition"] == c).unwrap_or_else(|| panic!("no {law} c{c} row"))
    };
    // The arm's static load at 90 deg, from the human alone; with a law, human and exoskeleton
    // share it (static equilibrium), however they split it.
    let load = num(&get("none", 1)["hold_mean_human_nm"]);
    assert!((10.0..20.0).contains(&load), "the arm and exoskeleton weigh {load} N m at 90 deg");
    for law in ["pid", "fuzzy"] {
        let [c1, c2, c3] = [1, 2, 3].map(|c| get(law, c));
        let m = |r: &Value, k: &str| num(&r[k]);
        // Sec. 3 / Table 12: condition 2 tracks worst, by RMSE and by MAE (the maximum).
        assert!(m(c2, "rmse_deg") > m(c1, "rmse_deg") && m(c2, "rmse_deg") > m(c3, "rmse_deg"), "{law}");
        assert!(m(c2, "mae_deg") > m(c1, "mae_deg") && m(c2, "mae_deg") > m(c3, "mae_deg"), "{law}");
        for r in [c1, c2, c3] {
            assert!(m(r, "mae_deg") >= m(r, "rmse_deg"), "eq 9 is a maximum: {r}");
            let shared = m(r, "hold_mean_human_nm") + m(r, "hold_mean_exo_nm");
            assert!((shared - load).abs() < 0.02 * load, "{law}: human + exoskeleton {shared} vs the load {load}");
        }
        // The weakened human gives less of the hold with the assistance than without.
        assert!(m(c3, "mat_human_nm") < m(c2, "mat_human_nm"), "{law}");
    }
    // Tracking with a law beats the weakened human alone.
    assert!(num(&get("pid", 2)["rmse_deg"]) < num(&get("none", 2)["rmse_deg"]));
    // The series: the exoskeleton's torque within Table 8's flexion range, none without a law.
    let series = std::fs::read_to_string(dir.join("fuzzy-c3.csv")).expect("series");
    let mut lines = series.lines();
    assert_eq!(lines.next(), Some("t_s,desired_deg,flexion_deg,error_deg,human_torque_nm,exo_torque_nm"));
    let exo_torque: Vec<f64> =
        lines.map(|l| l.split(',').nth(5).expect("6 columns").parse().expect("number")).collect();
    assert_eq!(exo_torque.len(), 2000, "20 s at 100 Hz");
    assert!(exo_torque.iter().all(|t| (-42.0..=72.5).contains(t)));
    let alone = std::fs::read_to_string(dir.join("none-c2.csv")).expect("series");
    assert!(alone.lines().skip(1).all(|l| l.ends_with(",0.000000")), "no exoskeleton torque without a law");
    // The report's numbers are the data's.
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report");
    assert_eq!(cell(&report, "1", 3), format!("{:.4}", num(&get("pid", 1)["rmse_deg"])));
    assert_eq!(cell(&report, "1", 6), format!("{:.4}", num(&get("pid", 1)["mae_deg"])));
    assert_eq!(cell(&report, "1", 2), "0.7829", "Table 12, reconstructed");
    assert_eq!(cell(&report, "PID: condition 2 tracks worst (RMSE and MAE)", 3), "yes");
    assert!(report.contains("## Why the simulation differs from the paper"), "every gap over 25 % explained");
    // Condition 4: per cycle, the unassisted human tires and tracks worse; assisting the deficit
    // keeps the tracking and lowers the fatigue.
    let cycles = std::fs::read_to_string(dir.join("fatigue-cycles.csv")).expect("fatigue-cycles.csv");
    let rows: Vec<Vec<String>> = cycles.lines().skip(1).map(|l| l.split(',').map(str::to_owned).collect()).collect();
    assert_eq!(rows.len(), 8, "4 variants x 2 cycles");
    let at = |variant: &str, cycle: &str, column: usize| -> f64 {
        rows.iter().find(|r| r[0] == variant && r[1] == cycle).expect("row")[column].parse().expect("number")
    };
    assert!(at("alone", "2", 6) > at("alone", "1", 6) && at("alone", "2", 2) > at("alone", "1", 2));
    assert!(at("deficit", "2", 6) < at("alone", "2", 6) && at("deficit", "2", 2) < at("alone", "2", 2));
    assert!(at("deficit", "2", 5) > at("deficit", "1", 5), "the exoskeleton's share grows");
    assert!(dir.join("fig-fatigue.png").is_file() && dir.join("fatigue-pid.csv").is_file());
    assert!(report.contains("## Beyond the paper: a fatiguing human (condition 4)"));
}

/// Rows of a CSV file as maps from its header's names.
fn csv_rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("a header").split(',').map(str::to_owned).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(str::to_owned)).collect()).collect()
}

#[test]
fn stiffness_runs_the_five_sessions_and_reports_the_orderings_of_its_own_data() {
    let out = tempfile::tempdir().expect("temp dir");
    let o = out.path().to_str().expect("utf-8");
    // The statistics need the Python package, built after cargo's tests: a Python that cannot
    // run is reported, not fatal (tests/python/test_stiffness_experiment.py runs them).
    let run = exo(&["experiment", "stiffness", "--out", o, "--evaluations", "40", "--python", "/nonexistent/python3"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(String::from_utf8_lossy(&run.stdout).contains("statistics not run: see the report"));
    let dir = out.path().join("stiffness");
    for f in [
        "tracking.csv",
        "isometric.csv",
        "borg.csv",
        "mvt.csv",
        "slopes.csv",
        "example-p1.csv",
        "fig5-example.png",
        "fig8-task-error.svg",
        "fig9-metabolic-cost.png",
        "fig10-fatigue.png",
        "report.md",
    ] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    let tracking = csv_rows(&dir.join("tracking.csv"));
    assert_eq!(tracking.len(), 9 * 5 * 6, "9 participants, 5 sessions, 6 repetitions");
    let sessions = ["Baseline", "Proportional", "Integral 1s", "Integral 2s", "Control"];
    let mean = |column: &str, session: &str| -> f64 {
        let v: Vec<f64> = tracking
            .iter()
            .filter(|r| r["session"] == session && r["repetition"] != "1")
            .map(|r| r[column].parse::<f64>().expect("number"))
            .collect();
        assert_eq!(v.len(), 45, "{session}: repetitions 2-6 of nine participants");
        v.iter().sum::<f64>() / v.len() as f64
    };
    let error = sessions.map(|s| mean("task_error_deg", s));
    let cost = sessions.map(|s| mean("metabolic_cost", s));
    let scale = sessions.map(|s| mean("mean_scale", s));
    // The study's orderings that the model reproduces, from the data: task error higher in
    // Baseline than in every other session; metabolic cost highest in Baseline, lowest in Control.
    assert!(error[1..].iter().all(|e| *e < error[0]), "{error:?}");
    assert!(cost[1..].iter().all(|c| *c < cost[0]) && cost[..4].iter().all(|c| *c > cost[4]), "{cost:?}");
    // The laws: no aid in Baseline, no perturbation in Control, the co-contraction's share between.
    assert_eq!((scale[0], scale[4]), (1.0, 0.0));
    assert!(scale[1..4].iter().all(|s| (0.3..0.95).contains(s)), "{scale:?}");
    // Baseline is day 1 and Control day 5 for everyone; the aided days are shuffled.
    for r in &tracking {
        match r["session"].as_str() {
            "Baseline" => assert_eq!(r["day"], "1"),
            "Control" => assert_eq!(r["day"], "5"),
            _ => assert!(["2", "3", "4"].contains(&r["day"].as_str())),
        }
    }
    let orders: std::collections::HashSet<String> = (1..=9)
        .map(|p| {
            let mut days: Vec<(String, String)> = tracking
                .iter()
                .filter(|r| r["participant"] == p.to_string() && r["repetition"] == "1")
                .map(|r| (r["day"].clone(), r["session"].clone()))
                .collect();
            days.sort();
            days.into_iter().map(|(_, s)| s).collect::<Vec<_>>().join(",")
        })
        .collect();
    assert!(orders.len() > 1, "the aided sessions are shuffled per participant");
    // Seven isometric blocks, both tasks, both muscles; median frequencies of surface EMG.
    let isometric = csv_rows(&dir.join("isometric.csv"));
    assert_eq!(isometric.len(), 9 * 5 * 7 * 2 * 2);
    assert!(
        isometric.iter().all(|r| (40.0..200.0).contains(&r["median_frequency_hz"].parse::<f64>().expect("number")))
    );
    let borg = csv_rows(&dir.join("borg.csv"));
    assert_eq!(borg.len(), 45);
    for r in &borg {
        for k in ["pf_initial", "pf_final"] {
            let v: f64 = r[k].parse().expect("number");
            assert!((0.0..=10.0).contains(&v) && (2.0 * v).fract() == 0.0, "CR10 in half points: {v}");
        }
    }
    // The report's numbers are the data's.
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report");
    for (k, s) in sessions.iter().enumerate() {
        let row = cell(&report, s, 1);
        assert!(row.starts_with(&format!("{:.3} ±", error[k])), "{s}: {row} vs {}", error[k]);
        assert!(cell(&report, s, 2).starts_with(&format!("{:.3} ±", cost[k])), "{s}");
    }
    assert!(report.contains("| Task error is higher in Baseline than in every other session (Sec. 3.2, p < 0.001) |"));
    assert!(report.contains("The statistics were not run: cannot run /nonexistent/python3"));
    assert!(report.contains("### Where the simulation differs, and why"));
    // Bad settings are refused before anything runs.
    for (args, message) in [
        (&["--participants", "10"][..], "participants must be in [1, 9]"),
        (&["--evaluations", "3"][..], "evaluations must be in [10, 10000]"),
    ] {
        let mut all = vec!["experiment", "stiffness", "--out", o];
        all.extend_from_slice(args);
        let run = exo(&all);
        assert_eq!(run.status.code(), Some(1), "{args:?}");
        assert!(String::from_utf8_lossy(&run.stderr).contains(message), "{}", String::from_utf8_lossy(&run.stderr));
    }
}
