"""The MFAC horizon problem stated exactly as in the paper and solved with CasADi + IPOPT.

Zhang et al., "Muscle Fatigue-Aware Controller for a Semi-Rigid Knee Exoskeleton" (T-ASE 2025),
Section II-D, eqs 19-30. This is the peer of `exo.mfac` (crates/exo-mfac): the oracle of
tests/python/test_mfac.py and the baseline of scripts/bench_mfac_vs_ipopt.py. It does not use
exo at all: every quantity is computed here, from the equations.

    decision   p = (p_1 .. p_N), the assistance level of each horizon step
    eq 23      tau_dot  = (h[L] - h[1]) / ((L - 1) dt)
               tau_ddot = (h[L] - h[L-1] - h[2] + h[1]) / ((L - 2) dt^2)
    eq 21      tau_i = tau_(i-1) + tau_dot dt + tau_ddot dt^2 / 2,  tau_0 = h[L]
    eq 25      R_e = tau_hat / E_c
    eq 24      E_i = tau_i (1 - p_i) / R_e
    eq 19      V_i = (1 - V_(i-1)) E_i / C_F dt + V_(i-1)      if E_c >= M_th (fatigue)
    eq 20      V_i = -V_(i-1) R / C_F dt + V_(i-1)              otherwise (recovery)
    eq 27      k_i = 1 / (V_m - V_i)
    eq 29      Q = W w_r I,  R = W (1 - w_r) I
    eq 30      F_i = p_i tau_i / L_a(theta_c),  L_a of eq 5 (theta in degrees)
    eq 26      min K^T Q K + P^T R P
               s.t. 0 <= p_i <= p_max,  F_min <= F_i <= F_max,  |F_i - F_(i-1)| <= dF_max,
               F_0 = F_prev

Conventions shared with exo (documented there too): the knee angle is clamped to the fitted
range 0..120 deg of eq 5, E_c is floored at `activation_floor` in eq 25, and the torque history
uses its last L samples (L = history length, default N).

Usage as a script prints the solution of one random case:  python scripts/mfac_ipopt.py
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Optional

import casadi as ca
import numpy as np

# Eq 5, highest power first (numpy.polyval order), theta in degrees, metres.
PAPER_EQ5 = (-2.271e-12, 1.096e-9, -2.462e-7, 2.870e-5, -1.012e-3, 0.074)
EQ5_RANGE_DEG = (0.0, 120.0)


@dataclasses.dataclass(frozen=True)
class MfacParams:
    """Settings of the horizon problem (same names and defaults as exo.mfac.Mfac)."""

    c_f: float
    m_th: float
    horizon: int = 10
    dt: float = 0.01
    r: float = 0.5
    v_m: float = 1.0
    w_r: float = 0.5
    w: float = 1.0
    p_max: float = 0.3
    f_min: float = 5.0
    f_max: float = 180.0
    df_max: float = 10.0
    history_len: Optional[int] = None
    taylor_order: int = 2
    tau_dot_clip: Optional[float] = None
    tau_ddot_clip: Optional[float] = None
    activation_floor: float = 1e-3

    @property
    def hist(self) -> int:
        return self.horizon if self.history_len is None else self.history_len


@dataclasses.dataclass(frozen=True)
class MfacCase:
    """The inputs of one tick."""

    v: float
    e: float
    tau_hat: float
    tau_history: np.ndarray
    theta_deg: float
    f_prev: float


def moment_arm(theta_deg: float) -> float:
    """L_a of eq 5, the angle clamped to the fitted range."""
    t = min(max(theta_deg, EQ5_RANGE_DEG[0]), EQ5_RANGE_DEG[1])
    return float(np.polyval(PAPER_EQ5, t))


def predicted_torque(prm: MfacParams, tau_history) -> np.ndarray:
    """Eqs 21-23: the knee torque over the horizon."""
    h = np.asarray(tau_history, dtype=float)[-prm.hist :]
    n_l, dt = len(h), prm.dt
    tau_dot = (h[-1] - h[0]) / ((n_l - 1) * dt)
    if prm.tau_dot_clip is not None:
        tau_dot = float(np.clip(tau_dot, -prm.tau_dot_clip, prm.tau_dot_clip))
    if prm.taylor_order == 2:
        tau_ddot = (h[-1] - h[-2] - h[1] + h[0]) / ((n_l - 2) * dt * dt)
        if prm.tau_ddot_clip is not None:
            tau_ddot = float(np.clip(tau_ddot, -prm.tau_ddot_clip, prm.tau_ddot_clip))
        inc = tau_dot * dt + 0.5 * tau_ddot * dt * dt
    else:
        inc = tau_dot * dt
    tau = np.empty(prm.horizon)
    t = h[-1]
    for i in range(prm.horizon):
        t = t + inc
        tau[i] = t
    return tau


def is_fatigue(prm: MfacParams, e: float) -> bool:
    """The branch is chosen once per tick from E_c against M_th (Section II-D)."""
    return e >= prm.m_th


def fatigue_prediction(prm: MfacParams, case: MfacCase, tau: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Eqs 19/20 with eq 24, in numpy (for evaluating a given p)."""
    r_e = case.tau_hat / max(case.e, prm.activation_floor)
    v = case.v
    out = np.empty(prm.horizon)
    for i in range(prm.horizon):
        if is_fatigue(prm, case.e):
            e_i = tau[i] * (1.0 - p[i]) / r_e
            v = (1.0 - v) * e_i / prm.c_f * prm.dt + v
        else:
            v = -v * prm.r / prm.c_f * prm.dt + v
        out[i] = v
    return out


