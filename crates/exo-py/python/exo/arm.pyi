"""Stubs of exo.arm: DH chains and the upper-limb exoskeleton's kinematics (exo_core::dh, arm_ik)."""

from typing import Literal, Tuple, Union

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_Scalars = Union[float, npt.ArrayLike]

THETA2_LIMITS_PAPER: Tuple[float, float]
"""The paper's range of theta_2, [-60, 60] deg, in rad."""
MAX_JOINTS: int
"""Most joints a DhChain may have (7)."""

def upper_limb_table(*, upper_arm: float, lower_arm: float) -> _F64:
    """The exoskeleton's DH table, (4, 4): rows (theta_offset, d, a, alpha). Not validated."""

class DhChain:
    """A serial chain of 1 to 7 revolute joints given by a standard DH table,
    T_{i-1}^i = Rz(q_i + theta_offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)."""

    def __init__(self, rows: npt.ArrayLike) -> None:
        """rows: (n, 4), one (theta_offset, d, a, alpha) per joint (rad, m, m, rad). ValueError
        for a non-finite parameter, |d| or |a| above 1000 m, or n outside 1..=7."""
    @property
    def dof(self) -> int: ...
    @property
    def table(self) -> _F64:
        """The (n, 4) table."""
    def forward(self, q: npt.ArrayLike) -> _F64:
        """T_0^1 ... T_0^n as 4 x 4 matrices: q (n,) -> (n, 4, 4); q (m, n) -> (m, n, 4, 4)."""
    def end_frame(self, q: npt.ArrayLike) -> _F64:
        """T_0^n: q (n,) -> (4, 4); q (m, n) -> (m, 4, 4)."""

class UpperLimbArm:
    """The 4-DoF arm of Ali & Tokhi: theta_1 abduction-adduction, theta_2 internal-external
    rotation, theta_3 flexion-extension, theta_4 elbow; frame 0 at the shoulder centre, frame 4
    the wrist. IK errors are ValueError whose message starts with the case: 'unreachable',
    'unreachable with this theta2', 'theta2 out of range', 'singular theta2', 'singular target'
    or 'not finite' (prefixed 'row k: ' in a batch)."""

    def __init__(
        self, upper_arm: float, lower_arm: float, *, theta2_limits: Tuple[float, float] = ...
    ) -> None:
        """Segment lengths in m (positive, at most 2 m); theta2_limits in rad, default the paper's
        [-60, 60] deg, finite, ordered, within [-pi, pi]."""
    @property
    def upper_arm(self) -> float: ...
    @property
    def lower_arm(self) -> float: ...
    @property
    def theta2_limits(self) -> Tuple[float, float]: ...
    @property
    def dof(self) -> int: ...
    @property
    def chain(self) -> DhChain:
        """The DH chain the IK inverts."""
    def forward(self, q: npt.ArrayLike) -> _F64:
        """Frames 1-4: q (4,) -> (4, 4, 4); q (m, 4) -> (m, 4, 4, 4)."""
    def end_frame(self, q: npt.ArrayLike) -> _F64:
        """The wrist frame T_0^4: (4, 4) or (m, 4, 4)."""
    def wrist(self, q: npt.ArrayLike) -> _F64:
        """The wrist position, m: (3,) or (m, 3)."""
    def inverse(
        self, target: npt.ArrayLike, *, theta2: _Scalars, branch: Literal["lowered", "raised"] = "lowered"
    ) -> _F64:
        """q (4,) or (m, 4) putting the wrist at target (3,) or (m, 3) with this theta2 (a float
        or (m,)); 'lowered': cos(theta_3 + phi) >= 0, 'raised': <= 0."""
    def inverse_all(self, target: npt.ArrayLike, *, theta2: _Scalars) -> _F64:
        """Both solutions [lowered, raised]: (2, 4) or (m, 2, 4)."""
    def inverse_nearest(
        self, target: npt.ArrayLike, *, theta2: _Scalars, theta3_reference: _Scalars
    ) -> _F64:
        """The solution whose theta_3 is nearest on the circle to theta3_reference: (4,) or (m, 4)."""

__all__ = ["DhChain", "MAX_JOINTS", "THETA2_LIMITS_PAPER", "UpperLimbArm", "upper_limb_table"]
