//! The horizon model of one tick (eqs 19-25, 27, 29, 30) in the normalised forces the solver
//! works in, and its derivatives. The plain functions of [`crate::horizon`] do the predictions;
//! this module keeps their buffers and adds the Jacobian and the Gauss-Newton model.
//!
//! # The problem (eqs 19-30)
//!
//! Over the horizon i = 1..N, with the torque `tau_i` predicted by eq 21 (derivatives of eq 23)
//! and `g_i = tau_i / L_a` (eq 30), minimise `J(p) = sum_i w_r W k_i(p)^2 + (1 - w_r) W p_i^2`
//! (eqs 26-29) subject to `0 <= p_i <= p_max`, `F_min <= F_i <= F_max`, `|F_i - F_(i-1)| <=
//! dF_max`, `F_i = p_i g_i`, `F_0 = F_prev`. `k_i = 1 / (V_m - V_i)` (eq 27) where `V_i` follows
//! eq 19 (fatigue, with `E_i = tau_i (1 - p_i) / R_e`, eqs 24-25) or eq 20 (recovery), the
//! branch chosen once per tick from `E_c` against `M_th` ([`Model`]).
//!
//! # Normalised forces and the Jacobian
//!
//! The decision variable is the normalised force `y_i = F_i / F_max`, so every constraint is a
//! bound (`p` and `F` bounds merge into one band per step, since `g_i > 0`: [`TickHorizon`]) or
//! a difference with fixed coefficients, and `p_i = y_i F_max / g_i`. In fatigue mode
//! `1 - V_i = (1 - V_c) prod_(j<=i) (1 - a_j)` with `a_j = beta_j (1 - p_j)`,
//! `beta_j = tau_j dt / (R_e C_F)`, so the Jacobian of k is lower-triangular and separable:
//! `dk_i/dy_j = -u_i w_j` (j <= i), `u_i = k_i^2 (1 - V_i)`, `w_j = beta_j F_max / ((1 - a_j)
//! g_j)` ([`Linearisation`]). Each factor `1 - a_j` is linear in y_j, which makes the Hessian of
//! k_i `u_i ((2 k_i (1 - V_i) - 1) w w^T + diag(w^2))` over steps j <= i, positive
//! semidefinite: J is convex on the feasible set, and a KKT point is its minimum.
//!
//! # The Gauss-Newton model
//!
//! k linearised at a point `lin` gives the quadratic model ([`GaussNewtonModel`])
//! `m(y) = sum_i w_r W (k_i - u_i dz_i)^2 + (1 - w_r) W (F_max y_i / g_i)^2`,
//! `dz_i = sum_(j<=i) w_j (y_j - lin_j)`: the QP of each Gauss-Newton step, whose gradient at
//! `lin` is J's.
//!
//! In recovery mode k does not depend on p (`u = w = 0`); the first QP is the exact problem.

// `!(x > 0.0)` is true for NaN: the negated comparisons below reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Parallel horizon arrays read best with an index.
#![allow(clippy::needless_range_loop)]

use exo_core::fatigue::FatigueMode;

use crate::horizon;
use crate::settings::MfacSettings;

/// The fatigue model of the tick, when it can be evaluated: the branch of eqs 19-20, V_c and
/// R_e of eq 25 (1 in recovery, where it is not used).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Model {
    pub(super) mode: FatigueMode,
    pub(super) v_c: f64,
    pub(super) r_e: f64,
}

/// What the tick predicts before any optimisation: the knee torque over the horizon (eq 21),
/// the force per unit assistance (eq 30), the fatigue rate of each step (eqs 19, 24-25) and the
/// band each force must lie in (eq 26).
pub(super) struct TickHorizon {
    /// Predicted knee torque `tau_i` (eq 21), N*m.
    pub(super) torque: Vec<f64>,
    /// Force per unit assistance `g_i = tau_i / L_a` (eq 30), N.
    pub(super) force_gain: Vec<f64>,
    /// `dp_i / dy_i = F_max / g_i`.
    pub(super) p_per_y: Vec<f64>,
    /// `beta_i = tau_i dt / (R_e C_F)` in fatigue mode (`a_i = beta_i (1 - p_i)`), 0 in recovery.
    pub(super) fatigue_rate: Vec<f64>,
    /// Lower end of each step's band, N (F_min).
    pub(super) force_lo: Vec<f64>,
    /// Upper end of each step's band, N (`min(F_max, p_max g_i)`).
    pub(super) force_hi: Vec<f64>,
    /// The bands in normalised force, `force_lo / F_max`, `force_hi / F_max`.
    pub(super) y_lo: Vec<f64>,
    pub(super) y_hi: Vec<f64>,
}

