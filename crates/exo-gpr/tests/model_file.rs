//! The model file: round trip, and every kind of bad file fails with an error naming what is
//! wrong (wrong version, flipped bytes, truncation, NaN weights, wrong dimensions, ...).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use exo_gpr::file::payload_sha256;
use exo_gpr::{
    AnyModel, GprModel, KernelFamily, LoadLimits, MAX_FILE_BYTES, MAX_TRAINING_POINTS,
    ModelFileError, SparseGprModel,
};
use proptest::prelude::*;
use serde_json::{Value, json};

fn small_model() -> GprModel {
    common::synthetic_model(12, KernelFamily::Rbf)
}

fn file_text() -> String {
    small_model().to_json_string()
}

/// Re-serializes an edited envelope with a freshly computed (valid) checksum, so the test
/// reaches the check behind the checksum.
fn reseal(root: Value) -> Vec<u8> {
    let payload = serde_json::to_string(&root["payload"]).unwrap();
    let sum = payload_sha256(&payload);
    format!("{{\"format\":{},\"format_version\":{},\"checksum\":\"sha256:{sum}\",\"payload\":{payload}}}", root["format"], root["format_version"]).into_bytes()
}

fn edited(edit: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut root: Value = serde_json::from_str(&file_text()).unwrap();
    edit(&mut root["payload"]);
    reseal(root)
}

/// The file as format version 1 wrote it: with the packed Cholesky factor.
fn as_version_1(text: &str, factor: Option<Vec<f64>>) -> Vec<u8> {
    let model = GprModel::from_json_bytes(text.as_bytes()).unwrap();
    let mut root: Value = serde_json::from_str(text).unwrap();
    root["format_version"] = json!(1);
    root["payload"]["exact"]
        .as_object_mut()
        .unwrap()
        .remove("std_table");
    let l = factor.unwrap_or_else(|| common::cholesky_packed(model.parts()));
    root["payload"]["exact"]["cholesky_lower_packed"] = json!(l);
    reseal(root)
}

fn load_err(bytes: &[u8]) -> ModelFileError {
    match GprModel::from_json_bytes(bytes) {
        Ok(_) => panic!("a bad file loaded"),
        Err(e) => e,
    }
}

