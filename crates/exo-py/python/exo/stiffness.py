"""The EMG co-contraction command laws of Borzelli et al. (J. Neural Eng. 2020,
``emg-stiffness-command-strategies.md``), implemented in Rust (``exo_core::cocontraction``).

Co-contraction is the minimum of the flexor's and the extensor's envelopes, each with its rest
level subtracted and normalised to the maximum voluntary co-contraction. A law scales the
perturbation (or, on an assistive device, the assistance) by ``max(0, 1 - c / 0.25)``, ``c`` the
sample (``"proportional"``) or the mean of the last 1 s or 2 s (``"integral-1s"``,
``"integral-2s"``, or ``"integral"`` with ``window_s``); ``"baseline"`` (no aid, scale 1) and
``"control"`` (no perturbation, scale 0) are the study's references. Every scale is in [0, 1];
a non-finite sample is ``"rejected"`` (the scale holds its last value, 1 at the start), one
beyond +-4096 ``"clamped"``. These are the Rust laws themselves, so Python and a device give
the same numbers bit for bit::

    import exo.stiffness as st
    c = st.co_contraction(fcr, ecr, fcr_rest, fcr_mvcc, ecr_rest, ecr_mvcc)   # 100 Hz envelopes
    scale, used, status = st.command("integral-1s", c)
    law = st.CommandStrategy("integral-2s"); law.step(0.12)   # (scale, mean, "used")

and the study's EMG chain and measures (``exo_core::signal::stiffness``): ``study_band`` (its
"20-500 Hz" at 1 kHz is the 20 Hz high-pass: 500 Hz is the Nyquist frequency there),
``envelope_100hz``, ``task_error`` (Sec. 2.4), ``metabolic_cost`` (Sec. 2.5),
``median_frequency_of`` (Sec. 2.7: Welch with 0.5 s overlap, 20-500 Hz) and
``regression_slope`` (its slope over the repetitions).
"""

from exo._exo import _stiffness as _native

CommandStrategy = _native.CommandStrategy
co_contraction = _native.co_contraction
command = _native.command
running_mean = _native.running_mean
study_band = _native.study_band
envelope_100hz = _native.envelope_100hz
task_error = _native.task_error
metabolic_cost = _native.metabolic_cost
median_frequency_of = _native.median_frequency_of
regression_slope = _native.regression_slope
PAPER_THRESHOLD = _native.PAPER_THRESHOLD
PAPER_RATE_HZ = _native.PAPER_RATE_HZ
MAX_CO_CONTRACTION = _native.MAX_CO_CONTRACTION

__all__ = [
    "CommandStrategy",
    "MAX_CO_CONTRACTION",
    "PAPER_RATE_HZ",
    "PAPER_THRESHOLD",
    "co_contraction",
    "command",
    "envelope_100hz",
    "median_frequency_of",
    "metabolic_cost",
    "regression_slope",
    "running_mean",
    "study_band",
    "task_error",
]
