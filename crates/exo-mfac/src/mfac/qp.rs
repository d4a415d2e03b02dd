//! The Gauss-Newton QP of eq 26 for Clarabel: built once, updated in place each iteration.
//!
//! The QP `min sum_i w_r W (k_i - u_i (z_i - z0_i))^2 + (1 - w_r) W (F_max y_i / g_i)^2` over
//! the bands and rate limits (the Gauss-Newton model of the `model` module, with
//! `z_i = sum_(j<=i) w_j y_j`) is set up in [`QpWorkspace::new`] with presolve off and the
//! cumulative sums z as QP variables (one equality row each), so that Clarabel's KKT system
//! stays banded. Variables `[y; z-hat]` (z scaled so its curvature matches y's); rows
//! `[0, n)` the zero cone `z_j - z_(j-1) - omega_j y_j = 0`, then the nonnegative cone
//! (`Ax + s = b`, `s >= 0`): `y <= hi`, `-y <= -lo`, `y_j - y_(j-1) <= dF`,
//! `y_(j-1) - y_j <= dF` (normalised, the first rate rows from F_prev). Each QP updates `P`, `q`,
//! `A` (the omega entries) and `b` in place; nothing is allocated after construction.

// Parallel horizon arrays read best with an index.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::MfacError;
use super::face::ActiveSet;
use super::model::{Linearisation, TickHorizon};
use crate::settings::MfacSettings;

/// Clarabel and the QP data it is updated with.
pub(super) struct QpWorkspace {
    /// Clarabel without and with iterative refinement (the second is the retry).
    solvers: [DefaultSolver<f64>; 2],
    /// Which solver holds the last QP solution.
    solved_by: usize,
    /// Index in `a_values` of the `-omega_j` entry of column j.
    omega_entries: Vec<usize>,
    /// Diagonal of P over `[y; z-hat]`.
    p_diag: Vec<f64>,
    /// Linear cost over `[y; z-hat]`.
    q: Vec<f64>,
    /// Nonzeros of A, column by column.
    a_values: Vec<f64>,
    /// Right-hand sides of the rows.
    b: Vec<f64>,
    /// The retry solver's `b` is not this tick's yet.
    retry_b_stale: bool,
    /// Interior-point iterations summed over this tick's solves.
    pub(super) iterations: u32,
}

impl QpWorkspace {
    /// Build both solvers over the QP's fixed structure.
    pub(super) fn new(settings: &MfacSettings) -> Result<Self, MfacError> {
        let n = settings.horizon;
        // P: diagonal over [y; z].
        let p_mat = CscMatrix::new(2 * n, 2 * n, (0..=2 * n).collect(), (0..2 * n).collect(), vec![1.0; 2 * n]);
        // A: rows [0, n) zero cone z_j - z_(j-1) - omega_j y_j = 0; then y <= hi, -y <= -lo,
        // y_j - y_(j-1) <= df, y_(j-1) - y_j <= df (nonnegative cone, Ax + s = b, s >= 0).
        let m = 5 * n;
        let mut colptr = Vec::with_capacity(2 * n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        let mut omega_entries = Vec::with_capacity(n);
        colptr.push(0);
        for j in 0..n {
            omega_entries.push(rowval.len());
            let mut entry = |r: usize, v: f64| {
                rowval.push(r);
                nzval.push(v);
            };
            entry(j, -1.0);
            entry(n + j, 1.0);
            entry(2 * n + j, -1.0);
            entry(3 * n + j, 1.0);
            if j + 1 < n {
                entry(3 * n + j + 1, -1.0);
            }
            entry(4 * n + j, -1.0);
            if j + 1 < n {
                entry(4 * n + j + 1, 1.0);
            }
            colptr.push(rowval.len());
        }
        for j in 0..n {
            rowval.push(j);
            nzval.push(1.0);
            if j + 1 < n {
                rowval.push(j + 1);
                nzval.push(-1.0);
            }
            colptr.push(rowval.len());
        }
        let a_values = nzval.clone();
        let a_mat = CscMatrix::new(m, 2 * n, colptr, rowval, nzval);
        let mut b = vec![0.0; m];
        for j in 0..n {
            b[n + j] = 1.0;
            b[3 * n + j] = 1.0;
            b[4 * n + j] = 1.0;
        }
        let q = vec![0.0; 2 * n];
        let cones = [SupportedConeT::ZeroConeT(n), SupportedConeT::NonnegativeConeT(4 * n)];
        // Two solvers over the same data: without iterative refinement (fast; the polish makes
        // the QP's last digits irrelevant) and with it, retried when the fast one fails.
        let build = |refine: bool| -> Result<DefaultSolver<f64>, MfacError> {
            let tol = settings.qp_tolerance;
            let clarabel_settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .max_iter(settings.qp_max_iter)
                .tol_gap_abs(tol)
                .tol_gap_rel(tol)
                .tol_feas(tol)
                .iterative_refinement_enable(refine)
                .build()
                .map_err(|e| MfacError::Solver { reason: e.to_string() })?;
            let solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, clarabel_settings)
                .map_err(|e| MfacError::Solver { reason: e.to_string() })?;
            if solver.is_data_update_allowed() {
                Ok(solver)
            } else {
                Err(MfacError::Solver { reason: "in-place data updates are not allowed".into() })
            }
        };
        let solvers = [build(false)?, build(true)?];
        Ok(Self {
            solvers,
            solved_by: 0,
            omega_entries,
            p_diag: vec![1.0; 2 * n],
            q,
            a_values,
            b,
            retry_b_stale: true,
            iterations: 0,
        })
    }