#[test]
fn round_trip_is_bit_exact() {
    let mut model = small_model();
    let text = model.to_json_string();
    let mut back = GprModel::from_json_bytes(text.as_bytes()).unwrap();
    assert_eq!(back.parts(), model.parts());
    for q in [[10.0, 0.3], [55.0, 1.7], [200.0, -1.0]] {
        assert_eq!(
            back.predict_mean_std(&q).unwrap(),
            model.predict_mean_std(&q).unwrap()
        );
    }
    // Writing the loaded model again gives the same bytes.
    assert_eq!(back.to_json_string(), text);
    // The checksum covers the payload's bytes: even reformatting is detected.
    let pretty =
        serde_json::to_string_pretty(&serde_json::from_str::<Value>(&text).unwrap()).unwrap();
    assert!(matches!(
        load_err(pretty.as_bytes()),
        ModelFileError::ChecksumMismatch { .. }
    ));

    let dir = std::env::temp_dir().join(format!("exo-gpr-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.json");
    model.save(&path).unwrap();
    assert_eq!(GprModel::load(&path).unwrap().parts(), model.parts());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn wrong_version_is_refused() {
    assert!(
        file_text().starts_with(
            "{\"format\":\"exo-gpr-model\",\"format_version\":3,\"checksum\":\"sha256:"
        )
    );
    for (version, shown) in [("4", "4"), ("0", "0"), ("3.0", "3.0"), ("\"3\"", "\"3\"")] {
        let text = file_text().replacen(
            "\"format_version\":3",
            &format!("\"format_version\":{version}"),
            1,
        );
        let e = load_err(text.as_bytes());
        assert!(
            matches!(e, ModelFileError::UnsupportedVersion { .. }),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            format!(
                "model file format_version {shown} is not supported (this build reads versions 1 to 3)"
            )
        );
    }
    let text = file_text().replacen("\"format_version\":3,", "", 1);
    assert_eq!(
        load_err(text.as_bytes()).to_string(),
        "model file format_version missing is not supported (this build reads versions 1 to 3)"
    );
}

#[test]
fn version_1_files_load_and_their_factor_is_checked() {
    let text = file_text();
    let model = GprModel::from_json_bytes(text.as_bytes()).unwrap();
    let v1 = as_version_1(&text, None);
    let mut back = GprModel::from_json_bytes(&v1).unwrap();
    assert_eq!(back.parts(), model.parts());
    let mut fresh = model.clone();
    for q in [[10.0, 0.3], [55.0, 1.7]] {
        assert_eq!(
            back.predict_mean_std(&q).unwrap(),
            fresh.predict_mean_std(&q).unwrap()
        );
    }
    // Saving writes version 2, without the factor.
    let again = back.to_json_string();
    assert_eq!(again, text);
    assert!(!again.contains("cholesky"));

    // The factor of version 1 must be present, finite, of the right size and factor the matrix.
    let mut root: Value = serde_json::from_slice(&v1).unwrap();
    root["payload"]["exact"]
        .as_object_mut()
        .unwrap()
        .remove("cholesky_lower_packed");
    assert_eq!(
        load_err(&reseal(root)).to_string(),
        "model file payload is malformed: missing field `cholesky_lower_packed` (required in format_version 1)"
    );
    let mut l = common::cholesky_packed(model.parts());
    l[7] = f64::NAN;
    assert_eq!(
        load_err(&as_version_1(&text, Some(l))).to_string(),
        "model file payload is invalid: cholesky_lower[7] is not finite (NaN)"
    );
    let mut l = common::cholesky_packed(model.parts());
    l.pop();
    assert_eq!(
        load_err(&as_version_1(&text, Some(l))).to_string(),
        "model file payload is invalid: cholesky_lower has 77 values, expected 78"
    );
    let mut l = common::cholesky_packed(model.parts());
    l[0] = -1.0;
    assert_eq!(
        load_err(&as_version_1(&text, Some(l))).to_string(),
        "model file payload is invalid: cholesky factor diagonal entry 0 must be > 0 (got -1)"
    );
    let mut l = common::cholesky_packed(model.parts());
    l[40] *= 1.001;
    assert!(
        load_err(&as_version_1(&text, Some(l))).to_string().starts_with(
            "model file payload is invalid: cholesky_lower does not factor K + (noise_level + regularization) I: |L L^T - K|[8][4] = "
        )
    );
    // A factor in a version 2 file is refused rather than ignored.
    let mut root: Value = serde_json::from_slice(&v1).unwrap();
    root["format_version"] = json!(2);
    assert_eq!(
        load_err(&reseal(root)).to_string(),
        "model file payload is malformed: unknown field `cholesky_lower_packed` in format_version 2 (the factor is recomputed at load; only version 1 stored it)"
    );
}

/// A model whose table is quick to build in a debug build: 40 points, length scales wide
/// against the box (2 x 2 cells).
fn table_model() -> GprModel {
    let (x, y) = common::training_set(40, 7);
    let kernel = exo_gpr::Kernel::new(KernelFamily::Rbf, 1.2, vec![60.0, 1.5], 4e-3).unwrap();
    let meta = exo_gpr::ModelMeta::default_for(2, exo_gpr::Provenance::now("exo-gpr tests"));
    let mut m = GprModel::fit(kernel, 2, x, &y, true, 1e-10, meta).unwrap();
    assert!(m.precompute_std_table().unwrap());
    m
}

#[test]
fn version_3_tables_round_trip_and_agree_with_the_exact_std() {
    let mut model = table_model();
    let text = model.to_json_string();
    let mut loaded = GprModel::from_json_bytes(text.as_bytes()).unwrap();
    assert!(
        matches!(loaded.std_method(), exo_gpr::StdMethod::Table { .. }),
        "{:?}",
        loaded.std_method()
    );
    assert_eq!(loaded.std_table().unwrap().1, model.std_table().unwrap().1);
    assert_eq!(loaded.to_json_string(), text);
    // Inside the box, around it and far away: within the certificate of the Cholesky std.
    let tol = 1e-9 * loaded.kernel().prior_variance().sqrt() * loaded.parts().output.y_std;
    let mean_bound = loaded.mean_table_bound().unwrap();
    assert!(mean_bound <= exo_gpr::mean_table::MEAN_TABLE_TOLERANCE);
    let mut rng = common::Rng::new(3);
    for i in 0..400 {
        let x = match i % 3 {
            0 => [rng.uniform(-10.0, 90.0), rng.uniform(0.05, 1.9)],
            1 => [rng.uniform(-80.0, 160.0), rng.uniform(-1.5, 3.5)],
            _ => [rng.uniform(-2000.0, 2000.0), rng.uniform(-60.0, 60.0)],
        };
        let (m1, s1) = loaded.predict_mean_std(&x).unwrap();
        let (m0, s0) = model.predict_mean_std_exact(&x).unwrap();
        // The mean table's, within its certified bound (the exact sum outside its region).
        assert!((m1 - m0).abs() <= mean_bound, "{x:?}: {m1} vs {m0}");
        assert!((s1 - s0).abs() <= tol, "{x:?}: {s1} vs {s0}");
    }
    // Disabled, the model uses the eigenbasis or Cholesky path again.
    loaded.set_std_table_enabled(false);
    assert!(!matches!(
        loaded.std_method(),
        exo_gpr::StdMethod::Table { .. }
    ));
}

#[test]
fn a_table_that_does_not_belong_to_the_model_is_refused() {
    let text = table_model().to_json_string();
    let root: Value = serde_json::from_str(&text).unwrap();
    // One coefficient changed (resealed: past the checksum): the check points see it.
    let mut bad = root.clone();
    let c = &mut bad["payload"]["exact"]["std_table"]["coefficients"][3];
    *c = json!(c.as_f64().unwrap() + 1e-6);
    let e = load_err(&reseal(bad)).to_string();
    assert!(e.starts_with("model file payload is invalid: exact.std_table disagrees with the exact std at check point"), "{e}");
    // The table of another fit (other noise) fails too.
    let mut other = root.clone();
    other["payload"]["kernel"]["noise_level"] = json!(5e-3);
    let e = load_err(&reseal(other)).to_string();
    assert!(
        e.contains("alpha is inconsistent") || e.contains("std_table disagrees"),
        "{e}"
    );
    // A coarser table than the kernel allows: refused from the recomputed bound.
    let mut coarse = root.clone();
    let t = &mut coarse["payload"]["exact"]["std_table"];
    let cells = t["cells"].clone();
    t["degree"] = json!(3);
    let n = cells[0].as_u64().unwrap() * cells[1].as_u64().unwrap() * 16;
    t["coefficients"] = json!(vec![0.1; n as usize]);
    let e = load_err(&reseal(coarse)).to_string();
    assert!(
        e.starts_with(
            "model file payload is invalid: exact.std_table is too coarse for the kernel"
        ),
        "{e}"
    );
    // Claimed sizes are bounded before anything is sized from them.
    for (field, value, expected) in [
        (
            "degree",
            json!(1_000_000_000u64),
            "exact.std_table.degree: 1000000000 is not within 1..=40",
        ),
        (
            "cells",
            json!([1u64 << 40, 2]),
            "exact.std_table.cells: cells[0] = 1099511627776 is not within 1..=64",
        ),
        (
            "cells",
            json!([64, 64]),
            "exact.std_table.cells: [64, 64] cells of degree",
        ),
        (
            "cells",
            json!([2]),
            "std_table.cells has 1 values, expected 2",
        ),
        (
            "region_min",
            json!([0.0, 1.0, 2.0]),
            "std_table.region_min has 3 values, expected 2",
        ),
    ] {
        let mut r = root.clone();
        r["payload"]["exact"]["std_table"][field] = value;
        let e = load_err(&reseal(r)).to_string();
        assert!(e.contains(expected), "{field}: {e}");
    }
    let mut r = root.clone();
    r["payload"]["exact"]["std_table"]["coefficients"] = json!([0.5]);
    assert!(
        load_err(&reseal(r))
            .to_string()
            .contains("std_table.coefficients has 1 values, expected")
    );
    // A table in a version 2 file is a schema error.
    let mut r = root;
    r["format_version"] = json!(2);
    assert_eq!(
        load_err(&reseal(r)).to_string(),
        "model file payload is malformed: unknown field `std_table` in format_version 2 (tables are version 3 on)"
    );
}

#[test]
fn version_2_files_still_load_with_the_eigenbasis() {
    let text = table_model().to_json_string();
    let mut root: Value = serde_json::from_str(&text).unwrap();
    root["format_version"] = json!(2);
    root["payload"]["exact"]
        .as_object_mut()
        .unwrap()
        .remove("std_table");
    let m = GprModel::from_json_bytes(&reseal(root)).unwrap();
    assert!(!matches!(m.std_method(), exo_gpr::StdMethod::Table { .. }));
    // Saving writes version 3 (a null table until one is precomputed).
    let text = m.to_json_string();
    assert!(text.starts_with("{\"format\":\"exo-gpr-model\",\"format_version\":3,"));
    assert!(text.contains("\"std_table\":null"));
    assert!(m.std_table().is_none());
    // Version 3 requires the field (a version digit flipped from 2 to 3 does not load).
    let mut root: Value = serde_json::from_str(&text).unwrap();
    root["payload"]["exact"]
        .as_object_mut()
        .unwrap()
        .remove("std_table");
    assert_eq!(
        load_err(&reseal(root)).to_string(),
        "model file payload is malformed: missing field `std_table` (required in format_version 3; null when the model has no table)"
    );
}

#[test]
fn a_thousand_point_model_file_is_small() {
    // 300 points here (a debug build factorizes slowly); the size is linear in n.
    let model = common::synthetic_model(300, KernelFamily::Rbf);
    let bytes = model.to_json_string().len();
    assert!(bytes < 75_000, "{bytes} bytes for 300 points");
}

#[test]
fn wrong_format_and_checksum_fields_are_refused() {
    let text = file_text().replacen("exo-gpr-model", "other-model", 1);
    assert_eq!(
        load_err(text.as_bytes()).to_string(),
        "not an exo GPR model file: format is \"other-model\", expected \"exo-gpr-model\""
    );
    let mut root: Value = serde_json::from_str(&file_text()).unwrap();
    root["checksum"] = json!("md5:abc");
    let e = load_err(&serde_json::to_vec(&root).unwrap());
    assert_eq!(
        e.to_string(),
        "model file checksum field is malformed: \"md5:abc\" does not start with \"sha256:\""
    );
    root.as_object_mut().unwrap().remove("checksum");
    let e = load_err(&serde_json::to_vec(&root).unwrap());
    assert_eq!(
        e.to_string(),
        "model file checksum field is malformed: missing"
    );
    let e = load_err(b"[1, 2]");
    assert!(matches!(e, ModelFileError::Schema { .. }), "{e:?}");
    let text = file_text().replacen("\"checksum\"", "\"checksun\"", 1);
    assert!(
        load_err(text.as_bytes())
            .to_string()
            .starts_with("model file payload is malformed: envelope: unknown field `checksun`")
    );
}

#[test]
fn an_edited_number_fails_the_checksum() {
    let text = file_text();
    let i = text.find("\"alpha\":[").unwrap() + 9;
    let j = i + text[i..].find(',').unwrap();
    // Same value, other spelling: still a change of the stored bytes.
    let bad = format!(
        "{}{:e}{}",
        &text[..i],
        text[i..j].parse::<f64>().unwrap(),
        &text[j..]
    );
    assert_ne!(bad, text);
    let e = load_err(bad.as_bytes());
    assert!(
        matches!(e, ModelFileError::ChecksumMismatch { .. }),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .starts_with("model file checksum mismatch (file corrupted or edited): stored sha256 ")
    );
}

#[test]
fn no_single_bit_flip_anywhere_loads() {
    let text = file_text().into_bytes();
    let mut kinds = std::collections::BTreeMap::new();
    for pos in 0..text.len() - 1 {
        for bit in [0x01u8, 0x02, 0x10] {
            let mut bad = text.clone();
            bad[pos] ^= bit;
            match GprModel::from_json_bytes(&bad) {
                Ok(_) => panic!(
                    "flipping bit {bit:#x} of byte {pos} ({:?}) still loads",
                    text[pos] as char
                ),
                Err(e) => {
                    let kind = format!("{e:?}");
                    *kinds
                        .entry(kind.split([' ', '(', '{']).next().unwrap().to_string())
                        .or_insert(0) += 1;
                }
            }
        }
    }
    // The checksum catches the edits that stay valid JSON.
    assert!(
        kinds.get("ChecksumMismatch").copied().unwrap_or(0) > 100,
        "{kinds:?}"
    );
}

#[test]
fn truncated_files_never_load() {
    let text = file_text().into_bytes();
    // Dropping only the final newline leaves a complete document; anything shorter is truncated.
    for len in 0..text.len() - 1 {
        let e = load_err(&text[..len]);
        assert!(
            matches!(e, ModelFileError::Truncated { .. }),
            "length {len}: {e:?}"
        );
        assert!(
            e.to_string().starts_with("model file is truncated: "),
            "{e}"
        );
    }
}

#[test]
fn nan_weights_are_refused_by_name() {
    // JSON encoders write NaN as null.
    let bad = edited(|p| p["exact"]["alpha"][3] = Value::Null);
    let e = load_err(&bad);
    assert_eq!(
        e.to_string(),
        "model file payload is invalid: alpha[3] is not finite (NaN)"
    );
    let bad = edited(|p| p["exact"]["y_train"][7] = Value::Null);
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: y_train[7] is not finite (NaN)"
    );
    let bad = edited(|p| p["exact"]["x_train"][2][1] = Value::Null);
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: x_train[5] is not finite (NaN)"
    );
    let bad = edited(|p| p["kernel"]["amplitude"] = Value::Null);
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: kernel.amplitude is not finite (NaN)"
    );
    // Python's json module writes a bare NaN token, which is not JSON.
    let text = file_text();
    let i = text.find("\"alpha\":[").unwrap() + 9;
    let j = i + text[i..].find(',').unwrap();
    let bad = format!("{}NaN{}", &text[..i], &text[j..]);
    assert!(matches!(
        load_err(bad.as_bytes()),
        ModelFileError::NotJson { .. }
    ));
}

