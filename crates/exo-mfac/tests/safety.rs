//! The safety property of MFAC: for any input whatsoever (NaN and infinities included),
//! F_min <= F_ref <= F_max and |F_ref - F_prev| <= dF_max, with F_prev first clamped into the
//! limits (a non-finite F_prev counts as F_min); the same holds along the whole horizon, and no
//! output is NaN.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use exo_mfac::{AssistanceInput, Mfac, MfacSettings, TaylorOrder};
use proptest::prelude::*;

/// Anything: realistic values most of the time, extreme and non-finite ones often.
fn wild(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        16 => lo..hi,
        1 => any::<f64>(),
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(0.0), Just(-0.0)],
        1 => -1e6..1e6f64,
    ]
}

fn history() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        // smooth realistic histories
        8 => (5.0..160.0f64, -80.0..80.0f64, 16usize..30).prop_map(|(tau, slope, len)| {
            (0..len).map(|k| tau + slope * 0.01 * k as f64).collect()
        }),
        1 => proptest::collection::vec(wild(-50.0, 200.0), 0..30),
    ]
}

#[derive(Debug, Clone)]
struct Case {
    horizon: usize,
    w_r: f64,
    v_m: f64,
    p_max: f64,
    c_f: f64,
    first_order: bool,
    v: f64,
    e: f64,
    tau_hat: f64,
    theta: f64,
    f_prev: f64,
    hist: Vec<f64>,
}

fn case() -> impl Strategy<Value = Case> {
    (
        (3usize..16, 0.0..=1.0f64, 0.05..=1.0f64, 0.01..=1.0f64, 0.02..500.0f64, any::<bool>()),
        (wild(0.0, 1.0), wild(0.0, 1.0), wild(-20.0, 150.0), wild(-0.5, 2.5), wild(-20.0, 250.0)),
        history(),
    )
        .prop_map(|((horizon, w_r, v_m, p_max, c_f, first_order), (v, e, tau_hat, theta, f_prev), hist)| Case {
            horizon,
            w_r,
            v_m,
            p_max,
            c_f,
            first_order,
            v,
            e,
            tau_hat,
            theta,
            f_prev,
            hist,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 768, ..ProptestConfig::default() })]

    #[test]
    fn every_answer_is_within_the_limits(c in case()) {
        let settings = MfacSettings::builder()
            .c_f(c.c_f)
            .m_th(0.1)
            .horizon(c.horizon)
            .w_r(c.w_r)
            .v_m(c.v_m)
            .p_max(c.p_max)
            .taylor_order(if c.first_order { TaylorOrder::First } else { TaylorOrder::Second })
            .history_len(Some(if c.first_order { 4 } else { c.horizon }))
            .build()
            .unwrap();
        let (f_min, f_max, df) = (settings.f_min(), settings.f_max(), settings.df_max());
        let mut m = Mfac::new(settings).unwrap();
        // Two ticks: the second uses the first's horizon as its starting point.
        let mut f_prev = c.f_prev;
        for _ in 0..2 {
            let input = AssistanceInput {
                v: c.v,
                e: c.e,
                tau_hat: c.tau_hat,
                tau_history: &c.hist,
                theta_rad: c.theta,
                f_prev,
            };
            let out = m.solve(&input);
            let used = if f_prev.is_finite() { f_prev.max(f_min).min(f_max) } else { f_min };
            prop_assert_eq!(m.f_prev_used(), used);
            prop_assert!(out.f_ref >= f_min && out.f_ref <= f_max, "{:?}", out);
            prop_assert!((out.f_ref - used).abs() <= df + 1e-9, "{:?} from {}", out, used);
            let mut prev = used;
            for &f in m.forces() {
                prop_assert!(f >= f_min && f <= f_max && (f - prev).abs() <= df + 1e-9, "{:?}", m.forces());
                prev = f;
            }
            prop_assert!(m.p().iter().chain(m.v_pred()).chain(m.torque_pred()).all(|x| x.is_finite()));
            if let Some(j) = out.cost {
                prop_assert!(j.is_finite() && j >= 0.0);
            }
            f_prev = out.f_ref;
        }
    }
}

/// The wide generator must still reach the optimiser often, or the property above would only
/// exercise the fallbacks.
#[test]
fn the_generator_reaches_the_optimiser() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let mut counts = std::collections::BTreeMap::new();
    for _ in 0..400 {
        let c = case().new_tree(&mut runner).unwrap().current();
        let s = MfacSettings::builder().c_f(c.c_f).m_th(0.1).horizon(c.horizon).w_r(c.w_r).v_m(c.v_m).p_max(c.p_max);
        let mut m = Mfac::new(s.build().unwrap()).unwrap();
        let input = AssistanceInput {
            v: c.v,
            e: c.e,
            tau_hat: c.tau_hat,
            tau_history: &c.hist,
            theta_rad: c.theta,
            f_prev: c.f_prev,
        };
        *counts.entry(m.solve(&input).status.as_str()).or_insert(0usize) += 1;
    }
    println!("{counts:?}");
    assert!(counts.get("nominal").copied().unwrap_or(0) >= 80, "{counts:?}");
    assert!(counts.len() >= 6, "{counts:?}");
}
