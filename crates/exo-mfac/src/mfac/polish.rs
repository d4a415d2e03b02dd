//! The active-face polish and the KKT certificate of eq 26.
//!
//! Given an active set, Newton's method on its face (exact Hessian of J, one O(N) face solve
//! per step, [`face_minimize`]) converges quadratically to the face optimum. The point is
//! accepted only if it satisfies the KKT conditions of the NLP of eq 26 itself ([`KktCheck`]):
//! primal feasibility of every constraint (bands, rate limits from F_prev), and multipliers of
//! the right signs for the active ones, computed exactly by a sweep along the chain, with
//! interval arithmetic where they are not unique. Accepted points are KKT points of eq 26 to
//! rounding error, tighter than IPOPT's `tol = 1e-10`, and flagged `certified`; since J is
//! convex on the feasible set (see the `model` module), they are its minimum.
//!
//! The active set comes from the previous tick ([`Mfac::polish_warm`]), from the active-set
//! method (the `active_set` module) or from Clarabel's solution ([`Mfac::polish_qp`]).

// `!(x > 0.0)` is true for NaN: the negated comparisons below reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Parallel horizon arrays read best with an index.
#![allow(clippy::needless_range_loop)]

use super::Mfac;
use super::face::{ActiveSet, Face, face_minimize};
use super::model::{GaussNewtonModel, Model};

/// A warm face whose first Newton iterate violates a constraint by more than this (normalised
/// force, 0.18 N at F_max = 180 N) is given up without iterating further: Newton from the
/// previous horizon is within about the square of the start's error of the face optimum, so
/// such a face would not certify. Speed only: the certificate decides.
const WARM_REJECT: f64 = 1e-3;

/// Newton on a face stops after a step of at most this, N: it converges quadratically, so the
/// point it returns is then within about the square of that (in normalised units, ~1e-19) of the
/// face optimum, i.e. at rounding error; the certificate checks it.
const POLISH_STEP: f64 = 1e-7;

/// The KKT conditions of eq 26 at a point, and their scratch.
pub(super) struct KktCheck {
    /// The gradient of J (or of the QP's model) at the point checked.
    pub(super) gradient: Vec<f64>,
}

impl KktCheck {
    pub(super) fn new(n: usize) -> Self {
        Self { gradient: vec![0.0; n] }
    }

    /// Primal feasibility of the normalised forces `y` to `1e-11`: each within its band
    /// (`y_lo`, `y_hi`) and within `d` of the previous one, from `anchor`.
    pub(super) fn primal_feasible(y: &[f64], y_lo: &[f64], y_hi: &[f64], d: f64, anchor: f64) -> bool {
        let eps_p = 1e-11;
        let mut prev = anchor;
        for i in 0..y.len() {
            let yi = y[i];
            if !(yi <= y_hi[i] + eps_p && yi >= y_lo[i] - eps_p && (yi - prev).abs() <= d + eps_p) {
                return false;
            }
            prev = yi;
        }
        true
    }

    /// Whether the constraints of `active` (runs in `face`) have multipliers of the right signs
    /// for the gradient in `self.gradient`, to `rel` of its largest entry. Node equation:
    /// grad_i + b_i + e_i - e_(i+1) = 0 (b: band multiplier, e: signed multiplier of the rate
    /// limit into step i); each run is swept from its end with intervals, since the
    /// multipliers need not be unique.
    pub(super) fn multipliers_exist(&self, active: &ActiveSet, face: &Face, n: usize, rel: f64) -> bool {
        let grad = &self.gradient;
        let gscale = grad[..n].iter().fold(0.0_f64, |a, g| a.max(g.abs()));
        let eps = rel * gscale + 1e-14;
        let inf = f64::INFINITY;
        let mut i_end = n;
        while i_end > 0 {
            let c = face.run[i_end - 1];
            let mut i_start = i_end - 1;
            while i_start > 0 && face.run[i_start - 1] == c {
                i_start -= 1;
            }
            let anchored = i_start == 0 && active.rate[0] != 0;
            let (mut lo, mut hi) = (0.0, 0.0);
            for i in (i_start..i_end).rev() {
                let (blo, bhi) = match (active.upper[i], active.lower[i]) {
                    (true, true) => (-inf, inf),
                    (true, false) => (0.0, inf),
                    (false, true) => (-inf, 0.0),
                    (false, false) => (0.0, 0.0),
                };
                let gi = grad[i];
                let (nlo, nhi) = (lo - gi - bhi - eps, hi - gi - blo + eps);
                if i > i_start || anchored {
                    let (slo, shi) = if active.rate[i] > 0 { (0.0, inf) } else { (-inf, 0.0) };
                    lo = nlo.max(slo);
                    hi = nhi.min(shi);
                    if lo > hi {
                        return false;
                    }
                } else if !(nlo <= 0.0 && 0.0 <= nhi) {
                    return false;
                }
            }
            i_end = i_start;
        }
        true
    }
}

