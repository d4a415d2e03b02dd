//! One step of the stiffness study's command laws (`cocontraction`; Borzelli et al., Sec. 2.3):
//! the co-contraction of two envelope samples, then the Proportional law or the Integral law
//! with its 2 s window (200 samples at 100 Hz). Goal: a law step with the 2 s window under 50 ns.
//! And the whole online chain per 1 kHz sample for two channels ([`EmgCommandChain`]: the study's
//! band and 5 Hz envelope on each raw channel, every tenth sample the co-contraction and the
//! Integral 2 s law). Goal: under 200 ns.
//!
//! Reproduce: `cargo bench -p exo-core --bench cocontraction`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use exo_core::cocontraction::{
    CoContraction, CommandStrategy, EmgCommandChain, PAPER_RATE_HZ, PAPER_THRESHOLD, StiffnessLaw,
};

fn bench(c: &mut Criterion) {
    let (Ok(pair), Ok(mut integral), Ok(mut proportional)) = (
        CoContraction::new(2.0, 40.0, 3.0, 55.0),
        CommandStrategy::new(
            StiffnessLaw::Integral { window_s: 2.0 },
            PAPER_THRESHOLD,
            PAPER_RATE_HZ,
        ),
        CommandStrategy::new(StiffnessLaw::Proportional, PAPER_THRESHOLD, PAPER_RATE_HZ),
    ) else {
        eprintln!("cannot build the laws");
        std::process::exit(1);
    };
    // Envelopes cycling through 256 values, so the branch predictor sees a signal, not a constant.
    let envelopes: Vec<(f64, f64)> = (0..256)
        .map(|k| {
            (
                8.0 + 6.0 * (k as f64 * 0.11).sin(),
                10.0 + 7.0 * (k as f64 * 0.07).cos(),
            )
        })
        .collect();
    let mut group = c.benchmark_group("cocontraction");
    let mut k = 0;
    group.bench_function("integral_2s_step", |b| {
        b.iter(|| {
            let (f, e) = envelopes[k & 255];
            k += 1;
            black_box(integral.step(pair.of(black_box(f), black_box(e))))
        })
    });
    group.bench_function("proportional_step", |b| {
        b.iter(|| {
            let (f, e) = envelopes[k & 255];
            k += 1;
            black_box(proportional.step(pair.of(black_box(f), black_box(e))))
        })
    });
    let Ok(mut chain) = EmgCommandChain::new(
        1000.0,
        pair,
        StiffnessLaw::Integral { window_s: 2.0 },
        PAPER_THRESHOLD,
    ) else {
        eprintln!("cannot build the chain");
        std::process::exit(1);
    };
    // Raw EMG-like samples (a pseudo-random carrier), 4096 of them, cycled.
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let raw: Vec<(f64, f64)> = (0..4096)
        .map(|_| {
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            (40.0 * next(), 55.0 * next())
        })
        .collect();
    group.bench_function("emg_chain_two_channels_per_sample", |b| {
        b.iter(|| {
            let (f, e) = raw[k & 4095];
            k += 1;
            black_box(chain.step(black_box(f), black_box(e)))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
