//! Forward kinematics and the closed-form IK of the 4-DoF upper-limb exoskeleton (`dh`,
//! `arm_ik`; Sec. 2.2 and eqs 1-7 of Ali & Tokhi), de Leva's male segment lengths. The unit of
//! work of an arm control tick is `fk+ik`: FK of every frame, then the IK of the wrist on the
//! branch nearest the last theta_3. Goal: under 200 ns.
//!
//! Reproduce: `cargo bench -p exo-core --bench arm`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use exo_core::arm_ik::{ArmIk, Theta3Branch};
use nalgebra::{Isometry3, Point3};

fn bench(c: &mut Criterion) {
    let ik = match ArmIk::new(0.2817, 0.2689) {
        Ok(ik) => ik,
        Err(e) => {
            eprintln!("cannot build the arm: {e}");
            std::process::exit(1);
        }
    };
    let chain = *ik.chain();
    let q = [0.3, 0.4, 0.9, 1.2];
    let mut frames = [Isometry3::identity(); 4];
    if chain.forward(&q, &mut frames).is_err() {
        std::process::exit(1);
    }
    let wrist = Point3::from(frames[3].translation.vector);

    let mut group = c.benchmark_group("arm");
    group.bench_function("fk_all_frames", |b| {
        b.iter(|| {
            let _ = chain.forward(black_box(&q), &mut frames);
            black_box(frames[3].translation.x)
        })
    });
    group.bench_function("fk_end_frame", |b| {
        b.iter(|| black_box(chain.end_frame(black_box(&q)).map(|t| t.translation.x)))
    });
    group.bench_function("ik_solve", |b| {
        b.iter(|| black_box(ik.solve(black_box(&wrist), black_box(q[1]), Theta3Branch::Lowered).map(|s| s[0])))
    });
    group.bench_function("ik_solve_nearest", |b| {
        b.iter(|| black_box(ik.solve_nearest(black_box(&wrist), black_box(q[1]), black_box(q[2])).map(|s| s[0])))
    });
    group.bench_function("fk+ik", |b| {
        b.iter(|| {
            let _ = chain.forward(black_box(&q), &mut frames);
            let target = Point3::from(frames[3].translation.vector);
            black_box(ik.solve_nearest(&target, q[1], q[2]).map(|s| s[0]))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