/// The largest violation of a band (`lo`, `hi`) or rate limit (`d`) by `y` from `anchor`, all
/// normalised.
pub(super) fn violation(y: &[f64], lo: &[f64], hi: &[f64], d: f64, anchor: f64) -> f64 {
    let mut prev = anchor;
    let mut worst = 0.0_f64;
    for i in 0..y.len() {
        worst = worst.max(y[i] - hi[i]).max(lo[i] - y[i]).max((y[i] - prev).abs() - d);
        prev = y[i];
    }
    worst
}

impl Mfac {
    /// The active-set polish of the last QP solution: its active set (slack below multiplier,
    /// the interior-point complementarity `s z = mu`) and its point as the start.
    pub(super) fn polish_qp(&mut self, m: &Model, f_prev: f64) -> bool {
        let n = self.settings.horizon;
        if !self.qp.read_active_set(n, &mut self.faces.active, &mut self.faces.start) {
            return false;
        }
        self.polish_face(m, f_prev, f64::INFINITY)
    }

    /// The active set of the previous tick as the guess, with the previous horizon shifted by
    /// one step as the start: no QP at all when it is still optimal (steady holds, the last
    /// steps falling to the pretension, ...). Only the set unchanged is tried: a second guess,
    /// the set shifted by one step, rescued about a third of the ticks the first missed, but
    /// cost a whole polish on the others, and the active-set path answers both kinds at about
    /// the price of two polishes (benches/README.md, MFAC).
    pub(super) fn polish_warm(&mut self, m: &Model, f_prev: f64) -> bool {
        let fs = self.settings.f_max;
        let fw = &mut self.faces;
        fw.active.copy_from(&self.warm.active_set);
        let n = self.settings.horizon;
        for i in 0..n {
            fw.start[i] = self.warm.forces[(i + 1).min(n - 1)] / fs;
        }
        self.polish_face(m, f_prev, WARM_REJECT)
    }

    /// Newton on the face of the active set in `self.faces` from its start, then the KKT
    /// certificate. On success the iterate holds a KKT point of eq 26 (to rounding error), the
    /// active set is kept for the next tick, and the result is true; otherwise the iterate is
    /// unchanged. When the first Newton iterate violates a constraint by more than `reject`
    /// (normalised force), the face is given up at once (it would not certify).
    pub(super) fn polish_face(&mut self, m: &Model, f_prev: f64, reject: f64) -> bool {
        let s = &self.settings;
        let fw = &mut self.faces;
        if !fw.face.set(s, &fw.active, &self.horizon, f_prev) {
            return false;
        }
        let n = s.horizon;
        let fs = s.f_max;
        let d = s.df_max / fs;
        let y_anchor = f_prev / fs;
        let h = &self.horizon;
        let trial = &mut self.iterate.trial;
        // Newton on the face: each step minimises the exact second-order model of J at the
        // trial point over the face (O(N) recursion, `face_minimize`), so the iteration
        // converges quadratically.
        trial.copy_from_slice(&fw.start);
        let mut converged = false;
        for it in 0..13 {
            self.lin.linearise_at(s, m, h, trial);
            if converged || it == 12 {
                break; // the model at the polished point serves the certificate
            }
            let lm = GaussNewtonModel { s, p_per_y: &h.p_per_y, at: &self.lin, point: trial };
            if !face_minimize(&lm, &fw.active, &fw.face, true, &mut fw.cost_to_go, &mut fw.minimiser) {
                return false;
            }
            let mut step = 0.0_f64;
            for i in 0..n {
                step = step.max((fw.minimiser[i] - trial[i]).abs());
            }
            trial.copy_from_slice(&fw.minimiser);
            if !step.is_finite() {
                return false;
            }
            if it == 0 && reject.is_finite() && violation(trial, &h.y_lo, &h.y_hi, d, y_anchor) > reject {
                return false;
            }
            converged = step * fs <= POLISH_STEP;
        }
        if !converged {
            return false;
        }
        // Certificate at the polished point: primal feasibility ...
        if !KktCheck::primal_feasible(&trial[..n], &h.y_lo, &h.y_hi, d, y_anchor) {
            return false;
        }
        // ... and dual feasibility: multipliers of the active constraints exist with the right
        // signs.
        self.lin.gradient(s, &h.p_per_y, &mut self.kkt.gradient);
        if !self.kkt.multipliers_exist(&fw.active, &fw.face, n, 1e-8) {
            return false;
        }
        self.iterate.y.copy_from_slice(trial);
        self.warm.active_set.copy_from(&fw.active);
        true
    }
}
