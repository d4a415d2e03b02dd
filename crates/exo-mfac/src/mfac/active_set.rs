//! The active-set path of a tick: sequential QP (the Gauss-Newton QPs of eq 26) with each QP
//! solved by a primal active-set method on the chain of constraints, and its active set handed
//! to the polish and KKT certificate. Clarabel solves the QPs when this does not end certified.
//!
//! The constraints of eq 26 in the normalised forces y form a chain: a band per step and a rate
//! limit per edge (step i-1 to step i, the first edge from F_prev). A working set (bands and
//! rate limits held at equality) splits the horizon into runs of steps tied by active rate
//! limits, each free or fixed by one band (or by F_prev), so the QP restricted to it is an
//! unconstrained problem in one parameter per free run; `face_minimize` solves it in O(N).
//! The method is the textbook primal active-set method for a strictly convex QP (Nocedal &
//! Wright, Numerical Optimization, 2nd ed., Algorithm 16.3): from a feasible point, step to the
//! working set's minimiser or to the first blocking constraint (which joins the working set);
//! at a minimiser, drop the constraint with the most wrongly signed multiplier (from the node
//! equations along each run), or stop. Working sets stay linearly independent (one fixing per
//! run), so the multipliers are unique.

// `!(x > 0.0)` is true for NaN: the negated comparisons below reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![allow(clippy::needless_range_loop)]

use super::Mfac;
use super::face::face_minimize;
use super::model::{GaussNewtonModel, Model};

/// Sequential-QP iterations (re-linearisations) before Clarabel takes over.
const MAX_SQP: usize = 4;
/// Moves below this (normalised force, about 2e-12 N at F_max = 180 N) do not block.
const EPS_DIR: f64 = 1e-14;
/// A constraint is active at the starting point within this (normalised).
const EPS_ACTIVE: f64 = 1e-12;

/// A change of the working set.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Change {
    None,
    /// The upper / lower band of step i.
    Up(usize),
    Lw(usize),
    /// The rate limit into step i, rising (+1) or falling (-1).
    Edge(usize, i8),
}

/// The active-set method's state (its working set is the active set of the face workspace).
pub(super) struct ActiveSetWorkspace {
    /// Linearisation point of the current QP (normalised forces).
    pub(super) lin_point: Vec<f64>,
    /// The method's current feasible point (normalised forces).
    pub(super) x: Vec<f64>,
    /// Forward reachable bounds of each step from F_prev (normalised).
    reach_lo: Vec<f64>,
    reach_hi: Vec<f64>,
    /// Iterations this tick (each one O(N) face solve).
    pub(super) iterations: u32,
}

impl ActiveSetWorkspace {
    pub(super) fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self { lin_point: z(), x: z(), reach_lo: z(), reach_hi: z(), iterations: 0 }
    }
}

impl Mfac {
    /// The active-set path: up to `MAX_SQP` Gauss-Newton QPs solved by the active-set method,
    /// each followed by the polish and certificate. True when certified (the iterate holds the
    /// answer); the iterate (the first linearisation point) is unchanged otherwise.
    ///
    /// The first QP is linearised at the feasible point nearest to the iterate, and starts from
    /// the minimiser of its model without constraints, projected onto the constraints along the
    /// chain, with the constraints active there as the working set: it already has most of the
    /// optimum's structure (the ramp from F_prev at the rate limit, the steps held at a band),
    /// so the method needs about one or two changes of the working set (benches/README.md).
    pub(super) fn active_set_sqp(&mut self, m: &Model, f_prev: f64) -> bool {
        self.active_set.x.copy_from_slice(&self.iterate.y);
        if !self.feasible_start(f_prev) {
            return false;
        }
        // First working set: the constraints active where the minimiser of the unconstrained
        // Gauss-Newton model at the start meets the constraints (projected along the chain).
        {
            let ws = &mut self.active_set;
            ws.lin_point.copy_from_slice(&ws.x);
            self.lin.linearise_at(&self.settings, m, &self.horizon, &ws.lin_point);
            let active = &mut self.faces.active;
            active.rate.fill(0);
            active.upper.fill(false);
            active.lower.fill(false);
        }
        let s = &self.settings;
        let fw = &mut self.faces;
        if !fw.face.set(s, &fw.active, &self.horizon, f_prev) {
            return false;
        }
        {
            let ws = &mut self.active_set;
            let lm = GaussNewtonModel { s, p_per_y: &self.horizon.p_per_y, at: &self.lin, point: &ws.lin_point };
            if !face_minimize(&lm, &fw.active, &fw.face, false, &mut fw.cost_to_go, &mut fw.minimiser) {
                return false;
            }
            ws.x.copy_from_slice(&fw.minimiser);
        }
        self.feasible_start(f_prev) && self.sqp(m, f_prev, false)
    }

