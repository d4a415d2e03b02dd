"""Stubs of exo.fuzzy: the two-input Mamdani engine of exo-fuzzy and the paper's rule bases."""

from typing import List, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_SetRef = Union[int, str]
_SetSpec = Union[
    Tuple[Literal["tri", "trap"], Sequence[float]],
    Tuple[str, Literal["tri", "trap"], Sequence[float]],
]
_Rule = Union[
    Tuple[Optional[_SetRef], Optional[_SetRef], _SetRef],
    Tuple[Optional[_SetRef], Optional[_SetRef], _SetRef, Literal["and", "or"]],
]
_Status = Literal["fired", "no_rule_fired", "empty_output"]
_Defuzzifier = Literal["centroid", "exact"]

TERMS: Tuple[str, str, str, str, str]
MOTION: List[List[str]]
"""Table 6 (reconstructed): MOTION[theta_e][theta_e_dot], term names."""
DE_WEIGHT: List[List[str]]
"""Table 7 (reconstructed): DE_WEIGHT[theta_e][theta_a], term names."""

class Variable:
    """A linguistic variable: a universe and its fuzzy sets (checked: finite, ordered, sorted by
    where the core starts, uniquely named)."""

    def __init__(self, name: str, *, sets: Sequence[_SetSpec], universe: Tuple[float, float] = (-1.0, 1.0)) -> None:
        """Sets as ("tri", [a, b, c]) / ("trap", [a, b, c, d]) (named s0, s1, ...) or
        (name, kind, params); scikit-fuzzy's trimf / trapmf."""
    @staticmethod
    def standard_five(name: str) -> Variable:
        """NB, NS, Z, PS, PB on [-1, 1], 50 % overlap."""
    @property
    def name(self) -> str: ...
    @property
    def universe(self) -> Tuple[float, float]: ...
    @property
    def sets(self) -> List[Tuple[str, str, List[float]]]: ...
    @property
    def set_names(self) -> List[str]: ...
    def degrees(self, x: float) -> _F64:
        """Degree of each set at x (not clamped), (n_sets,)."""

class Inference:
    """One evaluation's result."""

    @property
    def value(self) -> float:
        """The crisp output, always inside the output universe."""
    @property
    def status(self) -> _Status:
        """'fired', or 'no_rule_fired' / 'empty_output' (value = the output universe's centre)."""
    @property
    def clamped(self) -> Tuple[bool, bool]:
        """Which inputs lay outside their universe and were clamped."""

class Mamdani:
    """Two inputs, one output: max-min inference, max aggregation, centroid defuzzification."""

    def __init__(
        self,
        *,
        inputs: Tuple[Variable, Variable],
        output: Variable,
        table: Optional[Sequence[Sequence[_SetRef]]] = None,
        rules: Optional[Sequence[_Rule]] = None,
        defuzzifier: _Defuzzifier = "centroid",
        points: Optional[int] = None,
        step: Optional[float] = None,
    ) -> None:
        """Exactly one of table (n0 x n1 output sets) or rules. 'centroid' samples the output
        universe on np.linspace(min, max, points) (default 101) or np.arange(min, max + step,
        step); 'exact' integrates it exactly. ValueError names what is invalid."""
    def evaluate(self, x0: float, x1: float) -> float:
        """The output at (x0, x1); ValueError for NaN or infinite inputs."""
    def infer(self, x0: float, x1: float) -> Inference: ...
    def evaluate_many(self, x: npt.ArrayLike) -> _F64:
        """(m, 2) -> (m,); ValueError names the first row with a non-finite input."""
    def infer_many(self, x: npt.ArrayLike) -> Tuple[_F64, List[_Status]]: ...
    @property
    def inputs(self) -> Tuple[Variable, Variable]: ...
    @property
    def output(self) -> Variable: ...
    @property
    def rules(self) -> List[Tuple[Optional[int], Optional[int], int, Literal["and", "or"]]]: ...
    @property
    def grid(self) -> Optional[_F64]:
        """The output sample points (None for the exact centroid)."""
    @property
    def activation(self) -> _F64:
        """Activation of each output set at the last evaluation."""

def motion(*, defuzzifier: _Defuzzifier = "centroid", points: Optional[int] = None, step: Optional[float] = None) -> Mamdani:
    """Table 6, fuzzy-based motion: inputs theta_e, theta_e_dot (normalised)."""

def de_weight(
    *, defuzzifier: _Defuzzifier = "centroid", points: Optional[int] = None, step: Optional[float] = None
) -> Mamdani:
    """Table 7, fuzzy-based de-weight: inputs theta_e, theta_a (normalised)."""

__all__ = ["DE_WEIGHT", "Inference", "MOTION", "Mamdani", "TERMS", "Variable", "de_weight", "motion"]
