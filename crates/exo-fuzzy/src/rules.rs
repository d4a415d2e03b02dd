//! The two rule bases of Ali & Tokhi's extended-based fuzzy controller
//! (`upper-limb-extended-fuzzy.md`, Sec. 2.5): **fuzzy-based motion** (Table 6; inputs the
//! tracking error `theta_e` and its rate `theta_e_dot`) and **fuzzy-based de-weight** (Table 7;
//! inputs `theta_e` and the joint position `theta_a`). Both use the five sets NB, NS, Z, PS, PB
//! on [-1, 1] with 50 % overlap for inputs and output, max-min inference and centroid
//! defuzzification; the paper's gains scale the physical signals into [-1, 1] and the output
//! back to torque, outside this crate. The paper defines `theta_e` by subtracting the desired
//! from the actual trajectory, so a positive error asks for a negative command, as the tables do.
//!
//! # What the text shows
//!
//! Both tables are damaged in the extracted text. Table 6 reads (rows `theta_e`, columns the
//! second input; "PR" is an OCR slip for PB, trailing dots dropped):
//!
//! ```text
//!        NB  NS  Z   PS  PB
//!   NB   PB  PB  PB  PS  Z
//!   NS   PB  PB  PS  Z   NS
//!   Z    PB  PS  Z   NS  NB
//!   PS   PS  Z   NS  NB  NB
//!   PB   ?   NB  NB  NB  NB      <- row label garbled ("P _R"), one cell missing
//! ```
//!
//! Table 7's text has the same cells row by row: rows NB, NS, PS identical to Table 6; row Z
//! holds {PS, PB} in its first two columns in scrambled order (its header lists "NS NB") then
//! Z, NS, NB; row PB again four NB and a missing cell. [`TABLE_6_AS_PRINTED`] and
//! [`TABLE_7_AS_PRINTED`] record exactly this, `None` for a missing or unplaceable cell.
//!
//! # The reconstruction
//!
//! Rows NB to PS (20 cells) are exactly the textbook PD-like table
//! `out(i, j) = sat(-(i + j))` with the terms numbered NB = -2 ... PB = 2: constant along the
//! anti-diagonals, Z on the main anti-diagonal, so the command opposes error plus error rate
//! (or error plus position). That table is:
//!
//! - antisymmetric about the Z-Z centre: `out(-i, -j) = -out(i, j)`; Z-Z gives Z;
//! - monotone non-increasing in each input;
//! - symmetric under swapping the inputs.
//!
//! Row PB is then fixed by antisymmetry from the fully legible row NB (PB PB PB PS Z), read
//! backwards and negated: **Z NS NB NB NB**. This fills the missing (PB, NB) cell with Z and
//! replaces the printed (PB, NS) = NB with NS. The printed NB is taken to be damage, not the
//! authors' intent, because it is the only one of the 24 legible cells that contradicts the
//! pattern, it sits in the one visibly broken row, and two independent symmetries both demand
//! NS there: antisymmetry (its mirror cell (NB, PS) reads PS) and input swap (its transpose
//! (NS, PB) reads NS). With NB there the table would also jump from Z to NB down the NS
//! column, skipping NS. Table 7 gets the same matrix (its Z row in the monotone order PB, PS),
//! because its legible cells are those of Table 6; the paper's surfaces (Fig. 10) cannot be read
//! from the text to tell the two apart.
//!
//! [`MOTION`] and [`DE_WEIGHT`] are the reconstructed tables; [`motion`] and [`de_weight`]
//! build the ready systems.

use crate::engine::{Mamdani, Settings};
use crate::error::FuzzyError;
use crate::rulebase::RuleBase;
use crate::variable::LinguisticVariable;
use crate::variable::Term::{self, NB, NS, PB, PS, Z};

/// Table 6 (fuzzy-based motion), reconstructed: `MOTION[e][e_dot]`, rows `theta_e`, columns
/// `theta_e_dot`, both NB..PB.
pub const MOTION: [[Term; 5]; 5] =
    [[PB, PB, PB, PS, Z], [PB, PB, PS, Z, NS], [PB, PS, Z, NS, NB], [PS, Z, NS, NB, NB], [Z, NS, NB, NB, NB]];

