"""Type stubs of exo.stiffness (implemented in Rust, exo_core::cocontraction)."""

from typing import List, Literal, Optional, Tuple

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_Status = Literal["used", "clamped", "rejected"]

PAPER_THRESHOLD: float
PAPER_RATE_HZ: float
MAX_CO_CONTRACTION: float

def co_contraction(
    flexor: npt.ArrayLike,
    extensor: npt.ArrayLike,
    flexor_rest: float,
    flexor_mvcc: float,
    extensor_rest: float,
    extensor_mvcc: float,
) -> _F64:
    """min of the two envelopes, each rest-subtracted and normalised to the MVCC; NaN where not finite."""

def running_mean(x: npt.ArrayLike, window: int) -> _F64:
    """The mean of the last ``window`` samples at each sample (fewer until the window has filled)."""

def command(
    law_name: str,
    c: npt.ArrayLike,
    threshold: float = 0.25,
    rate_hz: float = 100.0,
    window_s: Optional[float] = None,
) -> Tuple[_F64, _F64, List[_Status]]:
    """The law over the samples ``c``: (scale, the co-contraction it used, status) per sample."""

class CommandStrategy:
    def __init__(
        self, law_name: str, threshold: float = 0.25, rate_hz: float = 100.0, window_s: Optional[float] = None
    ) -> None: ...
    def step(self, c: float) -> Tuple[float, float, _Status]:
        """One sample in: (scale, the co-contraction it used, status)."""
    def reset(self) -> None: ...
    @property
    def name(self) -> str: ...
    @property
    def window(self) -> Optional[int]: ...

def study_band(fs: float = 1000.0) -> _F64:
    """The study's "20-500 Hz" band as SOS, 2nd order (the 20 Hz high-pass at 1 kHz)."""

def envelope_100hz(raw: npt.ArrayLike, fs: float = 1000.0) -> _F64:
    """Band (zero lag), rectify, 5 Hz low-pass (zero lag), every fs/100-th sample."""

def task_error(wrist: npt.ArrayLike, target: npt.ArrayLike) -> float:
    """RMS of wrist - target (Sec. 2.4)."""

def metabolic_cost(m_ecr: npt.ArrayLike, m_fcr: npt.ArrayLike) -> float:
    """sum(m_ECR^2 + m_FCR^2) (Sec. 2.5)."""

def median_frequency_of(raw: npt.ArrayLike, fs: float = 1000.0) -> float:
    """Band, Welch (1 s segments, 0.5 s overlap), median frequency in 20-500 Hz (Sec. 2.7)."""

def regression_slope(y: npt.ArrayLike) -> float:
    """Least-squares slope of y over 1, 2, ..."""
