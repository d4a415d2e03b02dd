"""exo: fatigue-aware knee exoskeleton control.

The leg model and knee pipeline (eqs 3-6), the fatigue model (eqs 8-10) and, in submodules,
signal processing, Gaussian-process muscle-activation models and the MFAC controller of
Zhang et al., "Muscle Fatigue-Aware Controller for a Semi-Rigid Knee Exoskeleton" (T-ASE 2025);
and, for the upper-limb exoskeleton of Ali & Tokhi ("extended-based fuzzy"), its DH kinematics and
closed-form IK (``exo.arm``) and the Mamdani fuzzy engine with the paper's rule bases
(``exo.fuzzy``); the EMG co-contraction command laws of Borzelli et al. (``exo.stiffness``); a session's MCAP log as pandas DataFrames (``exo.log.read``); the paper's
experiments (``exo.experiments.run``) and population sweeps on threads or Ray (``exo.sweep.run``)
as DataFrames.
"""

from exo._exo import (
    FatigueModel,
    KneeState,
    LegModel,
    __version__,
    calibrate_cf,
    internal_knee_torque,
    moment_arm,
    scale_urdf,
)
from exo import signal
from exo import gpr
from exo import mfac
from exo import arm
from exo import fuzzy
from exo import stiffness
from exo import log
from exo import experiments
from exo import sweep

__all__ = [
    "FatigueModel",
    "KneeState",
    "LegModel",
    "__version__",
    "calibrate_cf",
    "internal_knee_torque",
    "moment_arm",
    "scale_urdf",
]