    /// Up to `MAX_SQP` Gauss-Newton QPs from the feasible point `x` on the working set, each
    /// solved by the active-set method and followed by the polish and certificate; the first
    /// QP is linearised at `x` if `relinearize`, else at `lin_point` (model set).
    fn sqp(&mut self, m: &Model, f_prev: f64, relinearize: bool) -> bool {
        for round in 0..MAX_SQP {
            if round > 0 || relinearize {
                let ws = &mut self.active_set;
                ws.lin_point.copy_from_slice(&ws.x);
                self.lin.linearise_at(&self.settings, m, &self.horizon, &ws.lin_point);
            }
            if !self.active_set_qp(f_prev) {
                return false;
            }
            self.faces.start.copy_from_slice(&self.active_set.x);
            if self.polish_face(m, f_prev, f64::INFINITY) {
                return true;
            }
        }
        false
    }

    /// `x`: the feasible point nearest (step by step, backwards) to `x`, through the forward
    /// reachable bounds from F_prev; the working set: the constraints active there, with at
    /// most one fixing per run. False if the chain is infeasible.
    pub(super) fn feasible_start(&mut self, f_prev: f64) -> bool {
        let s = &self.settings;
        let n = s.horizon;
        let fs = s.f_max;
        let d = s.df_max / fs;
        let anchor = f_prev / fs;
        let h = &self.horizon;
        let ws = &mut self.active_set;
        let active = &mut self.faces.active;
        let (mut rl, mut rh) = (anchor, anchor);
        for i in 0..n {
            rl = (rl - d).max(h.y_lo[i]);
            rh = (rh + d).min(h.y_hi[i]);
            if !(rl <= rh) {
                return false;
            }
            ws.reach_lo[i] = rl;
            ws.reach_hi[i] = rh;
        }
        for i in (0..n).rev() {
            let (mut l, mut hh) = (ws.reach_lo[i], ws.reach_hi[i]);
            if i + 1 < n {
                l = l.max(ws.x[i + 1] - d);
                hh = hh.min(ws.x[i + 1] + d);
            }
            ws.x[i] = ws.x[i].max(l).min(hh);
        }
        let mut prev = anchor;
        let mut fixed = false;
        for i in 0..n {
            let dx = ws.x[i] - prev;
            active.rate[i] = if dx >= d - EPS_ACTIVE {
                1
            } else if dx <= -d + EPS_ACTIVE {
                -1
            } else {
                0
            };
            if active.rate[i] == 0 || i == 0 {
                fixed = active.rate[i] != 0;
            }
            let (hi, lo) = (h.y_hi[i], h.y_lo[i]);
            active.upper[i] = !fixed && ws.x[i] >= hi - EPS_ACTIVE;
            active.lower[i] = !fixed && ws.x[i] <= lo + EPS_ACTIVE;
            fixed |= active.upper[i] || active.lower[i];
            prev = ws.x[i];
        }
        ws.x.iter().all(|x| x.is_finite())
    }

