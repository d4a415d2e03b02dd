//! The co-contraction command laws of the stiffness study: the running window against a plain
//! mean on random signals, the scale's bounds for any input (NaN, infinities, negative, huge),
//! and no allocation after construction; the same of the whole online chain from two raw EMG
//! channels ([`EmgCommandChain`]).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use exo_core::cocontraction::{
    CoContraction, CommandStrategy, EmgCommandChain, MAX_RAW_EMG, PAPER_RATE_HZ, PAPER_THRESHOLD,
    RunningMean, SampleStatus, StiffnessLaw,
};
use proptest::prelude::*;

#[global_allocator]
static ALLOCATOR: exo_testkit::CountingAllocator = exo_testkit::CountingAllocator;

proptest! {
    #[test]
    fn the_running_mean_is_the_mean_of_the_last_window_samples(
        window in 1_usize..300,
        xs in proptest::collection::vec(-2.0_f64..2.0, 1..1500),
    ) {
        let mut m = RunningMean::new(window).unwrap();
        for (k, &x) in xs.iter().enumerate() {
            let got = m.push(x);
            let from = (k + 1).saturating_sub(window);
            let tail = &xs[from..=k];
            let want = tail.iter().sum::<f64>() / tail.len() as f64;
            prop_assert!((got - want).abs() < 1e-9, "{k}: {got} vs {want}");
            prop_assert_eq!(m.len(), tail.len());
        }
    }

    #[test]
    fn every_law_stays_in_0_1_for_any_input(
        xs in proptest::collection::vec(prop_oneof![
            any::<f64>(),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(-1e308),
            Just(1e308),
            -1.0_f64..2.0,
        ], 1..400),
    ) {
        for law in [
            StiffnessLaw::Control,
            StiffnessLaw::Baseline,
            StiffnessLaw::Proportional,
            StiffnessLaw::Integral { window_s: 1.0 },
            StiffnessLaw::Integral { window_s: 2.0 },
        ] {
            let mut s = CommandStrategy::new(law, PAPER_THRESHOLD, PAPER_RATE_HZ).unwrap();
            for &x in &xs {
                let c = s.step(x);
                prop_assert!((0.0..=1.0).contains(&c.scale), "{law:?} {x}: {c:?}");
                prop_assert_eq!(c.status == SampleStatus::Rejected, !x.is_finite());
                if x.is_finite() && x.abs() > 4096.0 {
                    prop_assert_eq!(c.status, SampleStatus::Clamped);
                }
            }
        }
    }
}

proptest! {
    #[test]
    fn the_chain_commands_in_0_1_from_any_raw_samples(
        raw in proptest::collection::vec((prop_oneof![
            any::<f64>(),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(1e300),
            -500.0_f64..500.0,
        ], -500.0_f64..500.0), 1..3000),
    ) {
        let pair = CoContraction::new(3.0, 80.0, 4.0, 90.0).unwrap();
        let mut chain =
            EmgCommandChain::new(1000.0, pair, StiffnessLaw::Integral { window_s: 1.0 }, PAPER_THRESHOLD).unwrap();
        let mut finite = 0_usize;
        for &(f, e) in &raw {
            let out = chain.step(f, e);
            if f.abs() <= MAX_RAW_EMG && e.abs() <= MAX_RAW_EMG {
                finite += 1;
                // Every tenth accepted sample pair gives a command.
                prop_assert_eq!(out.is_some(), finite.is_multiple_of(10));
            } else {
                prop_assert_eq!(out.map(|c| c.status), Some(SampleStatus::Rejected));
            }
            if let Some(c) = out {
                prop_assert!((0.0..=1.0).contains(&c.scale), "{c:?}");
            }
        }
    }
}

#[test]
fn the_laws_allocate_nothing_after_construction() {
    let mut laws: Vec<CommandStrategy> = [
        StiffnessLaw::Proportional,
        StiffnessLaw::Integral { window_s: 1.0 },
        StiffnessLaw::Integral { window_s: 2.0 },
    ]
    .into_iter()
    .map(|l| CommandStrategy::new(l, PAPER_THRESHOLD, PAPER_RATE_HZ).unwrap())
    .collect();
    let mut sum = 0.0;
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..100_000 {
            let c = 0.2 + 0.15 * (k as f64 * 0.063).sin();
            for l in &mut laws {
                sum += l.step(if k % 997 == 0 { f64::NAN } else { c }).scale;
            }
        }
    });
    assert_eq!(allocations, 0);
    assert!(sum > 0.0);
    let pair = CoContraction::new(3.0, 80.0, 4.0, 90.0).unwrap();
    let mut chain = EmgCommandChain::new(
        1000.0,
        pair,
        StiffnessLaw::Integral { window_s: 2.0 },
        PAPER_THRESHOLD,
    )
    .unwrap();
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..100_000 {
            let x = 40.0 * (k as f64 * 1.7).sin();
            if let Some(c) = chain.step(x, if k % 777 == 0 { f64::NAN } else { -x }) {
                sum += c.scale;
            }
        }
    });
    assert_eq!(allocations, 0, "the chain allocates nothing per sample");
}
