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
