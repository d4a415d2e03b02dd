//! The two-input Mamdani engine: fuzzify, fire, aggregate, defuzzify.
//!
//! ```text
//! x0, x1 --(finite? else NonFiniteInput)--> clamp to universe --> degrees mu_A(x0), mu_B(x1)
//!   --> rule strength s_r = min(mu_A, mu_B)  (max for OR rules)
//!   --> activation w_k = max over rules r with consequent k of s_r
//!   --> all w_k = 0 ?  -> centre of the output universe, Status::NoRuleFired
//!   --> centroid of mu(y) = max_k min(w_k, mu_k(y))  (sampled or exact)
//!   --> zero area ?    -> centre, Status::EmptyOutput
//!   --> value clamped to the output universe, Status::Fired
//! ```
//!
//! Aggregating per output set first (`w_k`) is exact, not an approximation: the max over rules
//! of `min(s_r, mu_k)` is `min(max_r s_r, mu_k)` for each k, because min and max commute that
//! way. It is what scikit-fuzzy's control API does too.

use crate::defuzz::{Discretisation, ExactCentroid, GridCentroid};
use crate::error::FuzzyError;
use crate::membership::MembershipFn;
use crate::rulebase::RuleBase;
use crate::variable::LinguisticVariable;

/// How the aggregated output set is turned into a number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Defuzzifier {
    /// Centre of gravity of the output set sampled on a discretised universe, as scikit-fuzzy's
    /// `defuzz(x, mu, 'centroid')` (and, with 101 points, as MATLAB's default).
    Centroid(Discretisation),
    /// Centre of gravity of the exact output set, no discretisation.
    ExactCentroid,
}

/// Settings of a [`Mamdani`] system.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Defuzzification; default: sampled centroid on 101 points (MATLAB's default resolution).
    pub defuzzifier: Defuzzifier,
}

impl Default for Settings {
    fn default() -> Self {
        Self { defuzzifier: Defuzzifier::Centroid(Discretisation::Linspace { points: 101 }) }
    }
}

/// What an evaluation found, beside its value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// At least one rule fired and the output set has area: the value is its centroid.
    Fired,
    /// No rule fired (every activation is zero): the value is the output universe's centre.
    NoRuleFired,
    /// Rules fired but the output set has zero area (on a grid too coarse for a narrow output
    /// set, say): the value is the output universe's centre.
    EmptyOutput,
}

/// One evaluation's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inference {
    /// The crisp output, always inside the output universe.
    pub value: f64,
    /// Whether `value` is a centroid or the fallback centre.
    pub status: Status,
    /// Which inputs lay outside their universe and were clamped to it.
    pub clamped: [bool; 2],
}

#[derive(Debug, Clone)]
enum Centroid {
    Grid(GridCentroid),
    Exact(ExactCentroid),
}

/// Degrees and activations of the last evaluation (buffers sized at construction).
#[derive(Debug, Clone)]
struct Work {
    degrees: [Vec<f64>; 2],
    activation: Vec<f64>,
}

/// A validated two-input, one-output Mamdani system (max-min inference, centroid
/// defuzzification) with every buffer allocated: [`Mamdani::evaluate`] allocates nothing and
/// never panics.
#[derive(Debug, Clone)]
pub struct Mamdani {
    inputs: [LinguisticVariable; 2],
    output: LinguisticVariable,
    rules: RuleBase,
    settings: Settings,
    centroid: Centroid,
    work: Work,
}

impl Mamdani {
    /// Checks that the rule base is non-empty, that every rule's set indices exist (and that a
    /// table's shape is sets(input 0) x sets(input 1)), and the discretisation; samples the
    /// output sets and allocates the buffers.
    pub fn new(
        inputs: [LinguisticVariable; 2],
        output: LinguisticVariable,
        rules: RuleBase,
        settings: &Settings,
    ) -> Result<Self, FuzzyError> {
        if rules.rules().is_empty() {
            return Err(FuzzyError::NoRules);
        }
        let sets = (inputs[0].sets().len(), inputs[1].sets().len());
        if let Some(table) = rules.shape()
            && table != sets
        {
            return Err(FuzzyError::TableShape { table, sets });
        }
        for (r, rule) in rules.rules().iter().enumerate() {
            let out_of_range = |variable: &LinguisticVariable, index: usize| FuzzyError::RuleOutOfRange {
                rule: r,
                variable: variable.name().to_owned(),
                index,
                sets: variable.sets().len(),
            };
            if rule.if0.is_none() && rule.if1.is_none() {
                return Err(FuzzyError::RuleOutOfRange { rule: r, variable: "none".into(), index: 0, sets: 0 });
            }
            for (i, index) in [rule.if0, rule.if1].into_iter().enumerate() {
                if let Some(index) = index
                    && index >= inputs[i].sets().len()
                {
                    return Err(out_of_range(&inputs[i], index));
                }
            }
            if rule.then >= output.sets().len() {
                return Err(out_of_range(&output, rule.then));
            }
        }
        let mfs: Vec<MembershipFn> = output.sets().iter().map(|s| s.mf).collect();
        let centroid = match settings.defuzzifier {
            Defuzzifier::Centroid(d) => Centroid::Grid(GridCentroid::new(d.points(output.universe())?, &mfs)),
            Defuzzifier::ExactCentroid => Centroid::Exact(ExactCentroid::new(output.universe(), &mfs)),
        };
        let work = Work {
            degrees: [vec![0.0; inputs[0].sets().len()], vec![0.0; inputs[1].sets().len()]],
            activation: vec![0.0; output.sets().len()],
        };
        Ok(Self { inputs, output, rules, settings: *settings, centroid, work })
    }

