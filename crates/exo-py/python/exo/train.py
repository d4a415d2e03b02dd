"""exo-train: fit a subject's muscle-activation GPR from a recording and export the model.

Implements Fig. 5 and Sec. III-A/B of Zhang et al., "Muscle Fatigue-Aware Controller for a
Semi-Rigid Knee Exoskeleton" (T-ASE 2025):

1. EMG of the vastus lateralis (1000 Hz): Butterworth band-pass 20-450 Hz (N = 4 in SciPy's
   convention, i.e. 8 poles as 4 second-order sections; causal, as the paper makes only the
   envelope zero-phase), full-wave rectification, 2nd-order Butterworth low-pass at 1 Hz applied
   forward and backward (zero phase), normalization by the MVC (eq 7, with the optional rest
   baseline taken off in power, as electrode noise adds to the muscle's signal; clipped to
   [0, 1]).
2. Knee flexion angle and knee internal torque (eq 4) at 200 Hz; the activation is resampled
   (linear interpolation) onto the 200 Hz timestamps.
3. Per motion pattern: first half for training, second half for testing; 250 equally spaced
   points of each half (1000 training points over M1-M4).
4. ``GaussianProcessRegressor(ConstantKernel * RBF(per-input length scales) + WhiteKernel,
   normalize_y=True)``, hyperparameters by maximizing the log marginal likelihood with
   restarts. Inputs: (knee internal torque [N*m], knee flexion angle [rad]); the units are stored
   in the model file.
5. A Table I style report (RMSE per motion and pooled total, train and test), printed and
   written as JSON beside the model, and the model file (``exo.gpr``).

The recording format is documented in ``docs/recording-format.md``. Usage::

    exo-train RECORDING --out MODEL [--subject ID] [--restarts N] [--seed S]
              [--points-per-pattern K] [--report PATH] [--quiet]
    python -m exo.train ...   (same)
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from exo import signal as _signal

RECORDING_FORMAT = "exo-recording"
RECORDING_FORMAT_VERSION = 1

EMG_COLUMNS = ("t", "emg")
KNEE_COLUMNS = ("t", "knee_angle", "knee_torque", "knee_internal_torque")

#: Fig. 5 processing settings (stored in the model's provenance and in the report).
PROCESSING = {
    "emg_band_hz": [20.0, 450.0],
    "emg_band_order": 4,
    "emg_band_phase": "causal",
    "envelope_cutoff_hz": 1.0,
    "envelope_order": 2,
    "envelope_phase": "zero-phase (forward-backward)",
    "normalization": "eq 7: sqrt(envelope^2 - rest^2) / sqrt(mvc^2 - rest^2), clipped to [0, 1]",
    "resampling": "linear interpolation of the activation onto the knee timestamps",
}

INPUT_NAMES = ["knee_internal_torque", "knee_flexion_angle"]
INPUT_UNITS = ["N*m", "rad"]

_ID = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


class RecordingError(ValueError):
    """A recording folder does not follow docs/recording-format.md; the message names the file,
    field or line and the bad value."""


@dataclass
class Motion:
    """One motion pattern of a recording (SI units: s, rad, N*m)."""

    id: str
    description: str
    t_emg: np.ndarray
    emg: np.ndarray
    t_knee: np.ndarray
    knee_angle: np.ndarray
    knee_torque: np.ndarray
    knee_internal_torque: np.ndarray


@dataclass
class Recording:
    """A subject's recording (see docs/recording-format.md)."""

    path: Path
    subject_id: str
    height_m: float
    mass_kg: float
    muscle: str
    emg_unit: str
    emg_rate_hz: float
    knee_rate_hz: float
    mvc: float
    rest: float
    mvc_source: str
    motions: List[Motion] = field(default_factory=list)


# ----------------------------------------------------------------------------- reading


def _positive(meta: dict, section: str, key: str, where: str = "meta.json") -> float:
    v = meta.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise RecordingError(f"{where}: {section}{key} must be a positive number (got {v!r})")
    return float(v)


def _section(meta: dict, key: str) -> dict:
    v = meta.get(key)
    if not isinstance(v, dict):
        raise RecordingError(f"meta.json: {key} must be an object (got {v!r})")
    return v