#[test]
fn wrong_dimensions_are_refused_by_name() {
    let bad = edited(|p| {
        p["exact"]["x_train"][0]
            .as_array_mut()
            .unwrap()
            .push(json!(1.0))
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: x_train: row 0 has 3 values, expected 2 (one per input)"
    );
    let bad = edited(|p| {
        p["exact"]["alpha"].as_array_mut().unwrap().pop();
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: alpha has 11 values, expected 12"
    );
    let bad = edited(|p| {
        p["exact"]["y_train"]
            .as_array_mut()
            .unwrap()
            .push(json!(0.5));
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: y_train has 13 values, expected 12"
    );
    let bad = edited(|p| p["kernel"]["length_scale"] = json!([1.0, 2.0, 3.0]));
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: kernel.length_scale has 3 values, expected 1 (isotropic) or 2 (one per input)"
    );
    let bad = edited(|p| p["inputs"]["units"] = json!(["N*m"]));
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: input_units: has 1 entries, expected one per input (2)"
    );
    let bad = edited(|p| p["training_box"]["max"] = json!([90.0]));
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: training_box.max has 1 values, expected 2"
    );
}

#[test]
fn schema_errors_name_the_field() {
    let bad = edited(|p| {
        p["exact"].as_object_mut().unwrap().remove("alpha");
    });
    assert!(
        load_err(&bad)
            .to_string()
            .starts_with("model file payload is malformed: missing field `alpha`")
    );
    let bad = edited(|p| p["surprise"] = json!(1));
    assert!(
        load_err(&bad)
            .to_string()
            .starts_with("model file payload is malformed: unknown field `surprise`")
    );
    let bad = edited(|p| p["kernel"]["family"] = json!("dot_product"));
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is malformed: kernel.family \"dot_product\" is not one of \"rbf\", \"matern\""
    );
    let bad = edited(|p| {
        p["kernel"]["family"] = json!("matern");
        p["kernel"]["nu"] = json!(3.5);
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: kernel.nu must be 0.5, 1.5 or 2.5 (got 3.5)"
    );
}

