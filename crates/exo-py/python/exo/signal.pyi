"""Type stubs of exo.signal (implemented in Rust, exo_core::signal)."""

from typing import Literal, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_ArrayLike = npt.ArrayLike
_BType = Literal[
    "lowpass", "low", "lp", "l",
    "highpass", "high", "hp", "h",
    "bandpass", "band", "pass", "bp",
    "bandstop", "stop", "bands", "bs",
]

def butter(
    N: int,
    Wn: Union[float, Sequence[float], _ArrayLike],
    btype: _BType = "low",
    fs: Optional[float] = None,
) -> _F64:
    """scipy.signal.butter(N, Wn, btype, fs=fs, output='sos'): an (n_sections, 6) SOS array."""

@overload
def sosfilt(sos: _ArrayLike, x: _ArrayLike, zi: None = None) -> _F64: ...
@overload
def sosfilt(sos: _ArrayLike, x: _ArrayLike, zi: _ArrayLike) -> Tuple[_F64, _F64]: ...
def sosfilt_zi(sos: _ArrayLike) -> _F64:
    """Steady state for a unit step, shape (n_sections, 2)."""

def sosfiltfilt(sos: _ArrayLike, x: _ArrayLike) -> _F64:
    """Zero-phase filtering, SciPy's default odd padding (padlen = 3 * ntaps)."""

def welch(
    x: _ArrayLike,
    fs: float = 1.0,
    nperseg: Optional[int] = None,
    noverlap: Optional[int] = None,
) -> Tuple[_F64, _F64]:
    """scipy.signal.welch defaults (periodic Hann, constant detrend, density); returns (f, Pxx)."""

def median_frequency(
    f: _ArrayLike, pxx: _ArrayLike, band: Optional[Tuple[float, float]] = None
) -> float:
    """Frequency halving the (trapezoidal) power within band [f1, f2], inclusive."""

def rectify(x: _ArrayLike) -> _F64: ...
def envelope(
    x: _ArrayLike,
    fs: float,
    cutoff: float = 1.0,
    order: int = 2,
    *,
    zero_phase: bool = True,
) -> _F64:
    """Rectify, then Butterworth low-pass (sosfiltfilt if zero_phase, else sosfilt)."""

def normalize_mvc(
    x: _ArrayLike,
    mvc: float,
    rest: float = 0.0,
    *,
    clip: bool = True,
    subtract: Literal["amplitude", "power"] = "amplitude",
) -> _F64:
    """Eq 7 with baseline, clipped to [0, 1] unless clip=False: (x - rest) / (mvc - rest) with
    subtract="amplitude", sqrt(x**2 - rest**2) / sqrt(mvc**2 - rest**2) with subtract="power"."""

def resample_to(t_src: _ArrayLike, x: _ArrayLike, t_dst: _ArrayLike) -> _F64:
    """Linear interpolation onto t_dst (t_src strictly increasing, t_dst sorted, inside)."""

@overload
def equally_spaced(n_or_x: int, k: int) -> npt.NDArray[np.int64]: ...
@overload
def equally_spaced(n_or_x: _ArrayLike, k: int) -> _F64: ...

class SosFilter:
    """Causal SOS filter with state, for sample-by-sample use."""

    def __init__(self, sos: _ArrayLike) -> None: ...
    def step(self, x: float) -> float: ...
    def process(self, x: _ArrayLike) -> _F64: ...
    def reset(self) -> None: ...
    def settle(self, x0: float) -> None: ...
    @property
    def state(self) -> _F64: ...
    @state.setter
    def state(self, zi: _ArrayLike) -> None: ...

__all__ = [
    "SosFilter",
    "butter",
    "envelope",
    "equally_spaced",
    "median_frequency",
    "normalize_mvc",
    "rectify",
    "resample_to",
    "sosfilt",
    "sosfilt_zi",
    "sosfiltfilt",
    "welch",
]