def _no_unknown(d: dict, allowed: Sequence[str], where: str) -> None:
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise RecordingError(f"meta.json: unknown field {where}{extra[0]!r} (allowed: {', '.join(allowed)})")


def _read_csv(path: Path, columns: Sequence[str], rate_hz: float, rate_field: str) -> Dict[str, np.ndarray]:
    name = path.name
    if not path.is_file():
        raise RecordingError(f"{name}: file is missing (expected at {path})")
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise RecordingError(f"{name}: file is empty")
        header = [h.strip() for h in header]
        if tuple(header) != tuple(columns):
            raise RecordingError(f"{name}: header must be {','.join(columns)} (got {','.join(header)})")
        rows: List[List[float]] = []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(columns):
                raise RecordingError(f"{name} line {line_no}: {len(row)} values, expected {len(columns)}")
            values = []
            for col, cell in zip(columns, row):
                try:
                    v = float(cell)
                except ValueError:
                    raise RecordingError(f"{name} line {line_no}: {col} is not a number ({cell.strip()!r})") from None
                if not math.isfinite(v):
                    raise RecordingError(f"{name} line {line_no}: {col} is not finite ({cell.strip()})")
                values.append(v)
            rows.append(values)
    if len(rows) < 2:
        raise RecordingError(f"{name}: needs at least 2 samples (got {len(rows)})")
    data = np.asarray(rows, dtype=np.float64)
    t = data[:, 0]
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0])
        raise RecordingError(f"{name} line {i + 3}: t is not strictly increasing ({float(t[i + 1])!r} after {float(t[i])!r})")
    nominal = 1.0 / rate_hz
    off = np.flatnonzero(np.abs(dt - nominal) > 0.5 * nominal)
    if off.size:
        i = int(off[0])
        raise RecordingError(
            f"{name} line {i + 3}: sample spacing {dt[i]:.6g} s does not match {rate_field} = "
            f"{rate_hz:g} Hz (expected {nominal:.6g} s, +-50%)"
        )
    return {c: data[:, k] for k, c in enumerate(columns)}


