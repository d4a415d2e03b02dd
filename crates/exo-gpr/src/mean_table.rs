//! The exact model's predictive mean (eq 18, the activation estimate the controller sees) in
//! O(degree^2) instead of O(n): a piecewise Chebyshev interpolant of the mean over the region of
//! the std table ([`crate::table`]: the training box widened by [`crate::table::MARGIN`] length
//! scales, cut into cells of scaled width at most [`crate::table::CELL_WIDTH`]), built at load
//! from eq 18 at the Chebyshev nodes, with an error bound that follows from the kernel and the
//! weights alone.
//!
//! The mean is `y_std s(u) + y_mean` (scikit-learn's `normalize_y`; `y_std = 1`, `y_mean = 0`
//! without it) with `s(u) = sum_i alpha_i k(u, u_i)` in the scaled coordinates `u = x / l` of an
//! RBF kernel `k(u, u') = c exp(-|u - u'|^2 / 2)`. Its derivatives are bounded by the RKHS norm
//! of the weights:
//!
//! - `s` lies in the reproducing kernel Hilbert space `H` of `k`, with
//!   `||s||_H^2 = alpha^T K alpha`, `K = k(u_i, u_j)` without the white noise (the noise is not
//!   part of the latent function's kernel);
//! - by the reproducing property `d^p s / du_j^p (u) = <s, d^p/du_j^p k(., u)>_H`, so (Cauchy-
//!   Schwarz) `|d^p s / du_j^p| <= ||s||_H sqrt(d^p_(u_j) d^p_(u'_j) k(u, u') at u = u')`
//!   `= ||s||_H sqrt(c (2p - 1)!!)` along one axis `j`, the other fixed (the prior variance of the
//!   p-th derivative, as in the std table);
//! - `alpha^T K alpha = alpha^T (K + s2 I) alpha - s2 |alpha|^2 = alpha^T (y + r) - s2 |alpha|^2`,
//!   `r` the residual of the weights checked at load, so the norm costs O(n); its rounding is
//!   added (generously, first order).
//!
//! So the mean's p-th derivative along either axis is at most
//! `M_p = y_std ||s||_H sqrt(c (2p - 1)!!)`, and the interpolation error of degree `N` is at
//! most `E_0 + Lambda_N E_1` with `E_j = 2 (h_j / 4)^(N+1) M_(N+1) / (N+1)!`, as for the std.
//! To it the bound adds, in output units:
//!
//! - the rounding of the node values, `Lambda_N^2 (b + ceil(log2(n / b)) + 16) u max c sum_i
//!   |alpha_i| k_i` (they are computed as `c sum_i alpha_i exp(-d_0^2 / 2) exp(-d_1^2 / 2)`,
//!   matrix products of the per-axis exponentials over blocks of `b = 32` training points added
//!   pairwise, a few ulp per term from the exact path's `exp(-|d|^2 / 2)`; an error `e` at the
//!   nodes is at most `Lambda_N^2 e` in the interpolant);
//! - the rounding of the coefficients and the recurrence (as for the std), of locating the query
//!   in its cell (`2 M_1 16 u` per unit of `|u| + extent`, taken at the region's far corner) and
//!   of `y_std s + y_mean`.
//!
//! The bound holds against eq 18 evaluated in exact arithmetic from the stored weights; the
//! exact path differs from that by its own summation rounding (`n u sum_i |alpha_i k_i|`, the
//! same as the nodes', far below the bound in practice). The degree is the smallest whose
//! interpolation term is a quarter of [`MEAN_TABLE_TOLERANCE`]; a table whose complete bound
//! exceeds it is not used. Only RBF kernels of two inputs get a table (Matern kernels have too
//! few derivatives for this bound); queries outside the region (or any model without a table)
//! use the exact kernel row. At build the table is compared with the exact path at one point of
//! each cell. For the bundled 1000-point model (`||s||_H = 5.40`, `y_std = 0.136`): 3 x 3 cells
//! of degree 16 (2601 coefficients), certified within 2.8e-10 of the activation (the largest
//! error measured against the exact path is 2.2e-12), built in a few ms at load, about 0.3 us
//! per query.

use nalgebra::DMatrix;

use crate::kernel::{Kernel, KernelFamily, MAX_INPUTS};
use crate::meta::OutputNormalization;
use crate::points::ScaledPoints;
use crate::table::{
    Cells, ChebyshevBasis, MAX_DEGREE, TableLayout, UNIT_ROUNDOFF, check_points, evaluate,
    evaluation_rounding, interpolation_bound, lebesgue_constant, locate, plan_cells,
};