impl TickHorizon {
    pub(super) fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self {
            torque: z(),
            force_gain: z(),
            p_per_y: z(),
            fatigue_rate: z(),
            force_lo: z(),
            force_hi: z(),
            y_lo: z(),
            y_hi: z(),
        }
    }

    /// No horizon for this tick: no torque, p = 0, the band collapsed to F_min.
    pub(super) fn clear(&mut self, f_min: f64) {
        self.torque.fill(0.0);
        self.force_gain.fill(0.0);
        self.force_lo.fill(f_min);
        self.force_hi.fill(f_min);
    }

    /// The torque over the horizon from the logged window (eqs 21-23; `window` holds
    /// `history_len` finite samples, the current torque last). False if it is not finite.
    pub(super) fn predict_torque(&mut self, s: &MfacSettings, window: &[f64]) -> bool {
        let (tau_dot, tau_ddot) =
            horizon::torque_derivatives(window, s.dt, s.taylor_order, s.tau_dot_clip, s.tau_ddot_clip);
        let tau_c = window[window.len() - 1];
        horizon::predict_torque(tau_c, tau_dot, tau_ddot, s.dt, s.taylor_order, &mut self.torque);
        self.torque.iter().all(|t| t.is_finite())
    }

    /// Gains (eq 30) at moment arm `la` and the bands; true if the predicted torque is too
    /// small for `F >= F_min` within `p <= p_max` at some step (low torque).
    pub(super) fn set_gains_and_bands(&mut self, s: &MfacSettings, la: f64) -> bool {
        horizon::force_gain(&self.torque, la, &mut self.force_gain);
        self.set_p_per_y(s);
        let mut low_torque = false;
        for i in 0..s.horizon {
            self.force_lo[i] = s.f_min;
            self.force_hi[i] = s.f_max.min(s.p_max * self.force_gain[i]);
            low_torque |= !(self.force_hi[i] >= s.f_min);
        }
        low_torque
    }

    /// `p_per_y_i = F_max / g_i` from the gains.
    pub(super) fn set_p_per_y(&mut self, s: &MfacSettings) {
        let fs = s.f_max;
        for (gy, &g) in self.p_per_y.iter_mut().zip(&self.force_gain) {
            *gy = fs / g;
        }
    }

    /// `beta_i` of eqs 19 and 24 with the virtual moment arm `r_e` (eq 25).
    pub(super) fn set_fatigue_rate(&mut self, s: &MfacSettings, r_e: f64) {
        let c = s.dt / (r_e * s.fatigue.c_f());
        for i in 0..s.horizon {
            self.fatigue_rate[i] = self.torque[i] * c;
        }
    }

    /// In fatigue mode: `1 - beta_i > 0` and `V_i(p = 0) < V_m` for every step, so k of eq 27
    /// is finite and positive for every feasible p (V_i decreases in each p_j).
    pub(super) fn fatigue_domain_ok(&self, s: &MfacSettings, v_c: f64) -> bool {
        let mut one_minus_v = 1.0 - v_c;
        for &b in &self.fatigue_rate {
            if !(b < 1.0) {
                return false;
            }
            one_minus_v *= 1.0 - b.max(0.0);
            if !(1.0 - one_minus_v < s.v_m) {
                return false;
            }
        }
        true
    }

    /// Whether the bands can be reached from F_prev within the rate limit (interval
    /// propagation, with a relative slack of 1e-9).
    pub(super) fn reachable(&self, s: &MfacSettings, f_prev: f64) -> bool {
        let (mut r_lo, mut r_hi) = (f_prev, f_prev);
        let slack = 1e-9 * s.f_max;
        for i in 0..s.horizon {
            r_lo = (r_lo - s.df_max).max(self.force_lo[i]);
            r_hi = (r_hi + s.df_max).min(self.force_hi[i]);
            if r_lo > r_hi + slack {
                return false;
            }
        }
        true
    }
}