#[test]
fn inconsistent_weights_are_refused() {
    let inconsistent = "model file payload is invalid: alpha is inconsistent with the kernel, x_train and y_train: max |(K + (noise_level + regularization) I) alpha - y_train| = ";
    let bad = edited(|p| p["exact"]["alpha"].as_array_mut().unwrap().swap(0, 5));
    let e = load_err(&bad);
    assert!(e.to_string().starts_with(inconsistent), "{e}");
    // The factor is recomputed from the stored hyperparameters and inputs: editing any of them
    // (with a valid checksum) breaks the weights.
    let bad = edited(|p| p["kernel"]["length_scale"][0] = json!(31.0));
    assert!(load_err(&bad).to_string().starts_with(inconsistent));
    let bad = edited(|p| p["kernel"]["noise_level"] = json!(8e-3));
    assert!(load_err(&bad).to_string().starts_with(inconsistent));
    let bad = edited(|p| p["exact"]["x_train"].as_array_mut().unwrap().swap(1, 4));
    assert!(load_err(&bad).to_string().starts_with(inconsistent));
    let bad = edited(|p| p["exact"]["y_train"][3] = json!(0.25));
    assert!(load_err(&bad).to_string().starts_with(inconsistent));
    let bad = edited(|p| p["training_box"]["min"][0] = json!(-1000.0));
    assert!(load_err(&bad).to_string().starts_with(
        "model file payload is invalid: training_box.min[0] is -1000 but the training inputs give"
    ));
    let bad = edited(|p| {
        p["kernel"]["noise_level"] = json!(0.0);
        p["exact"]["regularization"] = json!(0.0);
        p["exact"]["x_train"][1] = p["exact"]["x_train"][0].clone();
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: K + (noise_level + regularization) I is not positive definite; increase the noise level or the regularization"
    );
}

#[test]
fn kind_and_io_errors() {
    let model = small_model();
    let e = SparseGprModel::from_json_bytes(model.to_json_string().as_bytes()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "model file holds a exact model, expected sparse"
    );
    let sparse = SparseGprModel::from_exact(&model, 4).unwrap();
    let e = GprModel::from_json_bytes(sparse.to_json_string().as_bytes()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "model file holds a sparse model, expected exact"
    );
    let e = GprModel::load("/nonexistent/dir/model.json").unwrap_err();
    assert!(matches!(e, ModelFileError::Io { .. }));
    assert!(
        e.to_string().starts_with("/nonexistent/dir/model.json: "),
        "{e}"
    );
    let e = model.save("/nonexistent/dir/model.json").unwrap_err();
    assert!(
        e.to_string()
            .starts_with("/nonexistent/dir/model.json.tmp: "),
        "{e}"
    );
}

#[test]
fn sparse_files_round_trip_and_check_their_factor() {
    let model = common::synthetic_model(40, KernelFamily::Matern32);
    let mut sparse = SparseGprModel::from_exact(&model, 10).unwrap();
    let text = sparse.to_json_string();
    let mut back = SparseGprModel::from_json_bytes(text.as_bytes()).unwrap();
    assert_eq!(back.parts(), sparse.parts());
    assert_eq!(
        back.predict_mean_std(&[20.0, 1.0]).unwrap(),
        sparse.predict_mean_std(&[20.0, 1.0]).unwrap()
    );
    let mut root: Value = serde_json::from_str(&text).unwrap();
    root["payload"]["sparse"]["inducing_points"][0][0] = json!(1234.5);
    let e = SparseGprModel::from_json_bytes(&reseal(root)).unwrap_err();
    assert!(
        e.to_string().starts_with(
            "model file payload is invalid: cholesky_kuu: does not factor k(Z, Z) + jitter I"
        ),
        "{e}"
    );
    let mut root: Value = serde_json::from_str(&text).unwrap();
    root["payload"]["sparse"]["weights"][2] = Value::Null;
    let e = SparseGprModel::from_json_bytes(&reseal(root)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "model file payload is invalid: weights[2] is not finite (NaN)"
    );
}

// ----- bounded reads: size, file kind, point count, declared sizes -----

/// The bundled model of the repository (1000 training points).
fn bundled_model_bytes() -> Vec<u8> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/s1-default.gpr.json");
    std::fs::read(path).unwrap()
}

