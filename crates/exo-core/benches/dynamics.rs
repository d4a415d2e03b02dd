//! Rigid-body dynamics on the 5-DoF template leg (`tests/fixtures/lower_limb.urdf`, thigh as
//! fixed base): mass matrix (CRBA), inverse dynamics (RNEA), bias forces, forward dynamics
//! (ABA, and CRBA + sparse Cholesky). The peer is `dynamics_pinocchio.py` beside this file, on
//! the same model and inputs; it reads this bench's criterion estimates and prints the ratios.
//!
//! Reproduce:
//!
//! ```sh
//! cargo bench -p exo-core --bench dynamics
//! .venv/bin/python crates/exo-core/benches/dynamics_pinocchio.py --criterion target/criterion
//! ```

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use exo_core::dynamics::DynamicsData;
use exo_core::model::LegModel;
use nalgebra::Vector3;

/// The inputs, also in `dynamics_pinocchio.py`.
const Q: [f64; 5] = [0.9, -0.05, 0.2, 0.03, 0.1];
const V: [f64; 5] = [1.2, -0.4, 2.0, 0.3, -1.5];
const A: [f64; 5] = [3.0, -1.0, 5.0, 0.5, -2.0];
const TAU: [f64; 5] = [10.0, -2.0, 3.0, 0.2, 0.5];
const GRAVITY: [f64; 3] = [0.4, -0.2, -9.79];

fn template() -> LegModel {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/lower_limb.urdf");
    match LegModel::from_urdf_file(path) {
        Ok(model) => model,
        Err(e) => {
            eprintln!("cannot load the template leg: {e}");
            std::process::exit(1);
        }
    }
}

fn bench(c: &mut Criterion) {
    let model = template();
    let mut data = DynamicsData::new(&model);
    let g = Vector3::from(GRAVITY);
    let (mut tau, mut acc) = ([0.0; 5], [0.0; 5]);

    // The outputs, so that a reader can check that the peer computed the same thing.
    let m00 = model.mass_matrix(&mut data, &Q).map(|m| m[(0, 0)]);
    let rnea = model.inverse_dynamics(&mut data, &Q, &V, &A, &g, &mut tau);
    let aba = model.forward_dynamics(&mut data, &Q, &V, &TAU, &g, &mut acc);
    match (m00, rnea, aba) {
        (Ok(m00), Ok(()), Ok(())) => {
            eprintln!("exo: M[0,0] = {m00:.12}\n     rnea = {tau:.12?}\n     aba  = {acc:.12?}")
        }
        (m, r, a) => {
            eprintln!("dynamics failed on the bench inputs: {m:?} {r:?} {a:?}");
            std::process::exit(1);
        }
    }

    let mut group = c.benchmark_group("dynamics");
    group.bench_function("crba", |b| {
        b.iter(|| black_box(model.mass_matrix(&mut data, black_box(&Q)).map(|m| m[(4, 4)])))
    });
    group.bench_function("rnea", |b| {
        b.iter(|| {
            let r =
                model.inverse_dynamics(&mut data, black_box(&Q), black_box(&V), black_box(&A), black_box(&g), &mut tau);
            black_box((r, tau[0]))
        })
    });
    group.bench_function("bias_forces", |b| {
        b.iter(|| {
            let r = model.bias_forces(&mut data, black_box(&Q), black_box(&V), black_box(&g), &mut tau);
            black_box((r, tau[0]))
        })
    });
    group.bench_function("aba", |b| {
        b.iter(|| {
            let r = model.forward_dynamics(
                &mut data,
                black_box(&Q),
                black_box(&V),
                black_box(&TAU),
                black_box(&g),
                &mut acc,
            );
            black_box((r, acc[0]))
        })
    });
    group.bench_function("crba+cholesky", |b| {
        b.iter(|| {
            let r = model.forward_dynamics_cholesky(
                &mut data,
                black_box(&Q),
                black_box(&V),
                black_box(&TAU),
                black_box(&g),
                &mut acc,
            );
            black_box((r, acc[0]))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