/// The model at one evaluation point (normalised forces y): p, V, k and the factors of the
/// separable Jacobian of k.
pub(super) struct Linearisation {
    /// Assistance levels `p_i = y_i F_max / g_i`.
    pub(super) assistance: Vec<f64>,
    /// Predicted fatigue index `V_i` (eqs 19-20).
    pub(super) fatigue: Vec<f64>,
    /// `k_i = 1 / (V_m - V_i)` (eq 27).
    pub(super) k: Vec<f64>,
    /// Row factor of the Jacobian, `u_i = k_i^2 (1 - V_i)` (`dk_i/dy_j = -u_i w_j`, j <= i).
    pub(super) jac_row: Vec<f64>,
    /// Column factor of the Jacobian, `w_j = beta_j F_max / ((1 - a_j) g_j)`.
    pub(super) jac_col: Vec<f64>,
}

impl Linearisation {
    pub(super) fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self { assistance: z(), fatigue: z(), k: z(), jac_row: z(), jac_col: z() }
    }

    /// p and V at normalised forces `y`.
    pub(super) fn predict(&mut self, s: &MfacSettings, m: &Model, h: &TickHorizon, y: &[f64]) {
        for ((p, &yi), &gi) in self.assistance.iter_mut().zip(y).zip(&h.p_per_y) {
            *p = yi * gi;
        }
        horizon::predict_fatigue(&s.fatigue, m.mode, m.v_c, &h.torque, &self.assistance, m.r_e, s.dt, &mut self.fatigue);
    }

    /// p, V and J (eq 26) at normalised forces `y`.
    pub(super) fn evaluate(&mut self, s: &MfacSettings, m: &Model, h: &TickHorizon, y: &[f64]) -> f64 {
        self.predict(s, m, h, y);
        horizon::cost(s.v_m, s.w_r, s.w, &self.fatigue, &self.assistance)
    }

    /// k of eq 27 and the separable Jacobian of k in y at the point [`predict`](Self::predict)
    /// evaluated: `dk_i/dy_j = -u_i w_j` (j <= i).
    pub(super) fn jacobian(&mut self, s: &MfacSettings, m: &Model, h: &TickHorizon) {
        let n = s.horizon;
        let (beta, gy, pe, ve) = (&h.fatigue_rate[..n], &h.p_per_y[..n], &self.assistance[..n], &self.fatigue[..n]);
        let (k, u, w) = (&mut self.k[..n], &mut self.jac_row[..n], &mut self.jac_col[..n]);
        for i in 0..n {
            let ki = 1.0 / (s.v_m - ve[i]);
            k[i] = ki;
            match m.mode {
                FatigueMode::Fatigue => {
                    let a = beta[i] * (1.0 - pe[i]);
                    u[i] = ki * ki * (1.0 - ve[i]);
                    w[i] = beta[i] * gy[i] / (1.0 - a);
                }
                FatigueMode::Recovery => {
                    u[i] = 0.0;
                    w[i] = 0.0;
                }
            }
        }
    }

    /// [`predict`](Self::predict) then [`jacobian`](Self::jacobian) at `y`.
    pub(super) fn linearise_at(&mut self, s: &MfacSettings, m: &Model, h: &TickHorizon, y: &[f64]) {
        self.predict(s, m, h, y);
        self.jacobian(s, m, h);
    }

    /// Gradient of J in y at this point:
    /// `-2 w_r W w_j sum_(i>=j) k_i u_i + 2 (1 - w_r) W p_j F_max / g_j`.
    pub(super) fn gradient(&self, s: &MfacSettings, p_per_y: &[f64], out: &mut [f64]) {
        let (pe, k, u, w) = (&self.assistance, &self.k, &self.jac_row, &self.jac_col);
        let mut suffix = 0.0;
        for j in (0..s.horizon).rev() {
            suffix += u[j] * k[j];
            out[j] = -2.0 * s.w_r * s.w * w[j] * suffix + 2.0 * (1.0 - s.w_r) * s.w * pe[j] * p_per_y[j];
        }
    }

    /// `grad J(y) . d` along the normalised step `d`, from this point's p, V and Jacobian.
    pub(super) fn directional_derivative(&self, s: &MfacSettings, force_gain: &[f64], d: &[f64]) -> f64 {
        let (fs, w_r, w) = (s.f_max, s.w_r, s.w);
        let mut cum = 0.0;
        let mut slope = 0.0;
        for i in 0..s.horizon {
            cum += self.jac_col[i] * d[i];
            let k = 1.0 / (s.v_m - self.fatigue[i]);
            let dk = -self.jac_row[i] * cum;
            let dp = fs * d[i] / force_gain[i];
            slope += 2.0 * w_r * w * k * dk + 2.0 * (1.0 - w_r) * w * self.assistance[i] * dp;
        }
        slope
    }
}