    /// The primal active-set method for the Gauss-Newton QP linearised at `lin_point` (model in
    /// `self.lin`), from the feasible point `x` on the (independent) working set in
    /// `self.faces.active`. True when `x` is the QP's minimiser and the working set its active
    /// set; false at the iteration cap (4N + 8; cycling on degenerate ties) or on a numerical
    /// failure.
    pub(super) fn active_set_qp(&mut self, f_prev: f64) -> bool {
        let n = self.settings.horizon;
        let fs = self.settings.f_max;
        let d = self.settings.df_max / fs;
        let anchor = f_prev / fs;
        for _ in 0..4 * n + 8 {
            let s = &self.settings;
            let h = &self.horizon;
            let ws = &mut self.active_set;
            let fw = &mut self.faces;
            ws.iterations += 1;
            if !fw.face.set(s, &fw.active, h, f_prev) {
                return false;
            }
            let lm = GaussNewtonModel { s, p_per_y: &h.p_per_y, at: &self.lin, point: &ws.lin_point };
            if !face_minimize(&lm, &fw.active, &fw.face, false, &mut fw.cost_to_go, &mut fw.minimiser) {
                return false;
            }
            let active = &mut fw.active;
            let xs = &fw.minimiser;
            // Ratio test: the first constraint outside the working set hit on the way to xs.
            let mut alpha = 1.0;
            let mut block = Change::None;
            let (mut p_prev, mut x_prev) = (0.0, anchor);
            for i in 0..n {
                let x = ws.x[i];
                let p = xs[i] - x;
                if !active.upper[i] && !active.lower[i] {
                    if p > EPS_DIR {
                        let a = (h.y_hi[i] - x).max(0.0) / p;
                        if a < alpha {
                            (alpha, block) = (a, Change::Up(i));
                        }
                    } else if p < -EPS_DIR {
                        let a = (h.y_lo[i] - x).min(0.0) / p;
                        if a < alpha {
                            (alpha, block) = (a, Change::Lw(i));
                        }
                    }
                }
                if active.rate[i] == 0 {
                    let (dp, dx) = (p - p_prev, x - x_prev);
                    if dp > EPS_DIR {
                        let a = (d - dx).max(0.0) / dp;
                        if a < alpha {
                            (alpha, block) = (a, Change::Edge(i, 1));
                        }
                    } else if dp < -EPS_DIR {
                        let a = (-d - dx).min(0.0) / dp;
                        if a < alpha {
                            (alpha, block) = (a, Change::Edge(i, -1));
                        }
                    }
                }
                (p_prev, x_prev) = (p, x);
            }
            if block != Change::None {
                for i in 0..n {
                    ws.x[i] += alpha * (xs[i] - ws.x[i]);
                }
                let both = |i: usize| h.force_hi[i] - h.force_lo[i] <= 1e-12 * fs;
                match block {
                    Change::Up(i) | Change::Lw(i) if both(i) => (active.upper[i], active.lower[i]) = (true, true),
                    Change::Up(i) => active.upper[i] = true,
                    Change::Lw(i) => active.lower[i] = true,
                    Change::Edge(i, sign) => active.rate[i] = sign,
                    Change::None => {}
                }
                continue;
            }
            ws.x.copy_from_slice(xs);
            // At the working set's minimiser: multipliers from the node equations
            // grad_i + b_i + e_i - e_(i+1) = 0 along each run (b: band, e: signed rate limit
            // into step i), unique for an independent working set.
            let grad = &mut self.kkt.gradient;
            lm.gradient(&ws.x, grad);
            let gscale = grad.iter().fold(0.0_f64, |a, g| a.max(g.abs()));
            let mut worst = 1e-9 * gscale + 1e-15;
            let mut drop = Change::None;
            let edge_check = |i: usize, e: f64, worst: &mut f64, drop: &mut Change| {
                let viol = if active.rate[i] > 0 { -e } else { e };
                if viol > *worst {
                    (*worst, *drop) = (viol, Change::Edge(i, 0));
                }
            };
            let mut i_end = n;
            while i_end > 0 {
                let mut i_start = i_end - 1;
                while i_start > 0 && active.rate[i_start] != 0 {
                    i_start -= 1;
                }
                let anchored = i_start == 0 && active.rate[0] != 0;
                let mut bands = (i_start..i_end).filter(|&i| active.upper[i] || active.lower[i]);
                let band = bands.next();
                if (anchored && band.is_some()) || bands.next().is_some() {
                    return false; // a dependent working set: not produced by this method
                }
                // From the run's end back to its band (or its start): e_i = e_(i+1) - grad_i.
                let mut e_back = 0.0;
                let lowest = band.map_or(i_start, |f| f + 1);
                for i in (lowest..i_end).rev() {
                    e_back -= grad[i];
                    if i > i_start || anchored {
                        edge_check(i, e_back, &mut worst, &mut drop);
                    }
                }
                if let Some(f) = band {
                    // From the run's start (no rate limit into it) forward to the band.
                    let mut e_fwd = 0.0;
                    for i in i_start..f {
                        e_fwd += grad[i];
                        edge_check(i + 1, e_fwd, &mut worst, &mut drop);
                    }
                    let b = e_back - e_fwd - grad[f];
                    let viol = match (active.upper[f], active.lower[f]) {
                        (true, false) => -b,
                        (false, true) => b,
                        _ => 0.0,
                    };
                    if viol > worst {
                        (worst, drop) = (viol, Change::Up(f));
                    }
                }
                i_end = i_start;
            }
            match drop {
                Change::None => return true,
                Change::Up(f) | Change::Lw(f) => (active.upper[f], active.lower[f]) = (false, false),
                Change::Edge(i, _) => active.rate[i] = 0,
            }
        }
        false
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use exo_core::fatigue::FatigueMode;

    use super::*;
    use crate::mfac::polish::violation;
    use crate::mfac::tests::fixture;

    /// The active-set method solves the same Gauss-Newton QP as Clarabel: on random fatigue
    /// and recovery horizons, linearised at a random feasible point, its minimiser is feasible,
    /// its QP objective is not above Clarabel's (which stops at its 1e-8 tolerance), and the
    /// two agree to Clarabel's accuracy.
    #[test]
    fn active_set_qp_matches_clarabel_on_the_same_qp() {
        let n = 12;
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        for case in 0..60 {
            let mut m = fixture(n);
            let fs = m.settings.f_max;
            let recovery = case % 4 == 3;
            let model = if recovery {
                m.horizon.fatigue_rate.fill(0.0);
                Model { mode: FatigueMode::Recovery, v_c: 0.8 * rnd(), r_e: 1.0 }
            } else {
                let r_e = 80.0 + 100.0 * rnd();
                for i in 0..n {
                    m.horizon.fatigue_rate[i] = m.horizon.torque[i] * m.settings.dt / (r_e * m.settings.fatigue.c_f());
                }
                Model { mode: FatigueMode::Fatigue, v_c: 0.95 * rnd(), r_e }
            };
            let f_prev = 5.0 + 170.0 * rnd();
            let h = &mut m.horizon;
            for i in 0..n {
                h.y_lo[i] = h.force_lo[i] / fs;
                h.y_hi[i] = h.force_hi[i] / fs;
                m.iterate.y[i] = (5.0 + 170.0 * rnd()).max(h.force_lo[i]).min(h.force_hi[i]) / fs;
            }
            m.active_set.x.copy_from_slice(&m.iterate.y);
            if !m.feasible_start(f_prev) {
                continue;
            }
            m.active_set.lin_point.copy_from_slice(&m.active_set.x);
            let s = m.settings.clone();
            m.lin.linearise_at(&s, &model, &m.horizon, &m.active_set.lin_point);
            assert!(m.active_set_qp(f_prev), "case {case}");
            let x_as = m.active_set.x.clone();
            // Clarabel on the QP linearised at the same point.
            m.iterate.y.copy_from_slice(&m.active_set.lin_point);
            assert!(m.qp.set_bounds(&s, &m.horizon, f_prev));
            m.linearize(&model);
            assert_eq!(m.qp.run(0), Some(true), "case {case}");
            let x_cl = m.qp.solution_x()[..n].to_vec();
            let lm = GaussNewtonModel { s: &s, p_per_y: &m.horizon.p_per_y, at: &m.lin, point: &m.active_set.lin_point };
            let objective = |x: &[f64]| {
                let mut dz = 0.0;
                (0..n).fold(0.0, |acc, i| {
                    dz += lm.at.jac_col[i] * (x[i] - lm.point[i]);
                    let r = lm.at.k[i] - lm.at.jac_row[i] * dz;
                    acc + s.w_r * s.w * r * r + (1.0 - s.w_r) * s.w * (lm.p_per_y[i] * x[i]).powi(2)
                })
            };
            let d = s.df_max / fs;
            let h = &m.horizon;
            assert!(violation(&x_as, &h.y_lo, &h.y_hi, d, f_prev / fs) <= 1e-12, "case {case}: infeasible {x_as:?}");
            let (j_as, j_cl) = (objective(&x_as), objective(&x_cl));
            assert!(j_as <= j_cl * (1.0 + 1e-9), "case {case}: QP objective {j_as} vs Clarabel {j_cl}");
            // Clarabel's point is off by its tolerance along flat directions of the QP (mN).
            for i in 0..n {
                assert!((x_as[i] - x_cl[i]).abs() * fs < 1e-2, "case {case} step {i}: {x_as:?} vs {x_cl:?}");
            }
            checked += 1;
        }
        assert!(checked >= 50, "{checked}");
    }
}