#[test]
fn dev_zero_is_refused_at_the_size_cap() {
    // `/dev/zero` never ends: it is refused from its metadata, before it is opened or read (the
    // cut-off read itself is tested on `/dev/zero` in `src/file.rs`).
    let start = std::time::Instant::now();
    let e = AnyModel::load("/dev/zero").unwrap_err();
    assert!(matches!(e, ModelFileError::NotARegularFile { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        "/dev/zero: a character device is not a model file (a model file must be a regular file)"
    );
    let e = GprModel::load_with("/dev/zero", &LoadLimits::DEFAULT.with_max_bytes(10)).unwrap_err();
    assert!(matches!(e, ModelFileError::NotARegularFile { .. }), "{e:?}");
    // Generous: it shows the endless file was not read, on a loaded machine too.
    assert!(start.elapsed() < std::time::Duration::from_secs(5));
}

#[cfg(unix)]
#[test]
fn a_fifo_is_refused_without_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("model.gpr.json");
    let status = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(status.success());
    // Opening a FIFO for reading blocks until a writer appears: run the load on a thread and
    // give it a deadline, so a regression fails instead of hanging the test run.
    let path = fifo.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(SparseGprModel::load(&path).map(|_| ()));
    });
    let result = rx
        .recv_timeout(std::time::Duration::from_secs(5))
        .expect("loading a FIFO hangs");
    let e = result.unwrap_err();
    assert!(matches!(e, ModelFileError::NotARegularFile { .. }), "{e:?}");
    assert_eq!(
        e.to_string(),
        format!(
            "{}: a FIFO is not a model file (a model file must be a regular file)",
            fifo.display()
        )
    );
    // A directory is refused the same way.
    let e = AnyModel::load(dir.path()).unwrap_err();
    assert!(
        e.to_string()
            .ends_with("a directory is not a model file (a model file must be a regular file)")
    );
}

#[test]
fn a_file_above_the_size_cap_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // A sparse file one byte above the default cap: refused from its size, never read.
    let big = dir.path().join("big.gpr.json");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(MAX_FILE_BYTES + 1)
        .unwrap();
    let e = GprModel::load(&big).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "{}: model file has at least 67108865 bytes, above the limit of 67108864 bytes (LoadLimits::max_bytes)",
            big.display()
        )
    );
    // A valid model file above a lowered cap, from a path and from bytes.
    let text = file_text();
    let path = dir.path().join("small.gpr.json");
    std::fs::write(&path, &text).unwrap();
    let size = text.len() as u64;
    let limits = LoadLimits::DEFAULT.with_max_bytes(size - 1);
    match GprModel::load_with(&path, &limits).unwrap_err() {
        ModelFileError::FileTooLarge {
            path: p,
            size: s,
            limit,
        } => assert_eq!((p, s, limit), (path.clone(), size, size - 1)),
        other => panic!("{other:?}"),
    }
    let e = GprModel::from_json_bytes_with(text.as_bytes(), &limits).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "model file contents have {size} bytes, above the limit of {} bytes (LoadLimits::max_bytes)",
            size - 1
        )
    );
    // At the cap exactly it loads.
    let limits = LoadLimits::DEFAULT.with_max_bytes(size);
    assert!(GprModel::load_with(&path, &limits).is_ok());
}

