"""Kinematics of the 4-DoF upper-limb exoskeleton, implemented in Rust (``exo_core::dh``,
``exo_core::arm_ik``).

Ali & Tokhi, "Control design of a de-weighting upper-limb exoskeleton: extended-based fuzzy",
Sec. 2.2: standard (distal) DH chains, ``T_{i-1}^i = Rz(q_i + theta_offset_i) Tz(d_i) Tx(a_i)
Rx(alpha_i)``, and the closed-form inverse kinematics of eqs 1-7 for a given ``theta_2``.
``DhChain`` takes any table of 1 to 7 revolute joints; ``UpperLimbArm`` is the exoskeleton's arm
(abduction, internal-external rotation, flexion, elbow) with its IK. Every ``q`` or ``target`` is
one row or an (m, n) batch; failures are ValueError naming the case, never NaN.
"""

from exo._exo import _arm as _native

DhChain = _native.DhChain
UpperLimbArm = _native.UpperLimbArm
upper_limb_table = _native.upper_limb_table
THETA2_LIMITS_PAPER = _native.THETA2_LIMITS_PAPER
MAX_JOINTS = _native.MAX_JOINTS

__all__ = ["DhChain", "MAX_JOINTS", "THETA2_LIMITS_PAPER", "UpperLimbArm", "upper_limb_table"]
