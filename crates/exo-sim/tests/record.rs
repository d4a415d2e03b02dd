//! `exo sim record` writes a recording in the format of docs/recording-format.md: the files,
//! headers, rates and metadata that `exo-train` reads, small enough to keep, deterministic.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

mod common;

use std::path::PathBuf;

use exo_sim::record::{RecordOptions, record};
use exo_sim::{MotionKind, Preset, SubjectSpec};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("exo-sim-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn rows(path: &std::path::Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines().skip(1).map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap()).collect()).collect()
}

#[test]
fn records_m1_to_m4_in_the_training_format() {
    let dir = temp_dir("s1");
    let summary = record(&SubjectSpec::preset(Preset::S1), &common::template(), &dir, &RecordOptions { seed: 5, ..RecordOptions::default() }).unwrap();
    assert!(summary.bytes < 6_000_000, "{} bytes", summary.bytes);
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["format"], "exo-recording");
    assert_eq!(meta["format_version"], 1);
    assert_eq!(meta["subject"]["id"], "s1");
    assert_eq!(meta["subject"]["height_m"], 1.89);
    assert_eq!(meta["emg"]["sample_rate_hz"], 1000.0);
    assert_eq!(meta["emg"]["mvc_trial"], "MVC_emg.csv");
    assert_eq!(meta["knee"]["sample_rate_hz"], 200.0);
    assert_eq!(meta["knee"]["angle_unit"], "rad");
    let ids: Vec<&str> = meta["motions"].as_array().unwrap().iter().map(|m| m["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["M1", "M2", "M3", "M4"]);
    let rest = meta["emg"]["rest"].as_f64().unwrap();
    assert!(rest > 0.0 && rest < 10.0, "{rest}");
    for id in ids {
        let header = std::fs::read_to_string(dir.join(format!("{id}_knee.csv"))).unwrap();
        assert!(header.starts_with("t,knee_angle,knee_torque,knee_internal_torque\n"));
        let knee = rows(&dir.join(format!("{id}_knee.csv")));
        let emg = rows(&dir.join(format!("{id}_emg.csv")));
        assert!(knee.len() > 8000 && emg.len() > 40_000, "{id}: {} {}", knee.len(), emg.len());
        for w in knee.windows(2) {
            assert!((w[1][0] - w[0][0] - 0.005).abs() < 1e-6, "{id}: knee spacing {:?}", w);
        }
        for w in emg.windows(2) {
            assert!((w[1][0] - w[0][0] - 0.001).abs() < 1e-6, "{id}: emg spacing");
        }
        // Knee data lie within the EMG span; no device, so the internal torque is the torque.
        assert!(knee[0][0] >= emg[0][0] && knee.last().unwrap()[0] <= emg.last().unwrap()[0]);
        assert!(knee.iter().all(|r| r[2] == r[3] && r.iter().all(|v| v.is_finite())));
        let max_angle = knee.iter().map(|r| r[1]).fold(f64::MIN, f64::max);
        assert!(max_angle > 0.9, "{id}: {max_angle}");
    }
    let mvc = rows(&dir.join("MVC_emg.csv"));
    assert_eq!(mvc.len(), 6000);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn recordings_are_deterministic() {
    let (a, b) = (temp_dir("det-a"), temp_dir("det-b"));
    let options = RecordOptions { seed: 9, truth: true, motions: vec![MotionKind::M4Stairs] };
    let spec = SubjectSpec::preset(Preset::S3);
    record(&spec, &common::template(), &a, &options).unwrap();
    record(&spec, &common::template(), &b, &options).unwrap();
    for file in ["meta.json", "M4_emg.csv", "M4_knee.csv", "M4_truth.csv", "MVC_emg.csv"] {
        let (x, y) = (std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap());
        assert!(x == y, "{file} differs");
    }
    std::fs::remove_dir_all(&a).unwrap();
    std::fs::remove_dir_all(&b).unwrap();
}