/// Table 7 (fuzzy-based de-weight), reconstructed: `DE_WEIGHT[e][theta_a]`, rows `theta_e`,
/// columns `theta_a`. The same matrix as [`MOTION`] (see the module doc).
pub const DE_WEIGHT: [[Term; 5]; 5] = MOTION;

/// Table 6 as the extracted text shows it; `None`: missing.
pub const TABLE_6_AS_PRINTED: [[Option<Term>; 5]; 5] = [
    [Some(PB), Some(PB), Some(PB), Some(PS), Some(Z)],
    [Some(PB), Some(PB), Some(PS), Some(Z), Some(NS)],
    [Some(PB), Some(PS), Some(Z), Some(NS), Some(NB)],
    [Some(PS), Some(Z), Some(NS), Some(NB), Some(NB)],
    [None, Some(NB), Some(NB), Some(NB), Some(NB)],
];

/// Table 7 as the extracted text shows it; `None`: missing, or legible but in scrambled column
/// order (row Z's first two cells are PB and PS in some order).
pub const TABLE_7_AS_PRINTED: [[Option<Term>; 5]; 5] = [
    [Some(PB), Some(PB), Some(PB), Some(PS), Some(Z)],
    [Some(PB), Some(PB), Some(PS), Some(Z), Some(NS)],
    [None, None, Some(Z), Some(NS), Some(NB)],
    [Some(PS), Some(Z), Some(NS), Some(NB), Some(NB)],
    [None, Some(NB), Some(NB), Some(NB), Some(NB)],
];

/// The fuzzy-based motion system (inputs `theta_e`, `theta_e_dot`; output `u_motion`), all on
/// the standard five sets, with `settings`.
pub fn motion_with(settings: &Settings) -> Result<Mamdani, FuzzyError> {
    system("theta_e_dot", "u_motion", &MOTION, settings)
}

/// [`motion_with`] the default settings (sampled centroid, 101 points).
pub fn motion() -> Result<Mamdani, FuzzyError> {
    motion_with(&Settings::default())
}

/// The fuzzy-based de-weight system (inputs `theta_e`, `theta_a`; output `u_de_weight`), all on
/// the standard five sets, with `settings`.
pub fn de_weight_with(settings: &Settings) -> Result<Mamdani, FuzzyError> {
    system("theta_a", "u_de_weight", &DE_WEIGHT, settings)
}

/// [`de_weight_with`] the default settings (sampled centroid, 101 points).
pub fn de_weight() -> Result<Mamdani, FuzzyError> {
    de_weight_with(&Settings::default())
}