    /// Evaluates the system at `inputs = [x0, x1]`. Finite inputs outside their universe are
    /// clamped to it (reported in [`Inference::clamped`]), as scikit-fuzzy's control API does by
    /// default; NaN or infinite inputs are refused with [`FuzzyError::NonFiniteInput`]. The value
    /// is always inside the output universe; when nothing fires it is the universe's centre.
    pub fn evaluate(&mut self, inputs: [f64; 2]) -> Result<Inference, FuzzyError> {
        let mut clamped = [false; 2];
        for (i, (&x, var)) in inputs.iter().zip(&self.inputs).enumerate() {
            if !x.is_finite() {
                return Err(FuzzyError::NonFiniteInput { input: i, value: x });
            }
            let u = var.universe();
            let xc = u.clamp(x);
            clamped[i] = xc != x;
            for (d, set) in self.work.degrees[i].iter_mut().zip(var.sets()) {
                *d = set.mf.degree(xc);
            }
        }
        let Work { degrees: [d0, d1], activation } = &mut self.work;
        activation.fill(0.0);
        for rule in self.rules.rules() {
            let s = rule.strength(d0, d1);
            let w = &mut activation[rule.then];
            *w = w.max(s);
        }
        let universe = self.output.universe();
        if activation.iter().all(|&w| w <= 0.0) {
            return Ok(Inference { value: universe.centre(), status: Status::NoRuleFired, clamped });
        }
        let centroid = match &mut self.centroid {
            Centroid::Grid(g) => g.centroid(activation),
            Centroid::Exact(e) => e.centroid(activation),
        };
        Ok(match centroid {
            // The clamp only absorbs rounding (and an arange point a hair beyond max).
            Some(v) => Inference { value: universe.clamp(v), status: Status::Fired, clamped },
            None => Inference { value: universe.centre(), status: Status::EmptyOutput, clamped },
        })
    }

    /// The two input variables.
    pub fn inputs(&self) -> &[LinguisticVariable; 2] {
        &self.inputs
    }

    /// The output variable.
    pub fn output(&self) -> &LinguisticVariable {
        &self.output
    }

    /// The rule base.
    pub fn rules(&self) -> &RuleBase {
        &self.rules
    }

    /// The settings it was built with.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The output universe's sample points, if the defuzzifier samples it.
    pub fn grid(&self) -> Option<&[f64]> {
        match &self.centroid {
            Centroid::Grid(g) => Some(g.points()),
            Centroid::Exact(_) => None,
        }
    }

    /// Degrees of input `i`'s sets at the last evaluation (an empty slice for `i > 1`).
    pub fn degrees(&self, i: usize) -> &[f64] {
        self.work.degrees.get(i).map_or(&[], Vec::as_slice)
    }