def cost(prm: MfacParams, case: MfacCase, p) -> float:
    """J of eq 26 at assistance levels p, in numpy."""
    p = np.asarray(p, dtype=float)
    tau = predicted_torque(prm, case.tau_history)
    v = fatigue_prediction(prm, case, tau, p)
    k = 1.0 / (prm.v_m - v)
    return float(np.sum(prm.w_r * prm.w * k * k + (1.0 - prm.w_r) * prm.w * p * p))


def feasible(prm: MfacParams, case: MfacCase) -> bool:
    """Whether eq 26's constraints admit a solution (interval propagation along the horizon)."""
    tau = predicted_torque(prm, case.tau_history)
    g = tau / moment_arm(case.theta_deg)
    lo_r = hi_r = case.f_prev
    for gi in g:
        band_hi = min(prm.f_max, prm.p_max * gi)
        if band_hi < prm.f_min:
            return False
        lo_r = max(lo_r - prm.df_max, prm.f_min)
        hi_r = min(hi_r + prm.df_max, band_hi)
        if lo_r > hi_r:
            return False
    return True


class IpoptMfac:
    """Eq 26 as a CasADi NLP (single shooting on p), one IPOPT solver per fatigue branch, built
    once; each solve only passes new parameters (V_c, R_e, L_a, F_prev, tau_1..N)."""

    def __init__(self, prm: MfacParams, tol: float = 1e-10, max_iter: int = 3000, exact_bounds: bool = True):
        self.prm = prm
        self.tol = tol
        self.max_iter = max_iter
        # IPOPT relaxes every bound by 1e-8 (relative) by default, so its "optimum" violates the
        # rate limit by ~1e-7 N per step and undercuts the feasible optimum by ~1e-10 in J.
        # bound_relax_factor = 0 makes it solve eq 26 as stated.
        self.exact_bounds = exact_bounds
        self._solvers = {}

    def _solver(self, fatigue: bool):
        if fatigue in self._solvers:
            return self._solvers[fatigue]
        prm, n = self.prm, self.prm.horizon
        p = ca.SX.sym("p", n)
        par = ca.SX.sym("par", 4 + n)
        v_c, r_e, l_a, f_prev = par[0], par[1], par[2], par[3]
        tau = par[4:]
        v = v_c
        j = 0
        forces = []
        for i in range(n):
            if fatigue:
                e_i = tau[i] * (1 - p[i]) / r_e  # eq 24
                v = (1 - v) * e_i / prm.c_f * prm.dt + v  # eq 19
            else:
                v = -v * prm.r / prm.c_f * prm.dt + v  # eq 20
            k_i = 1 / (prm.v_m - v)  # eq 27
            j = j + prm.w * prm.w_r * k_i**2 + prm.w * (1 - prm.w_r) * p[i] ** 2  # eqs 26, 29
            forces.append(p[i] * tau[i] / l_a)  # eq 30
        dforces = [forces[0] - f_prev] + [forces[i] - forces[i - 1] for i in range(1, n)]
        g = ca.vertcat(*forces, *dforces)
        nlp = {"x": p, "p": par, "f": j, "g": g}
        opts = {
            "ipopt.tol": self.tol,
            "ipopt.max_iter": self.max_iter,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
        }
        if self.exact_bounds:
            opts["ipopt.bound_relax_factor"] = 0.0
        solver = ca.nlpsol("mfac", "ipopt", nlp, opts)
        self._solvers[fatigue] = solver
        return solver

    def solve(self, case: MfacCase) -> dict:
        """Solve one tick. Returns p, force, v_pred, cost, success, return_status, iterations,
        t_wall (seconds spent in the solver call)."""
        prm, n = self.prm, self.prm.horizon
        fatigue = is_fatigue(prm, case.e)
        solver = self._solver(fatigue)
        tau = predicted_torque(prm, case.tau_history)
        l_a = moment_arm(case.theta_deg)
        r_e = case.tau_hat / max(case.e, prm.activation_floor) if fatigue else 1.0
        par = np.concatenate([[case.v, r_e, l_a, case.f_prev], tau])
        g = tau / l_a
        p0 = np.clip(case.f_prev / g, 0.0, prm.p_max)
        lbg = np.concatenate([np.full(n, prm.f_min), np.full(n, -prm.df_max)])
        ubg = np.concatenate([np.full(n, prm.f_max), np.full(n, prm.df_max)])
        t0 = time.perf_counter()
        sol = solver(x0=p0, p=par, lbx=0.0, ubx=prm.p_max, lbg=lbg, ubg=ubg)
        t_wall = time.perf_counter() - t0
        stats = solver.stats()
        p = np.array(sol["x"]).ravel()
        return {
            "p": p,
            "force": p * g,
            "v_pred": fatigue_prediction(prm, case, tau, p),
            "cost": float(sol["f"]),
            "success": bool(stats["success"]),
            "return_status": stats["return_status"],
            "iterations": int(stats["iter_count"]),
            "t_wall": t_wall,
        }


