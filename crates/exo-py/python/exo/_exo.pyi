"""Type stubs of the native module exo._exo (top-level names; submodules have their own stubs)."""

from __future__ import annotations

from os import PathLike
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str

class LegModel:
    """A compiled leg model (URDF, thigh as fixed base) with its two shoe force/torque sensors."""

    @staticmethod
    def from_urdf(
        path: str | PathLike[str], front_frame: str = "ft_front", rear_frame: str = "ft_rear"
    ) -> LegModel:
        """Load and compile a URDF file. OSError if unreadable, ValueError if invalid."""
    @staticmethod
    def from_urdf_string(text: str, front_frame: str = "ft_front", rear_frame: str = "ft_rear") -> LegModel:
        """Compile URDF text."""
    @property
    def joint_names(self) -> list[str]:
        """Moving joints, in the order of every q and torque array."""
    @property
    def frame_names(self) -> list[str]: ...
    @property
    def base_link(self) -> str: ...
    @property
    def nq(self) -> int: ...
    @property
    def moving_mass(self) -> float: ...
    @property
    def sensor_frames(self) -> tuple[str, str]: ...
    def gravity_torque(self, q: ArrayLike, gravity_base: ArrayLike) -> NDArray[np.float64]:
        """G(q), N m; q (n,) or (m, n), gravity_base (3,) or (m, 3) in the thigh frame."""
    def joint_torques(
        self, q: ArrayLike, gravity_base: ArrayLike, wrench_front: ArrayLike, wrench_rear: ArrayLike
    ) -> NDArray[np.float64]:
        """Eq 3: tau = G(q) - J_f^T w_f - J_b^T w_b, N m; any argument may be batched by rows."""
    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """M(q), (n, n), by the composite-rigid-body algorithm; q of shape (n,)."""
    def inverse_dynamics(self, q: ArrayLike, v: ArrayLike, a: ArrayLike, gravity_base: ArrayLike) -> NDArray[np.float64]:
        """RNEA: M(q) a + C(q, v) v + G(q), N m; any argument may be batched by rows."""
    def forward_dynamics(self, q: ArrayLike, v: ArrayLike, tau: ArrayLike, gravity_base: ArrayLike) -> NDArray[np.float64]:
        """ABA: M(q)^-1 (tau - C(q, v) v - G(q)); any argument may be batched by rows."""
    def jacobian(self, frame: str, q: ArrayLike) -> NDArray[np.float64]:
        """The (6, n) Jacobian of `frame` expressed in that frame, rows [linear; angular]."""
    def frame_placement(self, frame: str, q: ArrayLike) -> NDArray[np.float64]:
        """The (4, 4) homogeneous placement of `frame` in the thigh frame."""
    def knee_state(
        self,
        q: ArrayLike,
        gravity_base: ArrayLike,
        wrench_front: ArrayLike,
        wrench_rear: ArrayLike,
        cable_force: float = 0.0,
        knee_joint: str = "knee_sagittal",
    ) -> KneeState:
        """Eqs 3-6 for one tick."""

class KneeState:
    """Knee quantities of one tick (eqs 3-6)."""

    @property
    def flexion(self) -> float:
        """Knee flexion angle, rad."""
    @property
    def tau_kf(self) -> float:
        """Total knee extension moment (eq 3), N m."""
    @property
    def moment_arm(self) -> float:
        """Tendon moment arm L_a (eq 5), m."""
    @property
    def tau_d(self) -> float:
        """Device torque (eq 6), N m."""
    @property
    def tau_hat(self) -> float:
        """Knee internal torque (eq 4), N m."""

@overload
def moment_arm(theta_deg: float) -> float: ...
@overload
def moment_arm(theta_deg: ArrayLike) -> NDArray[np.float64]: ...
def internal_knee_torque(tau_kf: float, f_lc: float, theta_deg: float) -> float:
    """Eqs 4, 6: tau_kf - F_lc L_a(theta), N m, angle in degrees."""
def scale_urdf(template: str, *, height: float, mass: float) -> str:
    """A subject's leg URDF text from the template's, after de Leva (1996)."""
def calibrate_cf(m_ref: ArrayLike, t_end: ArrayLike, v_end: float = 0.993) -> float:
    """Eq 10: C_F (s) averaged over the endurance trials."""

class FatigueModel:
    """The fatigue state machine of eq 8."""

    def __init__(self, c_f: float, r: float = 0.5, m_th: float | None = None) -> None:
        """m_th (the activation threshold of eq 8) is required; r defaults to 0.5."""
    def step(self, e: float, dt: float) -> float:
        """Exact exponential step of eq 8 over dt s; returns the new V."""
    def step_euler(self, e: float, dt: float) -> float:
        """Forward-Euler step of eqs 19-20; returns the new V."""
    def reset(self, v: float = 0.0) -> None: ...
    @property
    def v(self) -> float:
        """The fatigue index V in [0, 1)."""
    @property
    def mode(self) -> Literal["fatigue", "recovery"]: ...
    @property
    def c_f(self) -> float: ...
    @property
    def r(self) -> float: ...
    @property
    def m_th(self) -> float: ...
