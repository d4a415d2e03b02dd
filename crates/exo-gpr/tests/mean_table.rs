//! The certified mean table (`exo_gpr::mean_table`): its mean against the exact sum of eq 18
//! inside its region (within the bound it certifies, which is measured to hold), the exact sum
//! outside it and for models without a table, and what a model file may say about it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use exo_gpr::file::payload_sha256;
use exo_gpr::mean_table::MEAN_TABLE_TOLERANCE;
use exo_gpr::{ActivationModel, GprModel, Kernel, KernelFamily, ModelMeta, Provenance};
use serde_json::{Value, json};

/// The bundled model of the repository (1000 training points, with its std table).
fn bundled() -> GprModel {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/s1-default.gpr.json");
    GprModel::load(path).unwrap()
}

/// A model whose tables are quick to build in a debug build (as in `model_file.rs`).
fn table_model() -> GprModel {
    let (x, y) = common::training_set(40, 7);
    let kernel = Kernel::new(KernelFamily::Rbf, 1.2, vec![60.0, 1.5], 4e-3).unwrap();
    let meta = ModelMeta::default_for(2, Provenance::now("exo-gpr tests"));
    let mut m = GprModel::fit(kernel, 2, x, &y, true, 1e-10, meta).unwrap();
    assert!(m.precompute_std_table().unwrap());
    m
}

/// The largest |table - exact| over `queries` inside the training box widened by `margin`
/// times its width on each side; every query is checked against the bound, and those outside
/// the table's region against the exact sum, bit for bit.
fn worst_error(model: &mut GprModel, queries: usize, margin: f64, seed: u64) -> (f64, usize) {
    let bound = model.mean_table_bound().unwrap();
    let layout = model.mean_table_layout().unwrap().clone();
    let (lo, hi) = {
        let b = ActivationModel::training_box(model);
        (b.min().to_vec(), b.max().to_vec())
    };
    let mut rng = common::Rng::new(seed);
    let (mut worst, mut outside) = (0.0_f64, 0);
    for _ in 0..queries {
        let x: Vec<f64> = (0..2)
            .map(|j| {
                let w = hi[j] - lo[j];
                rng.uniform(lo[j] - margin * w, hi[j] + margin * w)
            })
            .collect();
        let table = model.predict_mean(&x).unwrap();
        let exact = model.predict_mean_exact(&x).unwrap();
        let (with_std, _) = model.predict_mean_std(&x).unwrap();
        let inside = (0..2).all(|j| (layout.region_min[j]..=layout.region_max[j]).contains(&x[j]));
        if inside {
            assert_eq!(with_std, table, "{x:?}: the two mean paths differ");
            let e = (table - exact).abs();
            assert!(e <= bound, "{x:?}: |{table} - {exact}| = {e:e} > {bound:e}");
            worst = worst.max(e);
        } else {
            assert_eq!(table, exact, "{x:?}: outside the table, the exact sum");
            // The kernel row of the std sums in another order: same value to rounding.
            assert!(
                (with_std - exact).abs() < 1e-12,
                "{x:?}: the two mean paths differ"
            );
            outside += 1;
        }
    }
    (worst, outside)
}

#[test]
fn the_bundled_model_gets_a_mean_table_whose_bound_holds() {
    let mut model = bundled();
    let layout = model.mean_table_layout().expect("no mean table").clone();
    let bound = model.mean_table_bound().unwrap();
    assert!(bound <= MEAN_TABLE_TOLERANCE, "{bound:e}");
    assert_eq!(layout.cells, model.std_table().unwrap().0.cells);
    // Inside the box, in the margin around it and outside the table.
    let (inside, _) = worst_error(&mut model, 3000, 0.0, 5);
    // None of the std queries in the box needed the Cholesky path.
    assert_eq!(model.exact_fallbacks(), 0);
    let (around, outside) = worst_error(&mut model, 3000, 0.5, 6);
    assert!(outside > 100, "{outside} queries outside the table");
    println!(
        "bundled mean table: degree {} cells {:?}, bound {bound:.2e}, measured max error \
         {inside:.2e} (box), {around:.2e} (widened), RKHS norm {:.3}",
        layout.degree,
        layout.cells,
        model.mean_rkhs_norm()
    );
    // The bound is certified, not estimated: far above the rounding actually seen.
    assert!(inside.max(around) <= bound);
}

