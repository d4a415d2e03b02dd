//! Property tests: over random 5x5 tables, random general rule lists, random discretisations
//! and both defuzzifiers, and over finite inputs of any magnitude and non-finite ones, the
//! engine never panics, refuses exactly the non-finite inputs, and every value it returns lies
//! inside the output universe.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use exo_fuzzy::{
    Connective, Defuzzifier, Discretisation, FuzzyError, FuzzySet, LinguisticVariable, Mamdani, MembershipFn, Rule,
    RuleBase, Settings, Status, Universe,
};
use proptest::prelude::*;

fn any_input() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1.5f64..1.5,
        1 => any::<f64>(),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => prop_oneof![Just(-1.0), Just(1.0), Just(0.0), Just(f64::MAX), Just(-f64::MIN_POSITIVE)],
    ]
}

fn defuzzifier() -> impl Strategy<Value = Defuzzifier> {
    prop_oneof![
        (2usize..400).prop_map(|points| Defuzzifier::Centroid(Discretisation::Linspace { points })),
        // A fraction of the output's width, scaled in `system`.
        (0.001f64..0.5).prop_map(|f| Defuzzifier::Centroid(Discretisation::Arange { step: f })),
        Just(Defuzzifier::ExactCentroid),
    ]
}

/// An output variable on a random universe with 1 to 6 random sets (sorted by peak).
fn output_variable() -> impl Strategy<Value = LinguisticVariable> {
    (
        -100.0f64..100.0,
        0.01f64..50.0,
        prop::collection::vec((0.0f64..1.0, 0.001f64..0.6, 0.001f64..0.6, any::<bool>()), 1..6),
    )
        .prop_map(|(min, width, raw)| {
            let mut peaks: Vec<f64> = raw.iter().map(|r| r.0).collect();
            peaks.sort_by(f64::total_cmp);
            peaks.dedup();
            let sets = peaks
                .iter()
                .zip(&raw)
                .enumerate()
                .map(|(i, (&p, &(_, l, r, trap)))| {
                    let at = |u: f64| min + width * u;
                    let mf = if trap {
                        MembershipFn::trapezoid(at(p - l), at(p), at(p + 0.5 * r), at(p + r))
                    } else {
                        MembershipFn::triangle(at(p - l), at(p), at(p + r))
                    };
                    FuzzySet::new(format!("o{i}"), mf)
                })
                .collect();
            LinguisticVariable::new("y", Universe::new(min, min + width).unwrap(), sets).unwrap()
        })
}

fn rule_list(n_out: usize) -> impl Strategy<Value = RuleBase> {
    prop::collection::vec((prop::option::of(0usize..5), prop::option::of(0usize..5), any::<bool>(), 0..n_out), 1..30)
        .prop_map(|raw| {
            RuleBase::from_rules(raw.into_iter().map(|(a, b, or, then)| Rule {
                if0: a.or(if b.is_none() { Some(0) } else { None }),
                if1: b,
                connective: if or { Connective::Or } else { Connective::And },
                then,
            }))
        })
}

fn system() -> impl Strategy<Value = Mamdani> {
    (output_variable(), defuzzifier(), any::<bool>())
        .prop_flat_map(|(out, d, table)| {
            let n = out.sets().len();
            let rules = if table {
                prop::array::uniform5(prop::array::uniform5(0..n)).prop_map(|t| RuleBase::from_table(&t)).boxed()
            } else {
                rule_list(n).boxed()
            };
            (Just(out), Just(d), rules)
        })
        .prop_map(|(out, defuzzifier, rules)| {
            // An arange step is drawn as a fraction (at most a half) of the output's width, so the
            // discretisation has at least two points on any universe: an absolute step wider than
            // a narrow universe is a refused setting, not an engine property.
            let width = out.universe().max() - out.universe().min();
            let defuzzifier = match defuzzifier {
                Defuzzifier::Centroid(Discretisation::Arange { step }) => {
                    Defuzzifier::Centroid(Discretisation::Arange { step: step * width })
                }
                d => d,
            };
            let five = LinguisticVariable::standard_five;
            Mamdani::new([five("x0"), five("x1")], out, rules, &Settings { defuzzifier }).unwrap()
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn output_is_always_inside_the_universe(mut m in system(), inputs in prop::collection::vec((any_input(), any_input()), 1..20)) {
        let u = m.output().universe();
        for (x0, x1) in inputs {
            match m.evaluate([x0, x1]) {
                Ok(out) => {
                    prop_assert!(x0.is_finite() && x1.is_finite());
                    prop_assert!(u.contains(out.value), "{} outside [{}, {}]", out.value, u.min(), u.max());
                    if out.status != Status::Fired {
                        prop_assert_eq!(out.value, u.centre());
                    }
                    prop_assert_eq!(out.clamped, [x0.abs() > 1.0, x1.abs() > 1.0]);
                }
                Err(FuzzyError::NonFiniteInput { input, value }) => {
                    let bad = if x0.is_finite() { (1, x1) } else { (0, x0) };
                    prop_assert_eq!(input, bad.0);
                    prop_assert!(value.to_bits() == bad.1.to_bits());
                }
                Err(other) => prop_assert!(false, "unexpected error {other}"),
            }
        }
    }

    /// The exact and a fine sampled centroid agree: two independent computations of one integral.
    #[test]
    fn exact_and_fine_sampled_centroids_agree(out in output_variable(), table in prop::array::uniform5(prop::array::uniform5(0usize..6)), x0 in -1.0f64..1.0, x1 in -1.0f64..1.0) {
        let n = out.sets().len();
        let table = table.map(|row| row.map(|k| k % n));
        let five = LinguisticVariable::standard_five;
        let build = |defuzzifier| Mamdani::new([five("x0"), five("x1")], out.clone(), RuleBase::from_table(&table), &Settings { defuzzifier }).unwrap();
        let mut exact = build(Defuzzifier::ExactCentroid);
        let mut fine = build(Defuzzifier::Centroid(Discretisation::Linspace { points: 20_001 }));
        let (e, f) = (exact.evaluate([x0, x1]).unwrap(), fine.evaluate([x0, x1]).unwrap());
        let width = out.universe().max() - out.universe().min();
        if e.status == Status::Fired && f.status == Status::Fired {
            prop_assert!((e.value - f.value).abs() <= 1e-4 * width, "exact {} sampled {}", e.value, f.value);
        }
    }
}
