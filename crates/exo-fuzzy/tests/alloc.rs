//! `Mamdani::evaluate` allocates nothing after construction: a counting global allocator over
//! many evaluations of both paper systems with both defuzzifiers, including clamped inputs, the
//! no-rule-fired fallback and the non-finite error path.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use exo_fuzzy::{
    Defuzzifier, Discretisation, FuzzyError, LinguisticVariable, Mamdani, Rule, RuleBase, Settings, Status, Term, rules,
};

#[global_allocator]
static ALLOCATOR: exo_testkit::CountingAllocator = exo_testkit::CountingAllocator;

#[test]
fn ten_thousand_evaluations_allocate_nothing() {
    let settings = [
        Settings::default(),
        Settings { defuzzifier: Defuzzifier::Centroid(Discretisation::Arange { step: 0.01 }) },
        Settings { defuzzifier: Defuzzifier::ExactCentroid },
    ];
    let mut systems: Vec<Mamdani> =
        settings.iter().flat_map(|s| [rules::motion_with(s).unwrap(), rules::de_weight_with(s).unwrap()]).collect();
    // One rule only: most inputs fire nothing.
    let five = LinguisticVariable::standard_five;
    systems.push(
        Mamdani::new(
            [five("a"), five("b")],
            five("y"),
            RuleBase::from_rules([Rule::and(Term::PB, Term::PB, Term::PB)]),
            &Settings::default(),
        )
        .unwrap(),
    );
    let mut sum = 0.0;
    let mut no_fire = 0;
    let allocations = exo_testkit::allocations_in(|| {
        for k in 0..10_000 {
            let t = k as f64 * 1e-3;
            // Sweeps past the universe's bounds, so clamping is exercised too.
            let inputs = [1.3 * (7.0 * t).sin(), 1.3 * (3.0 * t).cos()];
            for m in systems.iter_mut() {
                let out = m.evaluate(inputs).unwrap();
                sum += out.value;
                no_fire += usize::from(out.status == Status::NoRuleFired);
                // The error path allocates nothing either.
                assert!(matches!(m.evaluate([f64::NAN, 0.0]), Err(FuzzyError::NonFiniteInput { input: 0, .. })));
            }
        }
    });
    assert!(sum.is_finite() && no_fire > 1000);
    assert_eq!(allocations, 0, "evaluate allocated {allocations} times");
}
