//! exo-fuzzy against scikit-fuzzy 0.5.0 (`fixtures/gen_skfuzzy.py`): the paper's two rule bases,
//! five random 5x5 tables on 7 to 1001 output points, `np.arange` universes, and uneven sets
//! with a sparse rule list (AND, OR, one-input rules) that leaves regions where nothing fires.
//! Every case must agree to 1e-9; where scikit-fuzzy finds nothing fired, exo must report it
//! and return the universe's centre.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use exo_fuzzy::{
    Connective, Defuzzifier, Discretisation, FuzzySet, LinguisticVariable, Mamdani, MembershipFn, Rule, RuleBase,
    Settings, Status, Universe, rules,
};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    scikit_fuzzy: String,
    systems: Vec<System>,
}

#[derive(Deserialize)]
struct System {
    name: String,
    inputs: [Vec<(String, Vec<f64>)>; 2],
    output: Vec<(String, Vec<f64>)>,
    output_universe: (f64, f64),
    discretisation: Disc,
    table: Option<Vec<Vec<usize>>>,
    rules: Option<Vec<JsonRule>>,
    cases: Vec<(f64, f64, Option<f64>)>,
}

#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum Disc {
    Linspace(usize),
    Arange(f64),
}

#[derive(Deserialize)]
struct JsonRule {
    if0: Option<usize>,
    if1: Option<usize>,
    op: String,
    then: usize,
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/skfuzzy_mamdani.json"))
        .expect("fixture");
    serde_json::from_str(&text).expect("fixture parses")
}

fn variable(name: &str, universe: Universe, sets: &[(String, Vec<f64>)]) -> LinguisticVariable {
    let sets = sets
        .iter()
        .enumerate()
        .map(|(i, (kind, p))| {
            let mf = match (kind.as_str(), p.as_slice()) {
                ("tri", &[a, b, c]) => MembershipFn::triangle(a, b, c),
                ("trap", &[a, b, c, d]) => MembershipFn::trapezoid(a, b, c, d),
                other => panic!("unknown set {other:?}"),
            };
            FuzzySet::new(format!("s{i}"), mf)
        })
        .collect();
    LinguisticVariable::new(name, universe, sets).unwrap()
}

fn build(s: &System) -> Mamdani {
    let inputs =
        [variable("x0", Universe::NORMALISED, &s.inputs[0]), variable("x1", Universe::NORMALISED, &s.inputs[1])];
    let output = variable("y", Universe::new(s.output_universe.0, s.output_universe.1).unwrap(), &s.output);
    let rules = match (&s.table, &s.rules) {
        (Some(t), None) => {
            let table: [[usize; 5]; 5] = std::array::from_fn(|i| std::array::from_fn(|j| t[i][j]));
            RuleBase::from_table(&table)
        }
        (None, Some(list)) => RuleBase::from_rules(list.iter().map(|r| Rule {
            if0: r.if0,
            if1: r.if1,
            connective: if r.op == "or" { Connective::Or } else { Connective::And },
            then: r.then,
        })),
        _ => panic!("{}: a table or a rule list", s.name),
    };
    let disc = match s.discretisation {
        Disc::Linspace(points) => Discretisation::Linspace { points },
        Disc::Arange(step) => Discretisation::Arange { step },
    };
    Mamdani::new(inputs, output, rules, &Settings { defuzzifier: Defuzzifier::Centroid(disc) }).unwrap()
}

#[test]
fn every_fixture_case_matches_scikit_fuzzy_to_1e_9() {
    let fixture = fixture();
    assert_eq!(fixture.scikit_fuzzy, "0.5.0");
    assert_eq!(fixture.systems.len(), 9);
    let (mut checked, mut empty, mut worst) = (0, 0, 0.0f64);
    for s in &fixture.systems {
        let mut m = build(s);
        let centre = m.output().universe().centre();
        for &(x0, x1, expected) in &s.cases {
            let out = m.evaluate([x0, x1]).unwrap();
            assert_eq!(out.clamped, [x0.abs() > 1.0, x1.abs() > 1.0]);
            match expected {
                Some(y) => {
                    assert_eq!(out.status, Status::Fired, "{} at ({x0}, {x1})", s.name);
                    let err = (out.value - y).abs();
                    assert!(err <= 1e-9, "{} at ({x0}, {x1}): exo {} scikit-fuzzy {y}", s.name, out.value);
                    worst = worst.max(err);
                }
                None => {
                    assert_eq!((out.status, out.value), (Status::NoRuleFired, centre), "{} at ({x0}, {x1})", s.name);
                    empty += 1;
                }
            }
            checked += 1;
        }
    }
    assert!(checked > 1000 && empty > 0);
    println!("{checked} cases, {empty} with nothing fired, max |exo - scikit-fuzzy| = {worst:e}");
}

/// The fixture's first two systems are the crate's own `rules::motion()` and `rules::de_weight`.
#[test]
fn paper_systems_are_the_fixtures() {
    let fixture = fixture();
    let motion = &fixture.systems[0];
    let de_weight = &fixture.systems[1];
    assert_eq!((motion.name.as_str(), de_weight.name.as_str()), ("motion_table6", "de_weight_table7"));
    let mut ours = [
        rules::motion().unwrap(),
        rules::de_weight_with(&Settings {
            defuzzifier: Defuzzifier::Centroid(Discretisation::Linspace { points: 201 }),
        })
        .unwrap(),
    ];
    for (m, s) in ours.iter_mut().zip([motion, de_weight]) {
        let table = s.table.as_ref().unwrap();
        for (i, row) in table.iter().enumerate() {
            for (j, &k) in row.iter().enumerate() {
                assert_eq!(exo_fuzzy::rules::MOTION[i][j].index(), k);
            }
        }
        for &(x0, x1, y) in &s.cases {
            assert!((m.evaluate([x0, x1]).unwrap().value - y.unwrap()).abs() <= 1e-9);
        }
    }
}

/// The exact centroid is what the sampled one converges to: on the paper's motion table it
/// stays within the discretisation error of scikit-fuzzy's 101- and 201-point results, and that
/// error falls as h^2 (ratio about 4 from 101 to 201 points).
#[test]
fn exact_centroid_is_close_to_the_sampled_oracle() {
    let fixture = fixture();
    let mut exact = rules::motion_with(&Settings { defuzzifier: Defuzzifier::ExactCentroid }).unwrap();
    let mut worst = [0.0f64; 2];
    for (w, s) in worst.iter_mut().zip(&fixture.systems[..2]) {
        for &(x0, x1, y) in &s.cases {
            *w = w.max((exact.evaluate([x0, x1]).unwrap().value - y.unwrap()).abs());
        }
    }
    println!("max |exact - scikit-fuzzy|: {:e} (101 points), {:e} (201 points)", worst[0], worst[1]);
    assert!(worst[0] < 4e-4 && worst[1] < 1e-4, "{worst:?}");
    let ratio = worst[0] / worst[1];
    assert!((3.0..5.0).contains(&ratio), "{ratio}");
}