/// The largest certified error of the table's mean, in output units (for the bundled model,
/// activation): the exact model is checked against scikit-learn to 1e-9.
pub const MEAN_TABLE_TOLERANCE: f64 = 1e-9;

/// Training points per block of the node values' products (see [`MeanTable::build`]).
const NODE_BLOCK: usize = 32;

/// A certified table of the predictive mean, ready to evaluate.
#[derive(Debug, Clone)]
pub(crate) struct MeanTable {
    layout: TableLayout,
    /// Cell after cell (axis 0 major), each `(N + 1)^2` coefficients of the normalized mean `s`.
    coefficients: Vec<f64>,
    /// The region's lower corner, scaled.
    lo: [f64; 2],
    /// Cells per scaled unit, per axis.
    inv_width: [f64; 2],
    /// The certified bound on the mean's error anywhere in the region, output units.
    bound: f64,
    /// The output normalization.
    y_std: f64,
    y_mean: f64,
}

/// `(2k - 1)!!` as f64, `(-1)!! = 1`.
fn double_factorial_odd(k: usize) -> f64 {
    (1..=k).map(|i| (2 * i - 1) as f64).product()
}

/// `M_p`: the bound on the p-th derivative of the normalized mean along one scaled axis, for
/// amplitude `c` and RKHS norm `norm`.
fn derivative_bound(norm: f64, amplitude: f64, p: usize) -> f64 {
    norm * (amplitude * double_factorial_odd(p)).sqrt()
}

/// An upper bound on the RKHS norm `sqrt(alpha^T K alpha)` of the normalized mean, from the
/// weights, the normalized targets `y`, the residuals `r = (K + s2 I) alpha - y` of the weights'
/// check and `s2`: `alpha^T (y + r) - s2 |alpha|^2` plus its rounding (first order, with the
/// residuals' own rounding, `|K + s2 I| <= c + s2` entrywise).
pub(crate) fn rkhs_norm(alpha: &[f64], y: &[f64], r: &[f64], s2: f64, amplitude: f64) -> f64 {
    let n = alpha.len();
    let (mut value, mut magnitude, mut abs_sum, mut squares) = (0.0, 0.0, 0.0, 0.0);
    for ((&a, &yi), &ri) in alpha.iter().zip(y).zip(r) {
        value += a * (yi + ri);
        magnitude += a.abs() * (yi.abs() + ri.abs());
        abs_sum += a.abs();
        squares += a * a;
    }
    let norm2 = value - s2 * squares;
    let gamma = (n + 8) as f64 * UNIT_ROUNDOFF * 2.0;
    let rounding = gamma * (magnitude + s2 * squares + (amplitude + s2) * abs_sum * abs_sum);
    (norm2.max(0.0) + rounding).sqrt()
}