/// A resealed exact file with `n` training points: any numbers (no fit), built in O(n).
fn file_with_points(n: usize) -> Vec<u8> {
    edited(|p| {
        let (x, y) = common::training_set(n, 7);
        p["exact"]["x_train"] = json!(x.chunks_exact(2).collect::<Vec<_>>());
        p["exact"]["y_train"] = json!(y);
        p["exact"]["alpha"] = json!(y);
    })
}

#[test]
fn four_thousand_training_points_are_refused_before_factorising() {
    let bytes = file_with_points(4000);
    assert!(bytes.len() < 400_000, "{} bytes", bytes.len());
    let start = std::time::Instant::now();
    let e = GprModel::from_json_bytes(&bytes).unwrap_err();
    // Factorising 4000 points takes minutes in a debug build: the refusal comes first.
    assert!(
        start.elapsed() < std::time::Duration::from_millis(500),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(
        e.to_string(),
        format!(
            "model file has 4000 x_train points, above the limit of {MAX_TRAINING_POINTS} (LoadLimits::max_points; loading costs O(n^3))"
        )
    );
    // Sparse models: the inducing points are bounded the same way.
    let model = common::synthetic_model(40, KernelFamily::Rbf);
    let text = SparseGprModel::from_exact(&model, 10)
        .unwrap()
        .to_json_string();
    let e = SparseGprModel::from_json_bytes_with(
        text.as_bytes(),
        &LoadLimits::DEFAULT.with_max_points(9),
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            ModelFileError::TooManyPoints {
                field: "inducing_points",
                found: 10,
                limit: 9
            }
        ),
        "{e:?}"
    );
}

#[test]
fn a_raised_limit_loads_a_larger_model() {
    // The same mechanism as raising the default for n > MAX_TRAINING_POINTS, at a size a debug
    // build factorises quickly: a 12-point model above a cap of 10 is refused, and loads, bit
    // for bit, once the caller raises the cap.
    let model = small_model();
    let text = model.to_json_string();
    let low = LoadLimits {
        max_points: 10,
        max_bytes: MAX_FILE_BYTES,
    };
    let e = GprModel::from_json_bytes_with(text.as_bytes(), &low).unwrap_err();
    assert!(
        matches!(
            e,
            ModelFileError::TooManyPoints {
                found: 12,
                limit: 10,
                ..
            }
        ),
        "{e:?}"
    );
    let raised = LoadLimits {
        max_points: 12,
        ..low
    };
    let back = GprModel::from_json_bytes_with(text.as_bytes(), &raised).unwrap();
    assert_eq!(back.parts(), model.parts());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.gpr.json");
    model.save(&path).unwrap();
    assert!(AnyModel::load_with(&path, &low).is_err());
    assert_eq!(
        GprModel::load_with(&path, &raised).unwrap().parts(),
        model.parts()
    );
    // Above the default: refused by default, accepted (up to the model's own checks) when
    // raised. The numbers here are not a fit, so the raised load fails later, at the weights.
    let bytes = file_with_points(MAX_TRAINING_POINTS + 1);
    assert!(matches!(
        GprModel::from_json_bytes(&bytes).unwrap_err(),
        ModelFileError::TooManyPoints { .. }
    ));
    assert_eq!(LoadLimits::default(), LoadLimits::DEFAULT);
    assert_eq!(LoadLimits::DEFAULT.max_points, MAX_TRAINING_POINTS);
}