    /// This tick's b (bands of `h` and rate rows from `f_prev`, fixed over the Gauss-Newton
    /// iterations), loaded into the first solver.
    pub(super) fn set_bounds(&mut self, s: &MfacSettings, h: &TickHorizon, f_prev: f64) -> bool {
        let n = s.horizon;
        let fs = s.f_max;
        let df = s.df_max / fs;
        for i in 0..n {
            self.b[i] = 0.0;
            self.b[n + i] = h.force_hi[i] / fs;
            self.b[2 * n + i] = -h.force_lo[i] / fs;
            self.b[3 * n + i] = df;
            self.b[4 * n + i] = df;
        }
        self.b[3 * n] += f_prev / fs;
        self.b[4 * n] -= f_prev / fs;
        self.retry_b_stale = true;
        self.solvers[0].update_b(&self.b).is_ok()
    }

    /// P, q and A of the Gauss-Newton QP at the normalised forces `y`, from the model there
    /// (`lin`: V and the Jacobian factors) and the gains `force_gain`.
    pub(super) fn load_gauss_newton(&mut self, s: &MfacSettings, force_gain: &[f64], lin: &Linearisation, y: &[f64]) {
        let n = s.horizon;
        let fs = s.f_max;
        let (w_r, w) = (s.w_r, s.w);
        let (ve, u, wv) = (&lin.fatigue, &lin.jac_row, &lin.jac_col);
        // Scale z-hat = z / s_z so its curvature matches the y block's: keeps the KKT system
        // well conditioned (the raw z curvature is ~1e-9 of the y curvature).
        let mut py_max = 0.0_f64;
        let mut uw_max = 0.0_f64;
        let mut w_max = 0.0_f64;
        for i in 0..n {
            let gy = fs / force_gain[i];
            py_max = py_max.max(2.0 * (1.0 - w_r) * w * gy * gy);
            uw_max = uw_max.max(2.0 * w_r * w * u[i] * u[i]);
            w_max = w_max.max(wv[i].abs());
        }
        let mut s_z = if uw_max > 0.0 && py_max > 0.0 { (py_max / uw_max).sqrt() } else { 1.0 };
        if w_max > 0.0 && !(s_z.is_finite() && s_z > 0.0) {
            s_z = 1.0;
        }
        let mut z0 = 0.0;
        let mut sigma = 0.0_f64;
        for i in 0..n {
            z0 += wv[i] * y[i];
            let k = 1.0 / (s.v_m - ve[i]);
            let c = k + u[i] * z0;
            let us = u[i] * s_z;
            let gy = fs / force_gain[i];
            self.p_diag[i] = 2.0 * (1.0 - w_r) * w * gy * gy;
            self.q[i] = 0.0;
            self.p_diag[n + i] = 2.0 * w_r * w * us * us;
            self.q[n + i] = -2.0 * w_r * w * c * us;
            self.a_values[self.omega_entries[i]] = -wv[i] / s_z;
            sigma = sigma.max(self.p_diag[i]).max(self.p_diag[n + i]);
        }
        // Scale the objective so its curvature is O(1): the argmin is unchanged.
        if sigma > 0.0 && sigma.is_finite() {
            let inv = 1.0 / sigma;
            for x in self.p_diag.iter_mut().chain(self.q.iter_mut()) {
                *x *= inv;
            }
        }
    }

    /// Load the QP data into solver `which` and solve: `Some(true)` solved (possibly to reduced
    /// accuracy), `Some(false)` infeasible, `None` failed.
    pub(super) fn run(&mut self, which: usize) -> Option<bool> {
        let solver = &mut self.solvers[which];
        if solver.update_P(&self.p_diag).is_err()
            || solver.update_q(&self.q).is_err()
            || solver.update_A(&self.a_values).is_err()
        {
            return None;
        }
        solver.solve();
        self.solved_by = which;
        self.iterations += solver.solution.iterations;
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Some(true),
            SolverStatus::PrimalInfeasible
            | SolverStatus::AlmostPrimalInfeasible
            | SolverStatus::DualInfeasible
            | SolverStatus::AlmostDualInfeasible => Some(false),
            _ => None,
        }
    }

    /// [`run`](Self::run) the fast solver, and when it fails, the one with iterative
    /// refinement on the same data.
    pub(super) fn solve(&mut self) -> Option<bool> {
        let status = self.run(0);
        if status.is_some() {
            return status;
        }
        if self.retry_b_stale {
            if self.solvers[1].update_b(&self.b).is_err() {
                return None;
            }
            self.retry_b_stale = false;
        }
        self.run(1)
    }

    /// The variables of the last solution (`[y; z-hat]`).
    pub(super) fn solution_x(&self) -> &[f64] {
        &self.solvers[self.solved_by].solution.x
    }

    /// The active set of the last solution (a constraint is active where its slack is below its
    /// multiplier: the interior-point complementarity `s z = mu`) and its forces as `start`.
    /// False if both rate limits of an edge are active.
    pub(super) fn read_active_set(&self, n: usize, active: &mut ActiveSet, start: &mut [f64]) -> bool {
        let sol = &self.solvers[self.solved_by].solution;
        let act = |row: usize| sol.s[row] <= sol.z[row];
        for i in 0..n {
            active.upper[i] = act(n + i);
            active.lower[i] = act(2 * n + i);
            active.rate[i] = match (act(3 * n + i), act(4 * n + i)) {
                (true, false) => 1,
                (false, true) => -1,
                (false, false) => 0,
                (true, true) => return false,
            };
            start[i] = sol.x[i];
        }
        true
    }
}