impl MeanTable {
    /// The table of the normalized mean `sum_i alpha_i k(u, u_i)` over the training box
    /// (`box_min`, `box_max`, input units), or `None` when the kernel is not an RBF of two
    /// inputs, no degree up to [`MAX_DEGREE`] meets [`MEAN_TABLE_TOLERANCE`], or the built
    /// table's complete bound exceeds it. `norm` bounds the mean's RKHS norm ([`rkhs_norm`]).
    pub(crate) fn build(
        kernel: &Kernel,
        points: &ScaledPoints,
        alpha: &[f64],
        output: &OutputNormalization,
        norm: f64,
        box_min: &[f64],
        box_max: &[f64],
    ) -> Option<Self> {
        if kernel.family() != KernelFamily::Rbf || points.dim() != 2 || !norm.is_finite() {
            return None;
        }
        let Cells {
            region_min,
            region_max,
            cells,
            widths,
        } = plan_cells(kernel, box_min, box_max)?;
        let c = kernel.amplitude();
        let y_std = output.y_std;
        let allowed = MEAN_TABLE_TOLERANCE / 4.0;
        let degree = (1..=MAX_DEGREE).find(|&n| {
            y_std * interpolation_bound(n, widths, derivative_bound(norm, c, n + 1)) <= allowed
        })?;
        let layout = TableLayout {
            degree,
            cells,
            region_min,
            region_max,
        };
        let count = layout.validate().ok()?;
        // Divided as queries are.
        let (lo, widths) = layout.scaled(kernel);
        let m = degree + 1;
        let mut basis = ChebyshevBasis::new(degree);
        let axis_nodes = |j: usize| -> Vec<f64> {
            (0..cells[j])
                .flat_map(|cell| {
                    basis
                        .nodes
                        .iter()
                        .map(move |s| lo[j] + (cell as f64 + 0.5 * (s + 1.0)) * widths[j])
                })
                .collect()
        };
        let (u0, u1) = (axis_nodes(0), axis_nodes(1));
        let (x0, x1) = (points.column(0), points.column(1));
        let n = points.len();
        let corr = |u: f64, x: f64| {
            let d = u - x;
            KernelFamily::Rbf.correlation(d * d)
        };
        // values[a][b] = sum_i alpha_i e0[a][i] e1[b][i], and with |alpha_i| beside it (the
        // nodes' rounding): products of (cells_0 m) x b by b x (2 cells_1 m) over blocks of b
        // training points, added pairwise, so each value's summation error is that of b terms
        // and a tree of depth log2(n / b), not of n terms.
        let m1 = u1.len();
        let mut partial: Vec<DMatrix<f64>> = (0..n)
            .step_by(NODE_BLOCK)
            .map(|start| {
                let end = (start + NODE_BLOCK).min(n);
                let e0 = DMatrix::from_fn(u0.len(), end - start, |a, i| corr(u0[a], x0[start + i]));
                let mut w = DMatrix::zeros(end - start, 2 * m1);
                for b in 0..m1 {
                    for i in 0..end - start {
                        let e = corr(u1[b], x1[start + i]);
                        w[(i, b)] = alpha[start + i] * e;
                        w[(i, m1 + b)] = alpha[start + i].abs() * e;
                    }
                }
                e0 * w
            })
            .collect();
        let mut depth = 0;
        while partial.len() > 1 {
            let mut sums = Vec::with_capacity(partial.len().div_ceil(2));
            let mut pairs = partial.into_iter();
            while let Some(a) = pairs.next() {
                sums.push(match pairs.next() {
                    Some(b) => a + b,
                    None => a,
                });
            }
            partial = sums;
            depth += 1;
        }
        let products = partial.pop()?;
        let mut coefficients = Vec::with_capacity(count);
        let mut values = vec![0.0; m * m];
        let mut node_magnitude: f64 = 0.0;
        for c0 in 0..cells[0] {
            for c1 in 0..cells[1] {
                for i in 0..m {
                    for j in 0..m {
                        let (a, b) = (c0 * m + i, c1 * m + j);
                        values[i * m + j] = c * products[(a, b)];
                        node_magnitude = node_magnitude.max(c * products[(a, m1 + b)]);
                    }
                }
                basis.transform(&values, &mut coefficients);
            }
        }
        if !coefficients.iter().all(|v| v.is_finite()) {
            return None;
        }
        let coef_sum = coefficients
            .chunks_exact(m * m)
            .map(|a| a.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        let lebesgue = lebesgue_constant(degree);
        let interpolation = interpolation_bound(degree, widths, derivative_bound(norm, c, m));
        let terms = NODE_BLOCK.min(n) + depth + 16;
        let nodes = lebesgue * lebesgue * terms as f64 * UNIT_ROUNDOFF * node_magnitude;
        let evaluation = evaluation_rounding(degree, coef_sum, coef_sum);
        let extent =
            lo[0].abs() + lo[1].abs() + widths[0] * cells[0] as f64 + widths[1] * cells[1] as f64;
        let location = 2.0 * derivative_bound(norm, c, 1) * 16.0 * UNIT_ROUNDOFF * 2.0 * extent;
        let affine = 2.0 * UNIT_ROUNDOFF * (y_std * coef_sum + output.y_mean.abs());
        let bound = y_std * (interpolation + nodes + evaluation + location) + affine;
        if bound.is_nan() || bound > MEAN_TABLE_TOLERANCE {
            return None;
        }
        Some(Self {
            layout,
            coefficients,
            lo,
            inv_width: [1.0 / widths[0], 1.0 / widths[1]],
            bound,
            y_std,
            y_mean: output.y_mean,
        })
    }

    /// The layout.
    pub(crate) fn layout(&self) -> &TableLayout {
        &self.layout
    }

    /// The certified bound on the mean's error in the region, output units.
    pub(crate) fn bound(&self) -> f64 {
        self.bound
    }

    /// The mean at scaled `q` (output units, within [`Self::bound`] of eq 18), or `None`
    /// outside the region.
    #[inline]
    pub(crate) fn mean(&self, q: &[f64; MAX_INPUTS]) -> Option<f64> {
        let (cell, s) = locate(&self.layout.cells, &self.lo, &self.inv_width, q)?;
        let v = evaluate(&self.coefficients, self.layout.degree, cell, s);
        Some(self.y_std * v + self.y_mean)
    }

    /// Points (scaled) where the model compares the table with the exact mean when it is built:
    /// one per cell, away from the nodes.
    pub(crate) fn check_points(&self) -> Vec<[f64; MAX_INPUTS]> {
        check_points(&self.layout.cells, &self.lo, &self.inv_width)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;

    #[test]
    fn the_derivative_bound_holds_for_a_one_point_mean() {
        // s(u) = alpha c exp(-u^2 / 2): ||s||_H = |alpha| sqrt(c); its derivatives by finite
        // differences stay within ||s||_H sqrt(c (2p - 1)!!).
        let (c, alpha) = (1.3, -0.7);
        let s = |u: f64| alpha * c * (-0.5 * u * u).exp();
        let norm = alpha.abs() * c.sqrt();
        let h = 1e-3;
        for k in 0..200 {
            let u = -3.0 + 0.03 * k as f64;
            let d1 = (s(u + h) - s(u - h)) / (2.0 * h);
            let d2 = (s(u + h) - 2.0 * s(u) + s(u - h)) / (h * h);
            assert!(
                d1.abs() <= derivative_bound(norm, c, 1) * 1.001,
                "{u}: {d1}"
            );
            assert!(
                d2.abs() <= derivative_bound(norm, c, 2) * 1.001,
                "{u}: {d2}"
            );
        }
        // The bound of the function itself is its RKHS norm times sqrt(c), met at u = 0.
        assert!((derivative_bound(norm, c, 0) - s(0.0).abs()).abs() < 1e-12);
    }

    #[test]
    fn weights_too_large_for_the_tolerance_get_no_table() {
        let kernel = Kernel::new(KernelFamily::Rbf, 1.0, vec![2.0, 0.5], 0.05).unwrap();
        let x = [0.0, 0.0, 1.0, 0.5, 3.0, 1.0];
        let points = ScaledPoints::new(&kernel, "x", &x, 2).unwrap();
        let output = OutputNormalization::IDENTITY;
        let alpha = [0.3, -0.2, 0.5];
        // alpha^T K alpha, directly.
        let norm2: f64 = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| {
                alpha[i] * alpha[j] * kernel.cross(&x[2 * i..2 * i + 2], &x[2 * j..2 * j + 2])
            })
            .sum();
        let build = |norm: f64| {
            MeanTable::build(
                &kernel,
                &points,
                &alpha,
                &output,
                norm,
                &[0.0, 0.0],
                &[3.0, 1.0],
            )
        };
        let table = build(norm2.sqrt()).unwrap();
        assert!(table.bound() <= MEAN_TABLE_TOLERANCE);
        for q in table.check_points() {
            let exact: f64 = (0..3)
                .map(|i| alpha[i] * kernel.cross(&[q[0] * 2.0, q[1] * 0.5], &x[2 * i..2 * i + 2]))
                .sum();
            assert!((table.mean(&q).unwrap() - exact).abs() <= table.bound());
        }
        // Weights of norm 1e30 (an ill-posed fit) or a NaN norm: no table, the exact sum.
        assert!(build(1e30).is_none());
        assert!(build(f64::NAN).is_none());
        let matern = Kernel::new(KernelFamily::Matern52, 1.0, vec![2.0, 0.5], 0.05).unwrap();
        assert!(
            MeanTable::build(
                &matern,
                &points,
                &alpha,
                &output,
                1.0,
                &[0.0, 0.0],
                &[3.0, 1.0]
            )
            .is_none()
        );
    }

    #[test]
    fn the_norm_of_exact_weights_is_alpha_k_alpha() {
        // Two points, K = c [[1, e], [e, 1]]: alpha^T (y + r) - s2 |alpha|^2 = alpha^T K alpha.
        let (c, e, s2) = (1.5_f64, 0.3, 0.01);
        let alpha = [0.4_f64, -1.1];
        let k = [[c, c * e], [c * e, c]];
        let ka = [
            k[0][0] * alpha[0] + k[0][1] * alpha[1],
            k[1][0] * alpha[0] + k[1][1] * alpha[1],
        ];
        let y = [ka[0] + s2 * alpha[0], ka[1] + s2 * alpha[1]];
        let exact = (alpha[0] * ka[0] + alpha[1] * ka[1]).sqrt();
        let norm = rkhs_norm(&alpha, &y, &[0.0, 0.0], s2, c);
        assert!(norm >= exact && norm - exact < 1e-12, "{norm} vs {exact}");
    }
}
