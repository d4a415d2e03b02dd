//! Faces of the constraint set of eq 26 and the exact O(N) minimisation of a quadratic model
//! of J over one.
//!
//! In the normalised forces the constraints of eq 26 form a chain: a band per step and a rate
//! limit `|y_i - y_(i-1)| <= dF_max / F_max` per edge (the first edge from F_prev). A set of
//! active constraints ([`ActiveSet`]: bands and rate limits held at equality) splits the horizon
//! into runs of steps tied by active rate limits, each free or fixed by a band or by F_prev
//! ([`Face`]). On such a face the Gauss-Newton model of J (or the exact second-order model,
//! for Newton's method) is minimised exactly in O(N) by a backward recursion on the cost-to-go,
//! a quadratic in (z_(i-1), the run's parameter) ([`CostToGo`]): the problem has the structure
//! of a linear-quadratic control problem with state `z_i = sum_(j<=i) w_j y_j`
//! ([`face_minimize`]).

// `!(x > 0.0)` is true for NaN: the negated comparisons below reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::model::{GaussNewtonModel, TickHorizon};
use crate::settings::MfacSettings;

/// A set of active constraints of the chain.
pub(super) struct ActiveSet {
    /// Whether the upper band of step i is active.
    pub(super) upper: Vec<bool>,
    /// Whether the lower band of step i is active.
    pub(super) lower: Vec<bool>,
    /// Active rate limit of the edge into step i: +1 rising, -1 falling, 0 none.
    pub(super) rate: Vec<i8>,
}

impl ActiveSet {
    pub(super) fn new(n: usize) -> Self {
        Self { upper: vec![false; n], lower: vec![false; n], rate: vec![0; n] }
    }

    /// Make this set equal to `other` (same horizon).
    pub(super) fn copy_from(&mut self, other: &ActiveSet) {
        self.upper.copy_from_slice(&other.upper);
        self.lower.copy_from_slice(&other.lower);
        self.rate.copy_from_slice(&other.rate);
    }
}

/// The face of an active set: step i is `value[run[i]] + offset[i]`, with `value` NaN for a
/// free run; a run starts where no rate limit is active (and at step 0).
pub(super) struct Face {
    /// Run (of steps tied by active rate limits) of each step, named by its first step.
    pub(super) run: Vec<usize>,
    /// Offset of each step from its run's parameter.
    pub(super) offset: Vec<f64>,
    /// Parameter of each fixed run (indexed by the run's first step); NaN for a free one.
    pub(super) value: Vec<f64>,
}

impl Face {
    fn new(n: usize) -> Self {
        Self { run: vec![0; n], offset: vec![0.0; n], value: vec![0.0; n] }
    }

    /// The face of `active`: its runs (the first may hang on F_prev), each with its offsets and,
    /// when a band (of `h`) or F_prev fixes it, its parameter. False if two fixings of a run
    /// disagree.
    pub(super) fn set(&mut self, s: &MfacSettings, active: &ActiveSet, h: &TickHorizon, f_prev: f64) -> bool {
        let fs = s.f_max;
        let d = s.df_max / fs;
        let edge = &active.rate;
        let tol_fix = 1e-9;
        let mut c = 0;
        for i in 0..s.horizon {
            if i == 0 || edge[i] == 0 {
                c = i;
                self.offset[i] = 0.0;
                self.value[c] = if i == 0 && edge[0] != 0 { f_prev / fs + f64::from(edge[0]) * d } else { f64::NAN };
            } else {
                self.offset[i] = self.offset[i - 1] + f64::from(edge[i]) * d;
            }
            self.run[i] = c;
            let fixed = match (active.upper[i], active.lower[i]) {
                (true, _) => Some(h.y_hi[i]),
                (false, true) => Some(h.y_lo[i]),
                _ => None,
            };
            if let Some(v) = fixed {
                let t = v - self.offset[i];
                if self.value[c].is_nan() {
                    self.value[c] = t;
                } else if (self.value[c] - t).abs() > tol_fix {
                    return false;
                }
            }
        }
        true
    }
}

