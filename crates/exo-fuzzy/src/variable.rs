//! Linguistic variables: a bounded universe and its fuzzy sets, and the paper's five standard
//! terms NB, NS, Z, PS, PB on [-1, 1].

use crate::error::FuzzyError;
use crate::membership::MembershipFn;

/// A closed interval `[min, max]` of finite reals with `min < max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Universe {
    min: f64,
    max: f64,
}

impl Universe {
    /// `[min, max]`; refused unless both are finite, `min < max` and `max - min` is finite.
    pub fn new(min: f64, max: f64) -> Result<Self, FuzzyError> {
        if min.is_finite() && max.is_finite() && min < max && (max - min).is_finite() {
            Ok(Self { min, max })
        } else {
            Err(FuzzyError::InvalidUniverse { min, max })
        }
    }

    /// The normalised universe [-1, 1] of the paper's controllers.
    pub const NORMALISED: Self = Self { min: -1.0, max: 1.0 };

    /// Lower bound.
    pub fn min(&self) -> f64 {
        self.min
    }

    /// Upper bound.
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The midpoint: the engine's output when no rule fires.
    pub fn centre(&self) -> f64 {
        0.5 * self.min + 0.5 * self.max
    }

    /// `x` clamped to the universe (`x` must not be NaN).
    pub fn clamp(&self, x: f64) -> f64 {
        x.clamp(self.min, self.max)
    }

    /// Whether `x` lies in the universe.
    pub fn contains(&self, x: f64) -> bool {
        self.min <= x && x <= self.max
    }
}

/// A named fuzzy set.
#[derive(Debug, Clone, PartialEq)]
pub struct FuzzySet {
    /// Its linguistic label, e.g. `"PS"`.
    pub name: String,
    /// Its membership function.
    pub mf: MembershipFn,
}

impl FuzzySet {
    /// A set called `name` with membership function `mf`.
    pub fn new(name: impl Into<String>, mf: MembershipFn) -> Self {
        Self { name: name.into(), mf }
    }
}

/// A validated linguistic variable: a universe and its fuzzy sets, sorted by core.
#[derive(Debug, Clone, PartialEq)]
pub struct LinguisticVariable {
    name: String,
    universe: Universe,
    sets: Vec<FuzzySet>,
}

impl LinguisticVariable {
    /// Checks every set (finite, ordered, positive-width parameters; support meeting the
    /// universe) and that the sets are uniquely named and in strictly increasing order of where
    /// their core starts, so that set index order is term order.
    pub fn new(name: impl Into<String>, universe: Universe, sets: Vec<FuzzySet>) -> Result<Self, FuzzyError> {
        let name = name.into();
        if sets.is_empty() {
            return Err(FuzzyError::NoSets { variable: name });
        }
        for (i, set) in sets.iter().enumerate() {
            if let Err(reason) = set.mf.check() {
                return Err(FuzzyError::InvalidMembership {
                    variable: name,
                    set: set.name.clone(),
                    params: set.mf.params(),
                    reason,
                });
            }
            let (lo, hi) = set.mf.support();
            // A shoulder's degree is 1 at its peak even if the peak is the universe's bound.
            let reaches = (lo < universe.max && hi > universe.min) || universe.contains(set.mf.core_start());
            if !reaches {
                return Err(FuzzyError::SetOutsideUniverse { variable: name, set: set.name.clone() });
            }
            let out_of_order = i > 0 && sets[i - 1].mf.core_start() >= set.mf.core_start();
            if out_of_order || sets[..i].iter().any(|s| s.name == set.name) {
                return Err(FuzzyError::UnsortedSets { variable: name, set: set.name.clone() });
            }
        }
        Ok(Self { name, universe, sets })
    }

    /// The paper's five triangles NB, NS, Z, PS, PB on [-1, 1] with 50 % overlap: peaks at -1,
    /// -0.5, 0, 0.5, 1, each foot at the neighbouring peak, NB and PB shoulders at the bounds
    /// (`trimf(x, [-1, -1, -0.5])` ... `trimf(x, [0.5, 1, 1])`). The degrees sum to 1 everywhere
    /// on the universe.
    pub fn standard_five(name: impl Into<String>) -> Self {
        let sets = Term::ALL
            .iter()
            .map(|t| {
                let b = t.peak();
                FuzzySet::new(t.name(), MembershipFn::triangle((b - 0.5).max(-1.0), b, (b + 0.5).min(1.0)))
            })
            .collect();
        Self { name: name.into(), universe: Universe::NORMALISED, sets }
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its universe.
    pub fn universe(&self) -> Universe {
        self.universe
    }

    /// Its sets, in term order.
    pub fn sets(&self) -> &[FuzzySet] {
        &self.sets
    }

    /// The index of the set called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.sets.iter().position(|s| s.name == name)
    }
}

