"""A two-input Mamdani fuzzy inference engine, implemented in Rust (``exo-fuzzy``).

Max-min inference, max aggregation and centroid defuzzification, evaluated as scikit-fuzzy 0.5.0
evaluates them (sampled centroid on ``np.linspace`` or ``np.arange`` of the output universe), or
with the exact centroid. ``motion()`` and ``de_weight()`` are the rule bases of Ali & Tokhi,
"Control design of a de-weighting upper-limb exoskeleton: extended-based fuzzy", Sec. 2.5,
Tables 6-7 (as reconstructed in exo-fuzzy), on the five sets NB, NS, Z, PS, PB of [-1, 1].
Finite inputs outside a universe are clamped to it; NaN or infinite inputs raise ValueError.
"""

from exo._exo import _fuzzy as _native

Inference = _native.Inference
Mamdani = _native.Mamdani
Variable = _native.Variable
de_weight = _native.de_weight
motion = _native.motion
MOTION = _native.MOTION
DE_WEIGHT = _native.DE_WEIGHT
TERMS = ("NB", "NS", "Z", "PS", "PB")

__all__ = ["DE_WEIGHT", "Inference", "MOTION", "Mamdani", "TERMS", "Variable", "de_weight", "motion"]