/// Scratch of the face recursion: at each step i, the terms in the run's parameter t of the
/// cost-to-go from step i on, `curvature t^2 + 2 cross z t + 2 linear t` (z the state before
/// step i), which the forward pass minimises over a free run, `t = -(cross z + linear) /
/// curvature`.
pub(super) struct CostToGo {
    cross: Vec<f64>,
    curvature: Vec<f64>,
    linear: Vec<f64>,
}

impl CostToGo {
    fn new(n: usize) -> Self {
        Self { cross: vec![0.0; n], curvature: vec![0.0; n], linear: vec![0.0; n] }
    }
}

/// An active set, its face and the face solve: what the polish and the active-set method work
/// on.
pub(super) struct FaceWorkspace {
    /// The active set being polished or worked on.
    pub(super) active: ActiveSet,
    /// Its face ([`Face::set`]).
    pub(super) face: Face,
    /// Starting point on the face (normalised forces).
    pub(super) start: Vec<f64>,
    /// The minimiser of the last [`face_minimize`] (normalised forces).
    pub(super) minimiser: Vec<f64>,
    /// The face recursion's scratch.
    pub(super) cost_to_go: CostToGo,
}

impl FaceWorkspace {
    pub(super) fn new(n: usize) -> Self {
        Self {
            active: ActiveSet::new(n),
            face: Face::new(n),
            start: vec![0.0; n],
            minimiser: vec![0.0; n],
            cost_to_go: CostToGo::new(n),
        }
    }
}

/// Minimise the Gauss-Newton model (or, with `newton`, the exact second-order model) over the
/// face of `active`, exactly, in O(N): a backward recursion on the cost-to-go, a quadratic in
/// the state (dz_(i-1), t) of the current run (the LQ / Riccati structure of the problem),
/// then a forward pass. The minimiser goes to `out`. False if a free run has no positive
/// curvature or the result is not finite.
///
/// The exact model adds `w_r W k_i d^T (d2 k_i) d` to each step's term, with (from
/// `1 - V_i = (1 - V_c) prod_(j<=i) (1 - a_j)`, each factor linear in y_j)
/// `d^T (d2 k_i) d = u_i ((2 k_i (1 - V_i) - 1) dz_i^2 + sum_(j<=i) w_j^2 d_j^2)`: a z^2 term
/// per step and a diagonal term `w_j^2 sum_(i>=j) k_i u_i` per step, both non-negative
/// (`k_i (1 - V_i) >= 1` for V_m <= 1), so J is convex in y and Newton's model is too.
pub(super) fn face_minimize(
    lm: &GaussNewtonModel<'_>,
    active: &ActiveSet,
    face: &Face,
    newton: bool,
    scratch: &mut CostToGo,
    out: &mut [f64],
) -> bool {
    let s = lm.s;
    let n = s.horizon;
    let (a_k, a_p) = (s.w_r * s.w, (1.0 - s.w_r) * s.w);
    // Equal lengths let the compiler drop the bounds checks.
    let at = lm.at;
    let (gy, ve, kv, uv, wv, lin) =
        (&lm.p_per_y[..n], &at.fatigue[..n], &at.k[..n], &at.jac_row[..n], &at.jac_col[..n], &lm.point[..n]);
    let (edge, comp, off) = (&active.rate[..n], &face.run[..n], &face.offset[..n]);
    let (qb, qc, qe, out) =
        (&mut scratch.cross[..n], &mut scratch.curvature[..n], &mut scratch.linear[..n], &mut out[..n]);
    // Cost-to-go of the steps after i, as a function of (z, t) = (dz_i, the run's parameter):
    // al z^2 + 2 be z t + ga t^2 + 2 de z + 2 ep t (+ const). At a run start it depends on z only.
    let (mut al, mut be, mut ga, mut de, mut ep) = (0.0, 0.0, 0.0, 0.0, 0.0);
    // Newton: sum_(r>=i) k_r u_r.
    let mut ku_suffix = 0.0;
    for i in (0..n).rev() {
        let (k, u) = (kv[i], uv[i]);
        let au = a_k * u;
        // Add step i's cost, A (k - u z_i)^2 + D y_i^2 (+ Newton's terms), then substitute
        // z_i = z + w (t + o) - w lin.
        let mut al2 = al + au * u;
        let de2 = de - au * k;
        let (w, o) = (wv[i], off[i]);
        let dl = o - lin[i];
        let h = w * dl;
        let dd = a_p * gy[i] * gy[i];
        let mut dn = 0.0;
        if newton {
            al2 += au * k * (2.0 * k * (1.0 - ve[i]) - 1.0);
            ku_suffix += k * u;
            dn = a_k * w * w * ku_suffix;
        }
        let qa = al2;
        let b = al2 * w + be;
        let c = al2 * w * w + 2.0 * be * w + ga + dd + dn;
        let qd = al2 * h + de2;
        let e = al2 * w * h + be * h + de2 * w + ep + dd * o + dn * dl;
        qb[i] = b;
        qc[i] = c;
        qe[i] = e;
        if i == 0 || edge[i] == 0 {
            let t = face.value[comp[i]];
            if t.is_nan() {
                // Free run: minimise over t, t = -(b z + e) / c.
                if !(c > 0.0) {
                    return false;
                }
                al = qa - b * b / c;
                de = qd - b * e / c;
            } else {
                al = qa;
                de = b * t + qd;
            }
            (be, ga, ep) = (0.0, 0.0, 0.0);
        } else {
            (al, be, ga, de, ep) = (qa, b, c, qd, e);
        }
    }
    let mut dz = 0.0;
    let mut t = 0.0;
    for i in 0..n {
        if i == 0 || edge[i] == 0 {
            t = face.value[comp[i]];
            if t.is_nan() {
                t = -(qb[i] * dz + qe[i]) / qc[i];
            }
        }
        out[i] = t + off[i];
        dz += wv[i] * (out[i] - lin[i]);
    }
    t.is_finite() && dz.is_finite()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::needless_range_loop)]
