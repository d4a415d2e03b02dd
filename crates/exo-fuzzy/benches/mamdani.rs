//! One evaluation of a 5x5 two-input Mamdani system: the paper's fuzzy-based motion rule base
//! (Table 6, reconstructed; `exo_fuzzy::rules::motion`), five triangles per variable on [-1, 1],
//! max-min inference, centroid.
//!
//! - `mamdani_5x5/centroid_101`: sampled centroid on np.linspace(-1, 1, 101), the default;
//! - `mamdani_5x5/centroid_201`: the same on 201 points (scikit-fuzzy's usual `np.arange(-1, 1.01, 0.01)` size);
//! - `mamdani_5x5/exact`: the exact centroid.
//!
//! Inputs cycle through the 256 points `benches/skfuzzy_peer.py` uses. Reproduce, with the peer
//! in the same run: `python crates/exo-fuzzy/benches/skfuzzy_peer.py`; this bench alone:
//! `cargo bench -p exo-fuzzy --bench mamdani`. Figures: `benches/README.md`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::hint::black_box;

use criterion::Criterion;
use exo_fuzzy::{Defuzzifier, Discretisation, Settings, rules};

/// The peer's 256 inputs: a lattice walked in a scrambled order.
fn inputs() -> Vec<[f64; 2]> {
    (0..256)
        .map(|i| [-1.0 + 2.0 * ((i * 37) % 256) as f64 / 255.0, -1.0 + 2.0 * ((i * 101) % 256) as f64 / 255.0])
        .collect()
}

fn bench(c: &mut Criterion) {
    let inputs = inputs();
    let mut group = c.benchmark_group("mamdani_5x5");
    for (name, defuzzifier) in [
        ("centroid_101", Defuzzifier::Centroid(Discretisation::Linspace { points: 101 })),
        ("centroid_201", Defuzzifier::Centroid(Discretisation::Linspace { points: 201 })),
        ("exact", Defuzzifier::ExactCentroid),
    ] {
        let mut m = rules::motion_with(&Settings { defuzzifier }).unwrap();
        let mut i = 0;
        group.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) & 255;
                black_box(m.evaluate(black_box(inputs[i])).unwrap().value)
            })
        });
    }
    group.finish();
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    c.final_summary();
}