/// The five linguistic terms of the paper, in order. `Term as usize` is the set index in
/// [`LinguisticVariable::standard_five`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Term {
    /// Negative big.
    NB,
    /// Negative small.
    NS,
    /// Zero.
    Z,
    /// Positive small.
    PS,
    /// Positive big.
    PB,
}

impl Term {
    /// All five, in order.
    pub const ALL: [Term; 5] = [Term::NB, Term::NS, Term::Z, Term::PS, Term::PB];

    /// The set index (NB = 0 ... PB = 4).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The term with index `i`, if `i < 5`.
    pub const fn from_index(i: usize) -> Option<Self> {
        match i {
            0 => Some(Term::NB),
            1 => Some(Term::NS),
            2 => Some(Term::Z),
            3 => Some(Term::PS),
            4 => Some(Term::PB),
            _ => None,
        }
    }

    /// The mirror term about Z (NB <-> PB, NS <-> PS, Z -> Z).
    pub const fn negate(self) -> Self {
        match self {
            Term::NB => Term::PB,
            Term::NS => Term::PS,
            Term::Z => Term::Z,
            Term::PS => Term::NS,
            Term::PB => Term::NB,
        }
    }

    /// Its label.
    pub const fn name(self) -> &'static str {
        match self {
            Term::NB => "NB",
            Term::NS => "NS",
            Term::Z => "Z",
            Term::PS => "PS",
            Term::PB => "PB",
        }
    }

    /// Where its standard triangle peaks on [-1, 1].
    pub const fn peak(self) -> f64 {
        match self {
            Term::NB => -1.0,
            Term::NS => -0.5,
            Term::Z => 0.0,
            Term::PS => 0.5,
            Term::PB => 1.0,
        }
    }
}

impl From<Term> for usize {
    fn from(t: Term) -> usize {
        t.index()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn universe_validation() {
        assert!(Universe::new(-1.0, 1.0).is_ok());
        for (a, b) in [(1.0, 1.0), (1.0, -1.0), (f64::NAN, 1.0), (0.0, f64::INFINITY), (-f64::MAX, f64::MAX)] {
            assert!(matches!(Universe::new(a, b), Err(FuzzyError::InvalidUniverse { .. })), "[{a}, {b}]");
        }
        let u = Universe::NORMALISED;
        assert_eq!((u.centre(), u.clamp(3.0), u.clamp(-3.0), u.clamp(0.25)), (0.0, 1.0, -1.0, 0.25));
    }

    #[test]
    fn standard_five_is_a_partition_of_unity() {
        let v = LinguisticVariable::standard_five("e");
        assert_eq!(v.sets().len(), 5);
        for i in 0..=400 {
            let x = -1.0 + i as f64 * 0.005;
            let sum: f64 = v.sets().iter().map(|s| s.mf.degree(x)).sum();
            assert!((sum - 1.0).abs() < 1e-12, "x = {x}: sum {sum}");
        }
        assert_eq!(v.index_of("PS"), Some(3));
        // It passes its own validation.
        assert!(LinguisticVariable::new("e", v.universe(), v.sets().to_vec()).is_ok());
    }

    #[test]
    fn variable_validation_names_the_set() {
        let u = Universe::NORMALISED;
        let good = |n: &str, b: f64| FuzzySet::new(n, MembershipFn::triangle(b - 0.5, b, b + 0.5));
        assert!(matches!(LinguisticVariable::new("v", u, vec![]), Err(FuzzyError::NoSets { .. })));
        let bad = FuzzySet::new("X", MembershipFn::triangle(0.0, -1.0, 1.0));
        assert!(matches!(
            LinguisticVariable::new("v", u, vec![good("A", 0.0), bad]),
            Err(FuzzyError::InvalidMembership { ref set, .. }) if set == "X"
        ));
        assert!(matches!(
            LinguisticVariable::new("v", u, vec![good("A", 0.5), good("B", 0.0)]),
            Err(FuzzyError::UnsortedSets { ref set, .. }) if set == "B"
        ));
        assert!(matches!(
            LinguisticVariable::new("v", u, vec![good("A", 0.0), good("A", 0.5)]),
            Err(FuzzyError::UnsortedSets { .. })
        ));
        assert!(matches!(
            LinguisticVariable::new("v", u, vec![good("A", 0.0), good("far", 3.0)]),
            Err(FuzzyError::SetOutsideUniverse { ref set, .. }) if set == "far"
        ));
    }

    #[test]
    fn terms() {
        for (i, t) in Term::ALL.iter().enumerate() {
            assert_eq!(t.index(), i);
            assert_eq!(Term::from_index(i), Some(*t));
            assert_eq!(Term::ALL[4 - i], t.negate());
            assert_eq!(t.peak(), -t.negate().peak());
        }
        assert_eq!(Term::from_index(5), None);
    }
}