def random_case(rng: np.random.Generator, prm: MfacParams, fatigue: bool, max_tries: int = 1000) -> MfacCase:
    """A random feasible tick in the ranges the MFAC tests use: V_c in [0, 0.95], torques 20-150 N*m,
    knee angles 10-100 deg, F_prev anywhere feasible; E_c above (fatigue) or below M_th."""
    n_l = prm.hist
    for _ in range(max_tries):
        v = rng.uniform(0.0, min(0.95, prm.v_m - 0.05))
        theta = rng.uniform(10.0, 100.0)
        tau_c = rng.uniform(20.0, 150.0)
        slope = rng.uniform(-60.0, 60.0)  # N*m/s
        curv = rng.uniform(-400.0, 400.0)  # N*m/s^2
        t = (np.arange(n_l) - (n_l - 1)) * prm.dt
        hist = tau_c + slope * t + 0.5 * curv * t * t + rng.normal(0.0, 0.05, n_l)
        hist[-1] = tau_c
        if np.any(hist < 20.0) or np.any(hist > 150.0):
            continue
        e = rng.uniform(prm.m_th, 0.9) if fatigue else rng.uniform(0.0, prm.m_th)
        if fatigue and e < prm.m_th:
            continue
        tau = predicted_torque(prm, hist)
        g = tau / moment_arm(theta)
        top = min(prm.f_max, prm.p_max * g[0])
        if top < prm.f_min:
            continue
        f_prev = rng.uniform(prm.f_min, top + prm.df_max)
        f_prev = min(f_prev, prm.f_max)
        tau_hat = tau_c - f_prev * moment_arm(theta)
        if tau_hat <= 1.0:
            continue
        case = MfacCase(v=v, e=e, tau_hat=tau_hat, tau_history=hist, theta_deg=theta, f_prev=f_prev)
        if feasible(prm, case):
            return case
    raise RuntimeError("no feasible case found")


def main() -> None:
    rng = np.random.default_rng(0)
    prm = MfacParams(c_f=20.0, m_th=0.1)
    case = random_case(rng, prm, fatigue=True)
    res = IpoptMfac(prm).solve(case)
    np.set_printoptions(precision=6, suppress=True)
    print(f"case: {case}")
    for key in ("return_status", "iterations", "cost", "p", "force", "v_pred"):
        print(f"{key}: {res[key]}")
    print(f"solver time: {res['t_wall'] * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
