//! Rules of a two-input system: "if x0 is A and/or x1 is B then y is C", as a general list or a
//! full table (one output set per pair of input sets).

/// How a rule combines its two antecedents.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Connective {
    /// The minimum of the two degrees (the paper's max-min method).
    #[default]
    And,
    /// The maximum of the two degrees.
    Or,
}

/// One rule. Set indices refer to the sets of input 0, input 1 and the output, in term order;
/// `None` leaves that input out of the rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rule {
    /// Set of input 0, if the rule tests input 0.
    pub if0: Option<usize>,
    /// Set of input 1, if the rule tests input 1.
    pub if1: Option<usize>,
    /// How the two antecedents combine (ignored when one is `None`).
    pub connective: Connective,
    /// Output set.
    pub then: usize,
}

impl Rule {
    /// If x0 is `a` and x1 is `b` then y is `then`.
    pub fn and(a: impl Into<usize>, b: impl Into<usize>, then: impl Into<usize>) -> Self {
        Self { if0: Some(a.into()), if1: Some(b.into()), connective: Connective::And, then: then.into() }
    }

    /// If x0 is `a` or x1 is `b` then y is `then`.
    pub fn or(a: impl Into<usize>, b: impl Into<usize>, then: impl Into<usize>) -> Self {
        Self { if0: Some(a.into()), if1: Some(b.into()), connective: Connective::Or, then: then.into() }
    }

    /// If x0 is `a` then y is `then` (input 1 not tested).
    pub fn if0(a: impl Into<usize>, then: impl Into<usize>) -> Self {
        Self { if0: Some(a.into()), if1: None, connective: Connective::And, then: then.into() }
    }

    /// If x1 is `b` then y is `then` (input 0 not tested).
    pub fn if1(b: impl Into<usize>, then: impl Into<usize>) -> Self {
        Self { if0: None, if1: Some(b.into()), connective: Connective::And, then: then.into() }
    }

    /// The firing strength given the degrees of the two inputs' sets (indices already checked).
    pub(crate) fn strength(&self, d0: &[f64], d1: &[f64]) -> f64 {
        match (self.if0, self.if1) {
            (Some(a), Some(b)) => match self.connective {
                Connective::And => d0[a].min(d1[b]),
                Connective::Or => d0[a].max(d1[b]),
            },
            (Some(a), None) => d0[a],
            (None, Some(b)) => d1[b],
            (None, None) => 0.0,
        }
    }
}

/// A list of rules; built from a table it also remembers the table's shape, which
/// [`crate::Mamdani::new`] checks against the inputs' numbers of sets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuleBase {
    rules: Vec<Rule>,
    shape: Option<(usize, usize)>,
}

impl RuleBase {
    /// A general rule list.
    pub fn from_rules(rules: impl IntoIterator<Item = Rule>) -> Self {
        Self { rules: rules.into_iter().collect(), shape: None }
    }

    /// A full table: `table[i][j]` is the output set of "x0 is set i AND x1 is set j", so rows
    /// are input 0's sets and columns input 1's.
    pub fn from_table<T: Copy + Into<usize>, const R: usize, const C: usize>(table: &[[T; C]; R]) -> Self {
        let rules = table
            .iter()
            .enumerate()
            .flat_map(|(i, row)| row.iter().enumerate().map(move |(j, &k)| Rule::and(i, j, k)))
            .collect();
        Self { rules, shape: Some((R, C)) }
    }

    /// The rules, in order.
    pub fn rules(&self) -> &[Rule] {
        &self.rules
    }

    /// Rows x columns if built from a table.
    pub fn shape(&self) -> Option<(usize, usize)> {
        self.shape
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::Term::{NB, PB, PS, Z};

    #[test]
    fn table_becomes_row_major_and_rules() {
        let rb = RuleBase::from_table(&[[PB, PS, Z], [Z, NB, PB]]);
        assert_eq!(rb.shape(), Some((2, 3)));
        assert_eq!(rb.rules().len(), 6);
        assert_eq!(rb.rules()[4], Rule::and(1usize, 1usize, NB));
    }

    #[test]
    fn strengths() {
        let d0 = [0.2, 0.8];
        let d1 = [0.6, 0.4];
        assert_eq!(Rule::and(1usize, 0usize, 0usize).strength(&d0, &d1), 0.6);
        assert_eq!(Rule::or(0usize, 1usize, 0usize).strength(&d0, &d1), 0.4);
        assert_eq!(Rule::if0(1usize, 0usize).strength(&d0, &d1), 0.8);
        assert_eq!(Rule::if1(1usize, 0usize).strength(&d0, &d1), 0.4);
    }
}