def read_recording(path: os.PathLike | str) -> Recording:
    """Reads and validates a recording folder (docs/recording-format.md)."""
    root = Path(path)
    meta_path = root / "meta.json"
    if not meta_path.is_file():
        raise RecordingError(f"{root}: not a recording folder (meta.json is missing)")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as e:
        raise RecordingError(f"meta.json: not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise RecordingError("meta.json: must be a JSON object")
    _no_unknown(meta, ["format", "format_version", "subject", "emg", "knee", "motions", "notes"], "")
    if meta.get("format") != RECORDING_FORMAT:
        raise RecordingError(f"meta.json: format must be {RECORDING_FORMAT!r} (got {meta.get('format')!r})")
    if meta.get("format_version") != RECORDING_FORMAT_VERSION:
        raise RecordingError(
            f"meta.json: format_version {meta.get('format_version')!r} is not supported "
            f"(this exo reads version {RECORDING_FORMAT_VERSION})"
        )
    subject = _section(meta, "subject")
    _no_unknown(subject, ["id", "height_m", "mass_kg"], "subject.")
    sid = subject.get("id")
    if not isinstance(sid, str) or not sid.strip():
        raise RecordingError(f"meta.json: subject.id must be a non-empty string (got {sid!r})")
    height = _positive(subject, "subject.", "height_m")
    mass = _positive(subject, "subject.", "mass_kg")

    emg = _section(meta, "emg")
    _no_unknown(emg, ["muscle", "unit", "sample_rate_hz", "mvc", "mvc_trial", "rest"], "emg.")
    emg_rate = _positive(emg, "emg.", "sample_rate_hz")
    nyquist_min = 2.0 * PROCESSING["emg_band_hz"][1]
    if emg_rate <= nyquist_min:
        raise RecordingError(
            f"meta.json: emg.sample_rate_hz must exceed {nyquist_min:g} Hz for the "
            f"{PROCESSING['emg_band_hz'][1]:g} Hz band edge (got {emg_rate:g})"
        )
    unit = emg.get("unit")
    if not isinstance(unit, str) or not unit.strip():
        raise RecordingError(f"meta.json: emg.unit must be a non-empty string such as 'mV' (got {unit!r})")
    muscle = emg.get("muscle", "vastus_lateralis")
    if not isinstance(muscle, str) or not muscle.strip():
        raise RecordingError(f"meta.json: emg.muscle must be a non-empty string (got {muscle!r})")
    rest = emg.get("rest", 0.0)
    if isinstance(rest, bool) or not isinstance(rest, (int, float)) or not math.isfinite(rest) or rest < 0:
        raise RecordingError(f"meta.json: emg.rest must be a number >= 0 (got {rest!r})")
    has_mvc, has_trial = "mvc" in emg, "mvc_trial" in emg
    if has_mvc == has_trial:
        raise RecordingError("meta.json: give exactly one of emg.mvc (a number) or emg.mvc_trial (a CSV file)")
    if has_mvc:
        mvc = _positive(emg, "emg.", "mvc")
        mvc_source = "emg.mvc"
    else:
        trial = emg["mvc_trial"]
        if not isinstance(trial, str) or "/" in trial or "\\" in trial or not trial.endswith(".csv"):
            raise RecordingError(f"meta.json: emg.mvc_trial must be a CSV file name in the folder (got {trial!r})")
        d = _read_csv(root / trial, EMG_COLUMNS, emg_rate, "emg.sample_rate_hz")
        mvc = float(np.max(envelope(d["emg"], emg_rate)))
        mvc_source = f"max envelope of {trial}"
    if not mvc > rest:
        raise RecordingError(f"meta.json: emg.mvc ({mvc:g}) must exceed emg.rest ({rest:g})")

    knee = _section(meta, "knee")
    _no_unknown(knee, ["sample_rate_hz", "angle_unit", "torque_unit"], "knee.")
    knee_rate = _positive(knee, "knee.", "sample_rate_hz")
    angle_unit = knee.get("angle_unit")
    if angle_unit not in ("rad", "deg"):
        raise RecordingError(f"meta.json: knee.angle_unit must be 'rad' or 'deg' (got {angle_unit!r})")
    torque_unit = knee.get("torque_unit")
    if torque_unit != "N*m":
        raise RecordingError(f"meta.json: knee.torque_unit must be 'N*m' (got {torque_unit!r})")

    motions_meta = meta.get("motions")
    if not isinstance(motions_meta, list) or not motions_meta:
        raise RecordingError("meta.json: motions must be a non-empty list")
    motions: List[Motion] = []
    seen = set()
    for i, m in enumerate(motions_meta):
        if not isinstance(m, dict):
            raise RecordingError(f"meta.json: motions[{i}] must be an object")
        _no_unknown(m, ["id", "description"], f"motions[{i}].")
        mid = m.get("id")
        if not isinstance(mid, str) or not _ID.match(mid):
            raise RecordingError(f"meta.json: motions[{i}].id must match [A-Za-z0-9_-]{{1,32}} (got {mid!r})")
        if mid in seen:
            raise RecordingError(f"meta.json: motions[{i}].id {mid!r} is repeated")
        seen.add(mid)
        e = _read_csv(root / f"{mid}_emg.csv", EMG_COLUMNS, emg_rate, "emg.sample_rate_hz")
        k = _read_csv(root / f"{mid}_knee.csv", KNEE_COLUMNS, knee_rate, "knee.sample_rate_hz")
        scale = math.pi / 180.0 if angle_unit == "deg" else 1.0
        motions.append(
            Motion(
                id=mid,
                description=str(m.get("description", "")),
                t_emg=e["t"],
                emg=e["emg"],
                t_knee=k["t"],
                knee_angle=k["knee_angle"] * scale,
                knee_torque=k["knee_torque"],
                knee_internal_torque=k["knee_internal_torque"],
            )
        )
    return Recording(
        path=root,
        subject_id=sid,
        height_m=height,
        mass_kg=mass,
        muscle=muscle,
        emg_unit=unit,
        emg_rate_hz=emg_rate,
        knee_rate_hz=knee_rate,
        mvc=mvc,
        rest=float(rest),
        mvc_source=mvc_source,
        motions=motions,
    )


def write_recording(path: os.PathLike | str, meta: dict, motions: Dict[str, Dict[str, np.ndarray]]) -> Path:
    """Writes a recording folder: ``meta.json`` and, for each motion id, ``<id>_emg.csv``
    (keys t_emg, emg) and ``<id>_knee.csv`` (keys t_knee, knee_angle, knee_torque,
    knee_internal_torque). ``meta['motions']`` is filled from ``motions`` if absent."""
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    meta = dict(meta)
    meta.setdefault("format", RECORDING_FORMAT)
    meta.setdefault("format_version", RECORDING_FORMAT_VERSION)
    meta.setdefault("motions", [{"id": mid} for mid in motions])
    (root / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    for mid, d in motions.items():
        with (root / f"{mid}_emg.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(EMG_COLUMNS)
            w.writerows(zip((repr(float(v)) for v in d["t_emg"]), (repr(float(v)) for v in d["emg"])))
        with (root / f"{mid}_knee.csv").open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(KNEE_COLUMNS)
            cols = [d["t_knee"], d["knee_angle"], d["knee_torque"], d["knee_internal_torque"]]
            w.writerows([repr(float(v)) for v in row] for row in zip(*cols))
    return root


# ----------------------------------------------------------------------------- processing


def envelope(emg: np.ndarray, fs: float) -> np.ndarray:
    """Fig. 5 up to the envelope: band-pass 20-450 Hz (N = 4, causal), rectify, low-pass 1 Hz
    (N = 2, zero phase)."""
    band = _signal.butter(PROCESSING["emg_band_order"], PROCESSING["emg_band_hz"], btype="bandpass", fs=fs)
    low = _signal.butter(PROCESSING["envelope_order"], PROCESSING["envelope_cutoff_hz"], btype="low", fs=fs)
    return _signal.sosfiltfilt(low, _signal.rectify(_signal.sosfilt(band, np.asarray(emg, dtype=np.float64))))


def activation(emg: np.ndarray, fs: float, mvc: float, rest: float = 0.0) -> np.ndarray:
    """Muscle activation M (eq 7) of raw EMG: the envelope normalized by the MVC, the rest level
    taken off in power (``exo_sim::record::emg_normalization``, the simulator's and the
    experiments' normalisation)."""
    return _signal.normalize_mvc(envelope(emg, fs), mvc, rest, subtract="power")


def motion_samples(rec: Recording, motion: Motion) -> Tuple[np.ndarray, np.ndarray]:
    """Inputs X (n, 2) = (knee internal torque N*m, knee flexion angle rad) and targets M at the
    knee timestamps that lie within the EMG recording."""
    m = activation(motion.emg, rec.emg_rate_hz, rec.mvc, rec.rest)
    inside = (motion.t_knee >= motion.t_emg[0]) & (motion.t_knee <= motion.t_emg[-1])
    if inside.sum() < 4:
        raise RecordingError(
            f"{motion.id}: the knee timestamps ({motion.t_knee[0]:g}..{motion.t_knee[-1]:g} s) do not "
            f"overlap the EMG timestamps ({motion.t_emg[0]:g}..{motion.t_emg[-1]:g} s)"
        )
    t = motion.t_knee[inside]
    y = _signal.resample_to(motion.t_emg, m, t)
    X = np.column_stack([motion.knee_internal_torque[inside], motion.knee_angle[inside]])
    return X, y


def split_halves(
    X: np.ndarray, y: np.ndarray, points: int, motion_id: str = ""
) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """First half for training, second half for testing; ``points`` equally spaced samples of
    each half (Sec. III-B)."""
    n = len(y)
    half = n // 2
    if half < points:
        raise RecordingError(
            f"{motion_id}: {n} knee samples give halves of {half}, fewer than --points-per-pattern {points}"
        )
    i_train = np.asarray(_signal.equally_spaced(half, points), dtype=np.int64)
    i_test = half + np.asarray(_signal.equally_spaced(n - half, points), dtype=np.int64)
    return X[i_train], y[i_train], X[i_test], y[i_test]


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Eq 31."""
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


# ----------------------------------------------------------------------------- fitting


def _progress_regressor(stream: Optional[IO[str]]):
    from sklearn.gaussian_process import GaussianProcessRegressor

    class ProgressGaussianProcessRegressor(GaussianProcessRegressor):
        """GaussianProcessRegressor that reports each optimizer run's progress on ``stream``."""

        _progress_stream: Optional[IO[str]] = stream
        _progress_run = 0

        def _constrained_optimization(self, obj_func, initial_theta, bounds):
            self._progress_run += 1
            run, total = self._progress_run, self.n_restarts_optimizer + 1
            evals = [0]
            start = time.monotonic()
            out = self._progress_stream

            def wrapped(theta, eval_gradient=True):
                result = obj_func(theta, eval_gradient=eval_gradient)
                evals[0] += 1
                if out is not None:
                    lml = -(result[0] if eval_gradient else result)
                    out.write(
                        f"\r  optimizer run {run}/{total}: {evals[0]} evaluations, "
                        f"log marginal likelihood {lml:.2f}, {time.monotonic() - start:.1f} s   "
                    )
                    out.flush()
                return result

            result = super()._constrained_optimization(wrapped, initial_theta, bounds)
            if out is not None:
                out.write("\n")
                out.flush()
            return result

    return ProgressGaussianProcessRegressor


def make_regressor(X: np.ndarray, restarts: int, seed: int, progress: Optional[IO[str]] = None):
    """The paper's regressor: ConstantKernel * RBF(per-input length scales) + WhiteKernel,
    normalize_y, hyperparameters by maximum log marginal likelihood with ``restarts`` restarts."""
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    spread = np.std(X, axis=0)
    spread[spread <= 0] = 1.0
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(length_scale=spread, length_scale_bounds=(1e-3, 1e4)) + WhiteKernel(
        1e-2, (1e-6, 1.0)
    )
    cls = _progress_regressor(progress)
    return cls(kernel, normalize_y=True, n_restarts_optimizer=restarts, random_state=seed)


def default_report_path(model_path: Path) -> Path:
    """``s1.gpr.json`` -> ``s1.gpr.report.json``."""
    name = model_path.name
    stem = name[: -len(".json")] if name.endswith(".json") else name
    return model_path.with_name(stem + ".report.json")


def format_table(report: dict) -> str:
    """Table I layout: rows Train/Test, columns per motion and Total."""
    ids = list(report["motions"])
    head = f"{'':6}" + "".join(f"{m:>8}" for m in ids) + f"{'Total':>8}"
    lines = [f"RMSE of measured and estimated muscle activation (subject {report['subject_id']})", head]
    for split in ("train", "test"):
        row = [report["motions"][m][f"rmse_{split}"] for m in ids] + [report["total"][f"rmse_{split}"]]
        lines.append(f"{split.capitalize():6}" + "".join(f"{v:8.3f}" for v in row))
    return "\n".join(lines)


def train(
    recording: os.PathLike | str,
    out: os.PathLike | str,
    *,
    subject: Optional[str] = None,
    restarts: int = 2,
    seed: int = 0,
    points_per_pattern: int = 250,
    report_path: Optional[os.PathLike | str] = None,
    progress: Optional[IO[str]] = None,
) -> dict:
    """Runs the whole pipeline; writes the model and the JSON report; returns the report."""
    if restarts < 0:
        raise ValueError(f"restarts must be >= 0 (got {restarts})")
    if points_per_pattern < 2:
        raise ValueError(f"points_per_pattern must be >= 2 (got {points_per_pattern})")
    import sklearn

    from exo.gpr import GprModel

    def say(msg: str) -> None:
        if progress is not None:
            progress.write(msg + "\n")
            progress.flush()

    out = Path(out)
    report_file = Path(report_path) if report_path is not None else default_report_path(out)
    say(f"reading {recording}")
    rec = read_recording(recording)
    subject_id = subject or rec.subject_id
    splits = {}
    for motion in rec.motions:
        X, y = motion_samples(rec, motion)
        splits[motion.id] = split_halves(X, y, points_per_pattern, motion.id)
        say(f"  {motion.id}: {len(y)} samples at {rec.knee_rate_hz:g} Hz -> {points_per_pattern} train + {points_per_pattern} test")
    X_train = np.vstack([s[0] for s in splits.values()])
    y_train = np.concatenate([s[1] for s in splits.values()])
    say(f"fitting the GPR on {len(y_train)} points ({restarts} optimizer restarts, seed {seed})")
    est = make_regressor(X_train, restarts, seed, progress)
    start = time.monotonic()
    est.fit(X_train, y_train)
    fit_seconds = time.monotonic() - start
    say(f"fitted in {fit_seconds:.1f} s: {est.kernel_}")

    motions: Dict[str, Any] = {}
    all_err = {"train": [], "test": []}
    for mid, (Xtr, ytr, Xte, yte) in splits.items():
        ptr, pte = est.predict(Xtr), est.predict(Xte)
        motions[mid] = {
            "n_train": int(len(ytr)),
            "n_test": int(len(yte)),
            "rmse_train": rmse(ptr, ytr),
            "rmse_test": rmse(pte, yte),
        }
        all_err["train"].append(ptr - ytr)
        all_err["test"].append(pte - yte)
    total = {
        "n_train": int(sum(m["n_train"] for m in motions.values())),
        "n_test": int(sum(m["n_test"] for m in motions.values())),
        "rmse_train": float(np.sqrt(np.mean(np.concatenate(all_err["train"]) ** 2))),
        "rmse_test": float(np.sqrt(np.mean(np.concatenate(all_err["test"]) ** 2))),
    }
    processing = dict(PROCESSING, mvc=rec.mvc, mvc_source=rec.mvc_source, rest=rec.rest, emg_unit=rec.emg_unit)
    settings = {"points_per_pattern": points_per_pattern, "restarts": restarts, "seed": seed}
    report = {
        "subject_id": subject_id,
        "recording": str(recording),
        "model": out.name,
        "created_at": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "sklearn_version": sklearn.__version__,
        "kernel": repr(est.kernel_),
        "log_marginal_likelihood": float(est.log_marginal_likelihood_value_),
        "fit_seconds": fit_seconds,
        "inputs": {"names": INPUT_NAMES, "units": INPUT_UNITS},
        "settings": settings,
        "processing": processing,
        "subject": {"height_m": rec.height_m, "mass_kg": rec.mass_kg, "muscle": rec.muscle},
        "motions": motions,
        "total": total,
    }
    model = GprModel.from_sklearn(
        est,
        subject_id,
        input_names=INPUT_NAMES,
        input_units=INPUT_UNITS,
        training={
            "pipeline": "exo.train (Fig. 5, Sec. III-A/B)",
            "recording": str(recording),
            "motions": list(motions),
            "settings": settings,
            "processing": processing,
            "subject": report["subject"],
            "rmse": {"motions": motions, "total": total},
        },
    )
    # The certified std table (format 3): the device loads the model without an
    # eigendecomposition (milliseconds instead of seconds for 1000 points).
    model._m.precompute_std_table()
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    report_file.write_text(json.dumps(report, indent=2) + "\n")
    say(f"wrote {out} and {report_file}")
    return report


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Console entry point of ``exo-train`` and ``python -m exo.train``."""
    p = argparse.ArgumentParser(
        prog="exo-train",
        description="Fit a subject's muscle-activation GPR (Fig. 5 of the MFAC paper) from a recording "
        "folder (docs/recording-format.md) and export the exo model file.",
    )
    p.add_argument("recording", help="recording folder (meta.json + per-motion CSV files)")
    p.add_argument("--out", required=True, help="model file to write (JSON, exo-gpr-model v1)")
    p.add_argument("--subject", help="subject id stored in the model (default: meta.json subject.id)")
    p.add_argument("--restarts", type=int, default=2, help="optimizer restarts (default 2)")
    p.add_argument("--seed", type=int, default=0, help="random_state of the restarts (default 0)")
    p.add_argument(
        "--points-per-pattern", type=int, default=250, help="equally spaced points per motion and half (default 250)"
    )
    p.add_argument("--report", help="report JSON path (default: beside the model, *.report.json)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    args = p.parse_args(argv)
    try:
        report = train(
            args.recording,
            args.out,
            subject=args.subject,
            restarts=args.restarts,
            seed=args.seed,
            points_per_pattern=args.points_per_pattern,
            report_path=args.report,
            progress=None if args.quiet else sys.stderr,
        )
    except (ValueError, OSError) as e:
        print(f"exo-train: error: {e}", file=sys.stderr)
        return 1
    print(format_table(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