mod tests {
    use exo_core::fatigue::FatigueMode;

    use super::*;
    use crate::mfac::model::{Linearisation, Model};
    use crate::mfac::tests::fixture;

    /// Solve `a x = b` (dense, small) by Gaussian elimination with partial pivoting.
    fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for c in 0..n {
            let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
            a.swap(c, p);
            b.swap(c, p);
            for r in c + 1..n {
                let f = a[r][c] / a[c][c];
                for k in c..n {
                    a[r][k] -= f * a[c][k];
                }
                b[r] -= f * b[c];
            }
        }
        let mut x = vec![0.0; n];
        for r in (0..n).rev() {
            let sum: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
            x[r] = (b[r] - sum) / a[r][r];
        }
        x
    }

    /// The O(N) face recursion against dense linear algebra: on several faces (free runs, runs
    /// tied by rate limits, a run fixed by a band, a run hanging on F_prev), its minimiser equals
    /// the minimiser of `g^T d + d^T H d / 2` over the face, with H the Gauss-Newton Hessian
    /// built from its definition, or (Newton) the Hessian of J by central differences of the
    /// analytic gradient.
    #[test]
    fn face_recursion_matches_dense_minimiser_of_the_model() {
        let n = 8;
        let mut m = fixture(n);
        // r_e = 150 N*m: the fixture's beta.
        let model = Model { mode: FatigueMode::Fatigue, v_c: 0.93, r_e: 150.0 };
        let s = m.settings.clone();
        let fs = s.f_max;
        for i in 0..n {
            m.horizon.y_lo[i] = m.horizon.force_lo[i] / fs;
            m.horizon.y_hi[i] = m.horizon.force_hi[i] / fs;
        }
        let h = &m.horizon;
        let lin: Vec<f64> = (0..n).map(|i| 0.25 + 0.03 * (i as f64) - 0.004 * (i * i) as f64).collect();
        let z = || vec![0.0; n];
        let mut at = Linearisation::new(n);
        let mut grad = z();
        at.linearise_at(&s, &model, h, &lin);
        at.gradient(&s, &h.p_per_y, &mut grad);
        let (u, w) = (&at.jac_row, &at.jac_col);
        let (a_k, a_p) = (s.w_r * s.w, (1.0 - s.w_r) * s.w);
        let mut h_gn = vec![vec![0.0; n]; n];
        for r in 0..n {
            for c in 0..n {
                let kk: f64 = (r.max(c)..n).map(|i| u[i] * u[i]).sum();
                h_gn[r][c] = 2.0 * a_k * w[r] * w[c] * kk;
            }
            h_gn[r][r] += 2.0 * a_p * h.p_per_y[r] * h.p_per_y[r];
        }
        let mut h_newton = vec![vec![0.0; n]; n];
        let hstep = 1e-5;
        for c in 0..n {
            let mut g2 = [z(), z()];
            for (sgn, gout) in [(1.0, 0), (-1.0, 1)] {
                let mut yp = lin.clone();
                yp[c] += sgn * hstep;
                let mut at2 = Linearisation::new(n);
                at2.linearise_at(&s, &model, h, &yp);
                at2.gradient(&s, &h.p_per_y, &mut g2[gout]);
            }
            for r in 0..n {
                h_newton[r][c] = (g2[0][r] - g2[1][r]) / (2.0 * hstep);
            }
        }
        // Newton's Hessian is the Gauss-Newton one plus non-negative terms.
        assert!((0..n).all(|i| h_newton[i][i] >= h_gn[i][i]));
        // (edges, bands as (step, upper))
        type FaceSpec<'a> = (&'a [i8], &'a [(usize, bool)]);
        let faces: [FaceSpec<'_>; 4] = [
            (&[0; 8], &[]),
            (&[0, 1, 1, 0, -1, 0, 1, 0], &[]),
            (&[0, 1, 1, 0, -1, 0, 0, 0], &[(4, false), (6, true)]),
            (&[1, -1, 0, 0, 1, 0, 0, 0], &[(5, true)]),
        ];
        let mut active = ActiveSet::new(n);
        let mut face = Face::new(n);
        for (edge, bands) in faces {
            active.rate.copy_from_slice(edge);
            active.upper.fill(false);
            active.lower.fill(false);
            for &(i, upper) in bands {
                if upper {
                    active.upper[i] = true;
                } else {
                    active.lower[i] = true;
                }
            }
            let f_prev = 40.0;
            assert!(face.set(&s, &active, h, f_prev));
            // Dense: y = y0 + Z t over the free runs.
            let mut free = Vec::new();
            let mut y0 = z();
            for i in 0..n {
                let c = face.run[i];
                if face.value[c].is_nan() {
                    if !free.contains(&c) {
                        free.push(c);
                    }
                    y0[i] = face.offset[i];
                } else {
                    y0[i] = face.value[c] + face.offset[i];
                }
            }
            let zcol = |i: usize, f: usize| if face.run[i] == free[f] && face.value[free[f]].is_nan() { 1.0 } else { 0.0 };
            for (newton, hess) in [(false, &h_gn), (true, &h_newton)] {
                let b = free.len();
                let mut a = vec![vec![0.0; b]; b];
                let mut rhs = vec![0.0; b];
                for f1 in 0..b {
                    for i in 0..n {
                        let zi = zcol(i, f1);
                        if zi == 0.0 {
                            continue;
                        }
                        let hd: f64 = (0..n).map(|j| hess[i][j] * (y0[j] - lin[j])).sum();
                        rhs[f1] -= grad[i] + hd;
                        for f2 in 0..b {
                            a[f1][f2] += (0..n).map(|j| hess[i][j] * zcol(j, f2)).sum::<f64>();
                        }
                    }
                }
                let t = dense_solve(a, rhs);
                let want: Vec<f64> = (0..n).map(|i| y0[i] + (0..b).map(|f| zcol(i, f) * t[f]).sum::<f64>()).collect();
                let lm = GaussNewtonModel { s: &s, p_per_y: &h.p_per_y, at: &at, point: &lin };
                let mut out = z();
                let mut scratch = CostToGo::new(n);
                assert!(face_minimize(&lm, &active, &face, newton, &mut scratch, &mut out));
                let tol = if newton { 1e-6 } else { 1e-10 }; // FD Hessian vs exact
                for i in 0..n {
                    assert!((out[i] - want[i]).abs() <= tol, "face {edge:?} {bands:?} newton {newton}: {out:?} vs {want:?}");
                }
            }
        }
    }
}