#[test]
fn declared_sizes_that_disagree_with_the_arrays_are_refused() {
    let start = std::time::Instant::now();
    // The input count is that of `inputs.names`; rows of another width are refused.
    let bad = edited(|p| {
        p["inputs"]["names"] = json!(["a", "b", "c"]);
        p["inputs"]["units"] = json!(["1", "1", "1"]);
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: training_box.min has 2 values, expected 3"
    );
    let bad = edited(|p| {
        p["inputs"]["names"] = json!(["a", "b", "c"]);
        p["inputs"]["units"] = json!(["1", "1", "1"]);
        p["kernel"]["length_scale"] = json!([1.0]);
        p["training_box"]["min"]
            .as_array_mut()
            .unwrap()
            .push(json!(0.0));
        p["training_box"]["max"]
            .as_array_mut()
            .unwrap()
            .push(json!(1.0));
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: x_train: row 0 has 2 values, expected 3 (one per input)"
    );
    // More inputs than supported, and none.
    let names: Vec<String> = (0..17).map(|i| format!("x{i}")).collect();
    let bad = edited(|p| {
        p["inputs"]["names"] = json!(names);
        p["inputs"]["units"] = json!(names);
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: n_inputs must be between 1 and 8 (got 17)"
    );
    let bad = edited(|p| p["inputs"]["names"] = json!([]));
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: n_inputs must be between 1 and 8 (got 0)"
    );
    // Weights and targets of another length than x_train, on a large x_train: refused before
    // the kernel matrix is built.
    let big = |edit: fn(&mut Value)| {
        edited(|p| {
            let (x, y) = common::training_set(2000, 3);
            p["exact"]["x_train"] = json!(x.chunks_exact(2).collect::<Vec<_>>());
            p["exact"]["y_train"] = json!(y);
            p["exact"]["alpha"] = json!(y);
            edit(p);
        })
    };
    let bad = big(|p| {
        p["exact"]["alpha"].as_array_mut().unwrap().truncate(5);
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: alpha has 5 values, expected 2000"
    );
    let bad = big(|p| {
        p["exact"]["y_train"].as_array_mut().unwrap().pop();
    });
    assert_eq!(
        load_err(&bad).to_string(),
        "model file payload is invalid: y_train has 1999 values, expected 2000"
    );
    // A version 1 factor of the wrong length, with 2000 points: refused before factorising.
    let bad = big(|p| p["exact"]["cholesky_lower_packed"] = json!([1.0, 0.0, 1.0]));
    let mut root: Value = serde_json::from_slice(&bad).unwrap();
    root["format_version"] = json!(1);
    root["payload"]["exact"]
        .as_object_mut()
        .unwrap()
        .remove("std_table");
    assert_eq!(
        load_err(&reseal(root)).to_string(),
        "model file payload is invalid: cholesky_lower has 3 values, expected 2001000"
    );
    assert!(
        start.elapsed() < std::time::Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    // Sparse: weights and packed factors against the inducing points, n_train against them.
    let model = common::synthetic_model(40, KernelFamily::Rbf);
    let text = SparseGprModel::from_exact(&model, 10)
        .unwrap()
        .to_json_string();
    let sparse_err = |edit: &dyn Fn(&mut Value)| {
        let mut root: Value = serde_json::from_str(&text).unwrap();
        edit(&mut root["payload"]["sparse"]);
        SparseGprModel::from_json_bytes(&reseal(root))
            .unwrap_err()
            .to_string()
    };
    assert_eq!(
        sparse_err(&|s| {
            s["weights"].as_array_mut().unwrap().pop();
        }),
        "model file payload is invalid: weights has 9 values, expected 10"
    );
    assert_eq!(
        sparse_err(&|s| {
            s["cholesky_kuu_packed"]
                .as_array_mut()
                .unwrap()
                .push(json!(0.0));
        }),
        "model file payload is invalid: cholesky_kuu has 56 values, expected 55"
    );
    assert_eq!(
        sparse_err(&|s| s["cholesky_b_packed"] = json!([1.0])),
        "model file payload is invalid: cholesky_b has 1 values, expected 55"
    );
    assert_eq!(
        sparse_err(&|s| s["n_train"] = json!(3)),
        "model file payload is invalid: number of inducing points must be between 1 and n_train = 3 (got 10)"
    );
}

/// The envelope's prefix up to the payload, as written by this crate.
const PAYLOAD_AT: &str = "\"payload\":";

/// `bytes` with its checksum recomputed over the (edited) payload text, when the envelope is
/// still recognisable and the payload still UTF-8: so that an edit reaches the checks behind
/// the checksum.
fn resealed_bytes(bytes: &[u8]) -> Option<Vec<u8>> {
    let text = std::str::from_utf8(bytes).ok()?;
    let sum_at = text.find("\"checksum\":\"sha256:")? + 19;
    let payload_at = text.find(PAYLOAD_AT)? + PAYLOAD_AT.len();
    let end = text.trim_end().strip_suffix('}')?.len();
    if sum_at + 64 > payload_at || payload_at > end {
        return None;
    }
    let payload = &text[payload_at..end];
    Some(
        format!(
            "{}{}{}",
            &text[..sum_at],
            payload_sha256(payload),
            &text[sum_at + 64..]
        )
        .into_bytes(),
    )
}

/// One way of damaging a file.
#[derive(Debug, Clone)]
enum Damage {
    /// XOR the byte at (index modulo length) with a non-zero mask.
    Flip(usize, u8),
    /// Replace the byte at (index modulo length).
    Set(usize, u8),
    /// Keep only the first (index modulo length) bytes.
    Truncate(usize),
}

fn damage() -> impl Strategy<Value = Vec<Damage>> {
    let one = prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(i, m)| Damage::Flip(i, m)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Damage::Set(i, b)),
        // Bytes that keep the JSON plausible, so more damage gets past the parser.
        (
            any::<usize>(),
            proptest::sample::select(b"0123456789-+.eE,:[]{}\" nul".to_vec())
        )
            .prop_map(|(i, b)| Damage::Set(i, b)),
        any::<usize>().prop_map(Damage::Truncate),
    ];
    proptest::collection::vec(one, 1..4)
}

fn apply(mut bytes: Vec<u8>, damage: &[Damage]) -> Vec<u8> {
    for d in damage {
        if bytes.is_empty() {
            break;
        }
        let len = bytes.len();
        match *d {
            Damage::Flip(i, m) => bytes[i % len] ^= m,
            Damage::Set(i, b) => bytes[i % len] = b,
            Damage::Truncate(i) => bytes.truncate(i % len),
        }
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Damaged bytes of a small model, as stored and resealed (so the damage reaches the
    /// schema and the model's checks): loading returns, Ok or Err, without panicking.
    #[test]
    fn damaged_model_files_load_or_fail_without_panicking(damage in damage()) {
        let bad = apply(file_text().into_bytes(), &damage);
        let _ = AnyModel::from_json_bytes(&bad);
        if let Some(resealed) = resealed_bytes(&bad) {
            let _ = AnyModel::from_json_bytes(&resealed);
        }
    }

    /// The same on the bundled 1000-point model, loaded with a point limit of 100 so a damaged
    /// file that still parses is refused before the (slow in debug) factorisation.
    #[test]
    fn damaged_bundled_model_loads_or_fails_without_panicking(damage in damage()) {
        let limits = LoadLimits::DEFAULT.with_max_points(100);
        let bad = apply(bundled_model_bytes(), &damage);
        let _ = AnyModel::from_json_bytes_with(&bad, &limits);
        if let Some(resealed) = resealed_bytes(&bad) {
            let _ = AnyModel::from_json_bytes_with(&resealed, &limits);
        }
    }
}

#[test]
fn the_bundled_model_is_within_the_default_limits() {
    // Not loaded here (slow in a debug build; the runtime's tests load it): its point count
    // and size are below the defaults.
    let bytes = bundled_model_bytes();
    assert!((bytes.len() as u64) < MAX_FILE_BYTES);
    let root: Value = serde_json::from_slice(&bytes).unwrap();
    let n = root["payload"]["exact"]["x_train"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(n, 1000);
    assert!(n <= MAX_TRAINING_POINTS);
    assert!(resealed_bytes(&bytes).unwrap() == bytes);
    // It stores its std table (so it loads without an eigendecomposition) and stays small.
    assert_eq!(root["format_version"], json!(3));
    assert!(root["payload"]["exact"]["std_table"].is_object());
    assert!(bytes.len() < 1_000_000, "{} bytes", bytes.len());
}

/// The bundled model loads with its table and agrees with the exact std (release: the
/// debug build's factorization is slow but this is still a few seconds).
#[test]
fn the_bundled_model_loads_with_its_table_and_agrees_with_the_exact_std() {
    let mut model = GprModel::from_json_bytes(&bundled_model_bytes()).unwrap();
    assert!(
        matches!(model.std_method(), exo_gpr::StdMethod::Table { .. }),
        "{:?}",
        model.std_method()
    );
    let tol = 1e-9 * model.kernel().prior_variance().sqrt() * model.parts().output.y_std;
    let (lo, hi) = {
        let b = exo_gpr::ActivationModel::training_box(&model);
        (b.min().to_vec(), b.max().to_vec())
    };
    let mut rng = common::Rng::new(11);
    let mut worst: f64 = 0.0;
    for _ in 0..300 {
        let x = [rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])];
        let (_, s1) = model.predict_mean_std(&x).unwrap();
        let (_, s0) = model.predict_mean_std_exact(&x).unwrap();
        worst = worst.max((s1 - s0).abs());
    }
    assert!(worst <= tol, "{worst} > {tol}");
    // None of those needed the Cholesky path.
    assert_eq!(model.exact_fallbacks(), 0);
}

/// Load times at 1000 and 2000 points (the default cap), for the doc of MAX_TRAINING_POINTS:
/// a measurement, not an assertion (speed is measured, not asserted in a test).
#[test]
#[ignore = "a measurement without assertions: run in release by scripts/gpr_load_time.sh"]
fn load_time_at_the_point_cap() {
    for n in [1000, MAX_TRAINING_POINTS] {
        let text = common::synthetic_model(n, KernelFamily::Rbf).to_json_string();
        let start = std::time::Instant::now();
        let model = GprModel::from_json_bytes(text.as_bytes()).unwrap();
        println!(
            "n = {n}: load {:.2} s ({} bytes, std method {:?})",
            start.elapsed().as_secs_f64(),
            text.len(),
            model.std_method()
        );
    }
    // The bundled model (version 3, with its std table): the best of five loads, and the
    // same model as a version 2 file (the slow path: eigendecomposition at load).
    let bytes = bundled_model_bytes();
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let start = std::time::Instant::now();
        let bundled = GprModel::from_json_bytes(&bytes).unwrap();
        best = best.min(start.elapsed().as_secs_f64());
        std::hint::black_box(bundled);
    }
    println!(
        "bundled (n = 1000, version 3 with std table, {} bytes): load {:.1} ms (best of 5)",
        bytes.len(),
        best * 1e3
    );
    let mut root: Value = serde_json::from_slice(&bytes).unwrap();
    root["format_version"] = json!(2);
    root["payload"]["exact"]
        .as_object_mut()
        .unwrap()
        .remove("std_table");
    let v2 = reseal(root);
    let start = std::time::Instant::now();
    let mut m = GprModel::from_json_bytes(&v2).unwrap();
    println!(
        "bundled as version 2 (no table): load {:.2} s, std method {:?}",
        start.elapsed().as_secs_f64(),
        m.std_method()
    );
    // The part of the version 3 load that builds the mean table (done at every load).
    let start = std::time::Instant::now();
    assert!(m.build_mean_table().unwrap());
    println!(
        "bundled mean table: built in {:.1} ms, {:?}, certified bound {:.2e}",
        start.elapsed().as_secs_f64() * 1e3,
        m.mean_table_layout().unwrap(),
        m.mean_table_bound().unwrap()
    );
}

/// Writes the fuzz seed of a version 3 file with a std table (`fuzz/corpus/gpr_model/`): 40
/// points, within the fuzz target's limits.
#[test]
#[ignore = "writes a file into fuzz/corpus: run by hand when the format changes"]
fn write_the_table_fuzz_seed() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus/gpr_model/table.gpr.json");
    let text = table_model().to_json_string();
    assert!(text.len() < 1 << 20);
    std::fs::write(path, text).unwrap();
}