/// The Gauss-Newton model of J at the linearisation point `point` (its V, k and Jacobian
/// factors in `at`): `m(y) = sum_i w_r W (k_i - u_i dz_i)^2 + (1 - w_r) W (p_per_y_i y_i)^2`
/// with `dz_i = sum_(j<=i) w_j (y_j - point_j)`.
pub(super) struct GaussNewtonModel<'a> {
    pub(super) s: &'a MfacSettings,
    pub(super) p_per_y: &'a [f64],
    pub(super) at: &'a Linearisation,
    pub(super) point: &'a [f64],
}

impl GaussNewtonModel<'_> {
    /// Gradient of the model at `x`: `-2 w_r W w_j sum_(i>=j) u_i (k_i - u_i dz_i)
    /// + 2 (1 - w_r) W (F_max / g_j)^2 x_j` (equal to J's gradient at the linearisation point).
    pub(super) fn gradient(&self, x: &[f64], out: &mut [f64]) {
        let s = self.s;
        let n = s.horizon;
        let (a_k, a_p) = (s.w_r * s.w, (1.0 - s.w_r) * s.w);
        let (k, u, w, lin) = (&self.at.k, &self.at.jac_row, &self.at.jac_col, self.point);
        let mut dz = 0.0;
        for i in 0..n {
            dz += w[i] * (x[i] - lin[i]);
            out[i] = k[i] - u[i] * dz;
        }
        let mut suffix = 0.0;
        for j in (0..n).rev() {
            suffix += u[j] * out[j];
            out[j] = -2.0 * a_k * w[j] * suffix + 2.0 * a_p * self.p_per_y[j] * self.p_per_y[j] * x[j];
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::mfac::tests::fixture;

    #[test]
    fn jacobian_and_gradient_match_finite_differences() {
        let n = 6;
        let m = fixture(n);
        let model = Model { mode: FatigueMode::Fatigue, v_c: 0.9, r_e: 150.0 };
        let y: Vec<f64> = (0..n).map(|i| 0.2 + 0.05 * i as f64).collect();
        let s = m.settings.clone();
        let h = &m.horizon;
        let mut at = Linearisation::new(n);
        let mut grad = vec![0.0; n];
        let j0 = at.evaluate(&s, &model, h, &y);
        at.jacobian(&s, &model, h);
        at.gradient(&s, &h.p_per_y, &mut grad);
        let k0: Vec<f64> = at.fatigue.iter().map(|v| 1.0 / (s.v_m - v)).collect();
        let mut scratch = Linearisation::new(n);
        let h_fd = 1e-4; // central differences: truncation ~1e-9 relative, roundoff ~1e-11
        for j in 0..n {
            let mut yp = y.clone();
            let mut ym = y.clone();
            yp[j] += h_fd;
            ym[j] -= h_fd;
            let jp = scratch.evaluate(&s, &model, h, &yp);
            let kp: Vec<f64> = scratch.fatigue.iter().map(|v| 1.0 / (s.v_m - v)).collect();
            let jm = scratch.evaluate(&s, &model, h, &ym);
            let km: Vec<f64> = scratch.fatigue.iter().map(|v| 1.0 / (s.v_m - v)).collect();
            let fd = (jp - jm) / (2.0 * h_fd);
            assert!((fd - grad[j]).abs() <= 1e-7 * grad[j].abs().max(1e-3), "dJ/dy_{j}: fd {fd} vs {}", grad[j]);
            for i in 0..n {
                let fd_k = (kp[i] - km[i]) / (2.0 * h_fd);
                let an = if j <= i { -at.jac_row[i] * at.jac_col[j] } else { 0.0 };
                assert!((fd_k - an).abs() <= 1e-7 * an.abs().max(1e-6), "dk_{i}/dy_{j}: fd {fd_k} vs {an}");
            }
        }
        assert!(j0.is_finite() && k0.iter().all(|k| *k > 1.0));
    }
}