#[test]
fn a_small_model_agrees_inside_and_outside_its_table() {
    let mut model = table_model();
    assert!(model.mean_table_bound().unwrap() <= MEAN_TABLE_TOLERANCE);
    worst_error(&mut model, 2000, 0.0, 1);
    let (_, outside) = worst_error(&mut model, 2000, 1.0, 2);
    assert!(outside > 100);
    // Far away and at huge inputs: the exact sum.
    for x in [[-500.0, 1.0], [30.0, 40.0], [1e4, -1e4], [1e300, 0.5]] {
        assert_eq!(
            model.predict_mean(&x).unwrap(),
            model.predict_mean_exact(&x).unwrap()
        );
    }
    // Bad queries fail as before.
    assert!(model.predict_mean(&[f64::NAN, 1.0]).is_err());
    assert!(model.predict_mean(&[1.0]).is_err());
    // Disabled: every mean is the exact sum, bit for bit.
    model.set_mean_table_enabled(false);
    assert!(model.mean_table_layout().is_none());
    let mut rng = common::Rng::new(4);
    for _ in 0..200 {
        let x = [rng.uniform(-10.0, 90.0), rng.uniform(0.05, 1.9)];
        let (m, _) = model.predict_mean_std(&x).unwrap();
        assert_eq!(m, model.predict_mean_std_exact(&x).unwrap().0);
        assert_eq!(
            model.predict_mean(&x).unwrap(),
            model.predict_mean_exact(&x).unwrap()
        );
        assert!((m - model.predict_mean(&x).unwrap()).abs() < 1e-12);
    }
}

#[test]
fn the_mean_table_is_built_at_load_and_never_read_from_the_file() {
    let model = table_model();
    let text = model.to_json_string();
    assert!(!text.contains("mean_table"));
    let loaded = GprModel::from_json_bytes(text.as_bytes()).unwrap();
    assert_eq!(loaded.mean_table_layout(), model.mean_table_layout());
    assert_eq!(loaded.mean_table_bound(), model.mean_table_bound());
    let mut rng = common::Rng::new(9);
    for _ in 0..200 {
        let x = [rng.uniform(-80.0, 160.0), rng.uniform(-1.5, 3.5)];
        assert_eq!(
            loaded.predict_mean(&x).unwrap(),
            model.predict_mean(&x).unwrap()
        );
    }
    // A file that claims a mean table (oversized or not) is refused by name: the table is the
    // model's own, computed from its weights, never taken from a file.
    let mut root: Value = serde_json::from_str(&text).unwrap();
    root["payload"]["exact"]["mean_table"] = json!({
        "degree": 1_000_000_000u64,
        "cells": [1u64 << 40, 2],
        "coefficients": [0.5],
    });
    let payload = serde_json::to_string(&root["payload"]).unwrap();
    let bytes = format!(
        "{{\"format\":\"exo-gpr-model\",\"format_version\":3,\"checksum\":\"sha256:{}\",\"payload\":{payload}}}",
        payload_sha256(&payload)
    );
    let e = GprModel::from_json_bytes(bytes.as_bytes())
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `mean_table`"), "{e}");
}

#[test]
fn models_without_a_std_table_or_of_rough_kernels_keep_the_exact_mean() {
    // Fitted here: the eigenbasis, no tables until asked.
    let (x, y) = common::training_set(60, 3);
    let meta = ModelMeta::default_for(2, Provenance::now("exo-gpr tests"));
    let kernel = Kernel::new(KernelFamily::Rbf, 1.2, vec![60.0, 1.5], 4e-3).unwrap();
    let mut m = GprModel::fit(kernel, 2, x.clone(), &y, true, 1e-10, meta.clone()).unwrap();
    assert!(m.mean_table_layout().is_none());
    assert!(m.build_mean_table().unwrap());
    assert!(m.mean_table_bound().unwrap() <= MEAN_TABLE_TOLERANCE);
    // Matern: too few derivatives for the bound.
    let kernel = Kernel::new(KernelFamily::Matern52, 1.2, vec![60.0, 1.5], 4e-3).unwrap();
    let mut m = GprModel::fit(kernel, 2, x, &y, true, 1e-10, meta.clone()).unwrap();
    assert!(!m.build_mean_table().unwrap());
    let q = [40.0, 1.0];
    assert_eq!(
        m.predict_mean(&q).unwrap(),
        m.predict_mean_exact(&q).unwrap()
    );
    // One input: no table.
    let x1: Vec<f64> = (0..30).map(|i| i as f64).collect();
    let y1: Vec<f64> = x1.iter().map(|v| (v / 7.0).sin()).collect();
    let kernel = Kernel::new(KernelFamily::Rbf, 1.0, vec![5.0], 1e-3).unwrap();
    let meta1 = ModelMeta::default_for(1, Provenance::now("exo-gpr tests"));
    let mut m = GprModel::fit(kernel, 1, x1, &y1, true, 1e-10, meta1).unwrap();
    assert!(!m.build_mean_table().unwrap());
}