fn system(second: &str, output: &str, table: &[[Term; 5]; 5], settings: &Settings) -> Result<Mamdani, FuzzyError> {
    Mamdani::new(
        [LinguisticVariable::standard_five("theta_e"), LinguisticVariable::standard_five(second)],
        LinguisticVariable::standard_five(output),
        RuleBase::from_table(table),
        settings,
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::{Defuzzifier, Discretisation, Status};

    fn n(t: Term) -> i32 {
        t.index() as i32 - 2
    }

    #[test]
    fn reconstruction_properties() {
        for table in [MOTION, DE_WEIGHT] {
            assert_eq!(table[2][2], Z);
            for i in 0..5 {
                for j in 0..5 {
                    assert_eq!(table[4 - i][4 - j], table[i][j].negate(), "antisymmetry at ({i}, {j})");
                    assert_eq!(table[j][i], table[i][j], "input swap at ({i}, {j})");
                    assert_eq!(n(table[i][j]), (-(i as i32 - 2) - (j as i32 - 2)).clamp(-2, 2), "PD pattern");
                    if i < 4 {
                        assert!(table[i + 1][j] <= table[i][j], "monotone in input 0 at ({i}, {j})");
                    }
                    if j < 4 {
                        assert!(table[i][j + 1] <= table[i][j], "monotone in input 1 at ({i}, {j})");
                    }
                }
            }
        }
    }

    #[test]
    fn reconstruction_departs_from_the_text_only_at_pb_ns() {
        for (printed, table) in [(TABLE_6_AS_PRINTED, MOTION), (TABLE_7_AS_PRINTED, DE_WEIGHT)] {
            let mut differ = vec![];
            for i in 0..5 {
                for j in 0..5 {
                    if let Some(t) = printed[i][j]
                        && t != table[i][j]
                    {
                        differ.push((i, j, t, table[i][j]));
                    }
                }
            }
            assert_eq!(differ, vec![(4, 1, NB, NS)]);
        }
        // Table 7's two unplaceable cells are the same multiset in the reconstruction.
        let mut z_row = [DE_WEIGHT[2][0], DE_WEIGHT[2][1]];
        z_row.sort();
        assert_eq!(z_row, [PS, PB]);
    }

    /// The surfaces are odd exactly, but monotone only up to a ripple: max-min inference with
    /// centroid defuzzification is not monotone where several rules share a consequent (at
    /// `theta_e = -1` the PB activation is `max(1 - t, t)` across NB-NS of the rate, and the
    /// centroid of the clipped PB shoulder dips from 0.833 to 0.806 and back). The table's
    /// monotonicity bounds that ripple; a table with one cell out of order would break the bound.
    #[test]
    fn surfaces_are_odd_and_monotone_up_to_the_max_min_ripple() {
        for defuzzifier in [Defuzzifier::Centroid(Discretisation::Linspace { points: 101 }), Defuzzifier::ExactCentroid]
        {
            let settings = Settings { defuzzifier };
            for mut m in [motion_with(&settings).unwrap(), de_weight_with(&settings).unwrap()] {
                let k = 40;
                let x = |i: usize| -1.0 + 2.0 * i as f64 / k as f64;
                let surface: Vec<Vec<f64>> = (0..=k)
                    .map(|i| {
                        (0..=k)
                            .map(|j| {
                                let out = m.evaluate([x(i), x(j)]).unwrap();
                                assert_eq!(out.status, Status::Fired);
                                out.value
                            })
                            .collect()
                    })
                    .collect();
                assert!(surface[k / 2][k / 2].abs() < 1e-12);
                for i in 0..=k {
                    for j in 0..=k {
                        assert!((surface[k - i][k - j] + surface[i][j]).abs() < 1e-12, "odd at ({i}, {j})");
                        assert!((surface[j][i] - surface[i][j]).abs() < 1e-12, "input swap at ({i}, {j})");
                        if i < k {
                            assert!(surface[i + 1][j] <= surface[i][j] + 0.02, "monotone in e at ({i}, {j})");
                        }
                    }
                    // Along each row the command falls (by up to 1.6), with ripples of at most
                    // 0.02 a step and 0.08 in all on the way (measured: 0.017 and 0.07).
                    let rises: Vec<f64> = surface[i].windows(2).map(|w| (w[1] - w[0]).max(0.0)).collect();
                    assert!(rises.iter().all(|&r| r < 0.02), "row {i}: {rises:?}");
                    assert!(rises.iter().sum::<f64>() < 0.08, "row {i} rises by {rises:?}");
                }
                assert!((surface[0][0] - 0.8333).abs() < 1e-3 && (surface[0][k / 8] - 0.8056).abs() < 1e-3);
                assert!(surface[0][0] - surface[0][k] > 0.8 && surface[k / 2][0] - surface[k / 2][k] > 1.6);
            }
        }
    }

    #[test]
    fn one_cell_out_of_order_breaks_the_ripple_bound() {
        let mut table = MOTION;
        table[1][2] = NS; // row NS becomes PB PB NS Z NS
        let mut m = system("theta_e_dot", "u", &table, &Settings::default()).unwrap();
        let k = 40;
        let row: Vec<f64> =
            (0..=k).map(|j| m.evaluate([-0.5, -1.0 + 2.0 * j as f64 / k as f64]).unwrap().value).collect();
        let worst = row.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
        assert!(worst > 0.02, "{worst}");
    }
}