    /// Activation of each output set at the last evaluation.
    pub fn activation(&self) -> &[f64] {
        &self.work.activation
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::Term::{NB, NS, PB, PS, Z};
    use crate::{FuzzySet, Rule, Universe};

    fn five() -> LinguisticVariable {
        LinguisticVariable::standard_five("v")
    }

    #[test]
    fn single_rule_gives_the_set_centre() {
        let rules = RuleBase::from_rules([Rule::and(Z, Z, PS)]);
        for defuzzifier in [Defuzzifier::Centroid(Discretisation::Linspace { points: 201 }), Defuzzifier::ExactCentroid]
        {
            let mut m = Mamdani::new([five(), five()], five(), rules.clone(), &Settings { defuzzifier }).unwrap();
            let out = m.evaluate([0.1, -0.2]).unwrap();
            assert_eq!(out.status, Status::Fired);
            assert!((out.value - 0.5).abs() < 1e-12, "{out:?}");
            assert_eq!(m.activation(), &[0.0, 0.0, 0.0, 0.6, 0.0]);
            assert_eq!(m.degrees(0)[2], 0.8);
        }
    }

    #[test]
    fn nothing_fires_gives_the_centre_and_a_status() {
        let universe = Universe::new(0.0, 10.0).unwrap();
        let out_var = LinguisticVariable::new(
            "y",
            universe,
            vec![
                FuzzySet::new("lo", MembershipFn::triangle(0.0, 2.0, 4.0)),
                FuzzySet::new("hi", MembershipFn::triangle(6.0, 8.0, 10.0)),
            ],
        )
        .unwrap();
        let mut m = Mamdani::new(
            [five(), five()],
            out_var,
            RuleBase::from_rules([Rule::and(PB, PB, 1usize)]),
            &Settings::default(),
        )
        .unwrap();
        let out = m.evaluate([0.0, 0.0]).unwrap();
        assert_eq!((out.value, out.status), (5.0, Status::NoRuleFired));
        assert_eq!(m.evaluate([1.0, 1.0]).unwrap().status, Status::Fired);
    }

    #[test]
    fn narrow_output_set_between_grid_points_is_an_empty_output() {
        let out_var = LinguisticVariable::new(
            "y",
            Universe::NORMALISED,
            vec![FuzzySet::new("spike", MembershipFn::triangle(0.001, 0.002, 0.003))],
        )
        .unwrap();
        let settings = Settings { defuzzifier: Defuzzifier::Centroid(Discretisation::Linspace { points: 11 }) };
        let mut m =
            Mamdani::new([five(), five()], out_var.clone(), RuleBase::from_rules([Rule::if0(Z, 0usize)]), &settings)
                .unwrap();
        let out = m.evaluate([0.0, 0.0]).unwrap();
        assert_eq!((out.value, out.status), (0.0, Status::EmptyOutput));
        // The exact centroid sees the spike.
        let exact = Settings { defuzzifier: Defuzzifier::ExactCentroid };
        let mut m =
            Mamdani::new([five(), five()], out_var, RuleBase::from_rules([Rule::if0(Z, 0usize)]), &exact).unwrap();
        let out = m.evaluate([0.0, 0.0]).unwrap();
        assert_eq!(out.status, Status::Fired);
        assert!((out.value - 0.002).abs() < 1e-15);
    }

    #[test]
    fn inputs_are_clamped_and_non_finite_refused() {
        let table = [[PB, PB, PS, Z, NS]; 5];
        let mut m = Mamdani::new([five(), five()], five(), RuleBase::from_table(&table), &Settings::default()).unwrap();
        let edge = m.evaluate([1.0, -1.0]).unwrap();
        let beyond = m.evaluate([7.0, -3.5]).unwrap();
        assert_eq!(beyond.value, edge.value);
        assert_eq!((edge.clamped, beyond.clamped), ([false, false], [true, true]));
        assert!(
            matches!(m.evaluate([0.0, f64::NAN]), Err(FuzzyError::NonFiniteInput { input: 1, value }) if value.is_nan())
        );
        assert!(matches!(m.evaluate([f64::INFINITY, 0.0]), Err(FuzzyError::NonFiniteInput { input: 0, .. })));
    }

    #[test]
    fn construction_is_validated() {
        let s = Settings::default();
        assert_eq!(
            Mamdani::new([five(), five()], five(), RuleBase::from_rules([]), &s).err(),
            Some(FuzzyError::NoRules)
        );
        let small = [[Z; 3]; 3];
        assert_eq!(
            Mamdani::new([five(), five()], five(), RuleBase::from_table(&small), &s).err(),
            Some(FuzzyError::TableShape { table: (3, 3), sets: (5, 5) })
        );
        for (rule, variable, index) in [
            (Rule::and(5usize, 0usize, 0usize), "v", 5),
            (Rule::and(0usize, 9usize, 0usize), "v", 9),
            (Rule::if0(NB, 5usize), "v", 5),
        ] {
            let err =
                Mamdani::new([five(), five()], five(), RuleBase::from_rules([Rule::and(Z, Z, Z), rule]), &s).err();
            assert_eq!(err, Some(FuzzyError::RuleOutOfRange { rule: 1, variable: variable.into(), index, sets: 5 }));
        }
        let none = Rule { if0: None, if1: None, connective: Default::default(), then: 0 };
        assert!(matches!(
            Mamdani::new([five(), five()], five(), RuleBase::from_rules([none]), &s),
            Err(FuzzyError::RuleOutOfRange { .. })
        ));
        let coarse = Settings { defuzzifier: Defuzzifier::Centroid(Discretisation::Linspace { points: 1 }) };
        assert!(matches!(
            Mamdani::new([five(), five()], five(), RuleBase::from_rules([Rule::and(Z, Z, Z)]), &coarse),
            Err(FuzzyError::InvalidDiscretisation { field: "points", .. })
        ));
        // Errors display their fields.
        let text = FuzzyError::RuleOutOfRange { rule: 3, variable: "e".into(), index: 7, sets: 5 }.to_string();
        assert_eq!(text, "rule 3 refers to set 7 of `e`, which has 5 sets");
    }
}
