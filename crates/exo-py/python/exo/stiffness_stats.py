"""The statistics of the stiffness-command study: Borzelli et al., "Identification of the best
strategy to command variable stiffness using electromyographic signals" (J. Neural Eng. 2020,
``emg-stiffness-command-strategies.md``), Sec. 2.8, on the CSV tables that
``exo experiment stiffness`` writes. SciPy and statsmodels stand in for the paper's GraphPad
Prism 5.

| measure (paper section)                       | test (Sec. 2.8)                                   | here                     |
|-----------------------------------------------|---------------------------------------------------|--------------------------|
| MVT_Fi, MVT_Ei (Sec. 2.3, results 3.1)        | one-way RM ANOVA over sessions                    | ``statsmodels`` AnovaRM  |
| task error (2.4, 3.2), metabolic cost (2.5, 3.3) | two-way RM ANOVA (session x repetition), then paired t-tests per pair of sessions | AnovaRM, ``scipy.stats.ttest_rel`` |
| median-frequency slope (2.7, 3.4)             | one-way RM ANOVA over sessions, paired t-tests    | least-squares slope, AnovaRM, ttest_rel |
| perceived fatigue PF_i, PF_f (2.6, 3.5)       | Friedman; Wilcoxon signed-rank on PF_f per pair   | ``friedmanchisquare``, ``wilcoxon`` |

Choices the paper leaves open, made here:

- Task error and metabolic cost use repetitions 2..6 only: Sec. 2.4 drops the first (the
  familiarisation), Sec. 2.5 does the same. The two-way ANOVA has one value per participant,
  session and repetition; its paired t-tests pair the two sessions' values by (participant,
  repetition) over repetitions 2..6 (n = participants x 5), the natural reading of Fig. 8(B)/9(B),
  "mean +- std among all participants and repetitions".
- The median-frequency slope is the least-squares slope of ``median_frequency_hz`` over the
  repetition number (Hz per repetition), of the FCR in the flexion task and of the ECR in the
  extension task, one per participant and session (Sec. 2.7); its t-tests pair by participant.
- MVT magnitudes: the paper's flexion torques are negative, so every MVT is taken as its absolute
  value (the ANOVA's F is the same for an all-negative column; the means are magnitudes).
- Post-hoc tests are uncorrected for multiple comparisons, as in the paper. Wilcoxon uses SciPy's
  defaults: zero differences dropped (``zero_method="wilcox"``, Prism 5's convention), the exact
  null distribution for n <= 50 without ties or zeros, exhaustive permutations for n <= 13 with
  them. Standard deviations are sample ones (``ddof=1``).
- Degenerate data never raise: an ANOVA or Friedman test with fewer than the levels it needs, or
  data with no variation within participants, reports ``None`` for its numbers and a ``"note"``;
  a post-hoc pair whose values are all equal reports ``p = 1.0`` and the note ``"identical"``.
  Sessions absent from a file are left out of its tests (every participant must have every
  session that the file has).

Use::

    python -m exo.stiffness_stats DIR    # writes DIR/statistics.json and DIR/statistics.md

or ``report_markdown(analyse(load(DIR)))`` from Python. Needs the ``stats`` extra
(``pip install exo[stats]``: SciPy and statsmodels).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

__all__ = [
    "FILES",
    "FIRST_REPETITION_KEPT",
    "MAX_FILE_BYTES",
    "PAPER",
    "SESSIONS",
    "Tables",
    "analyse",
    "load",
    "main",
    "report_markdown",
]

#: The study's sessions, in the paper's order (which is also the order of every output).
SESSIONS: Tuple[str, ...] = ("Baseline", "Proportional", "Integral 1s", "Integral 2s", "Control")
#: The four tables ``exo experiment stiffness`` writes.
FILES: Tuple[str, ...] = ("tracking.csv", "isometric.csv", "borg.csv", "mvt.csv")
#: A file larger than this is refused before it is read.
MAX_FILE_BYTES = 50 * 1024 * 1024

PAPER = "Borzelli et al., J. Neural Eng. 2020 (emg-stiffness-command-strategies.md), Sec. 2.8"
#: Sec. 2.4/2.5: the first tracking repetition is excluded from every test of the tracking measures.
FIRST_REPETITION_KEPT = 2

# (column, kind, bounds or choices). Kinds: "id" (integer >= 1), "session", "int" (integer in
# [lo, hi]), "float" (finite), "bounded" (finite in [lo, hi]), "choice".
_Column = Tuple[str, str, Any]
_SCHEMA: Dict[str, List[_Column]] = {
    "tracking.csv": [
        ("participant", "id", None),
        ("session", "session", None),
        ("day", "int", (1, 5)),
        ("repetition", "int", (1, 6)),
        ("task_error_deg", "float", None),
        ("metabolic_cost", "float", None),
        ("mean_co_contraction", "float", None),
        ("mean_scale", "float", None),
    ],
    "isometric.csv": [
        ("participant", "id", None),
        ("session", "session", None),
        ("repetition", "int", (1, 7)),
        ("task", "choice", ("flexion", "extension")),
        ("muscle", "choice", ("FCR", "ECR")),
        ("median_frequency_hz", "float", None),
    ],
    "borg.csv": [
        ("participant", "id", None),
        ("session", "session", None),
        ("pf_initial", "bounded", (0.0, 10.0)),
        ("pf_final", "bounded", (0.0, 10.0)),
    ],
    "mvt.csv": [
        ("participant", "id", None),
        ("session", "session", None),
        ("mvt_flexion_initial_nm", "float", None),
        ("mvt_extension_initial_nm", "float", None),
        ("mvt_flexion_final_nm", "float", None),
        ("mvt_extension_final_nm", "float", None),
    ],
}
# The columns that identify a row of each table (one row per key).
_KEYS: Dict[str, List[str]] = {
    "tracking.csv": ["participant", "session", "repetition"],
    "isometric.csv": ["participant", "session", "repetition", "task", "muscle"],
    "borg.csv": ["participant", "session"],
    "mvt.csv": ["participant", "session"],
}
# Sec. 2.7: the muscle whose median frequency is regressed, and in which isometric task.
_SLOPE_TASK = {"FCR": "flexion", "ECR": "extension"}
_MVT_MEASURES = {
    "flexion_initial": "mvt_flexion_initial_nm",
    "extension_initial": "mvt_extension_initial_nm",
    "flexion_final": "mvt_flexion_final_nm",
    "extension_final": "mvt_extension_final_nm",
}
_MVT_ANOVA = ("flexion_initial", "extension_initial")  # Sec. 3.1 compares the initial ones.


@dataclass(frozen=True)
class Tables:
    """The four tables of one run, validated, sorted by participant, session (paper order) and the
    rest of their key; the columns are those of the schema, in its order."""

    tracking: pd.DataFrame
    isometric: pd.DataFrame
    borg: pd.DataFrame
    mvt: pd.DataFrame


# ---------------------------------------------------------------------------------------------
# Loading and validation


def load(directory: Union[str, os.PathLike]) -> Tables:
    """Read and validate ``tracking.csv``, ``isometric.csv``, ``borg.csv`` and ``mvt.csv`` in
    ``directory``. Raises ``ValueError`` naming the file and the problem: a missing or unreadable
    file, one over 50 MB, a missing column, an unknown session or task or muscle, a non-numeric,
    non-finite or out-of-range value, a duplicated row, a participant without a session that the
    file has, or (tracking) a participant and session without a repetition that others have."""
    root = Path(directory)
    frames = {name: _read(root / name) for name in FILES}
    return Tables(
        tracking=frames["tracking.csv"],
        isometric=frames["isometric.csv"],
        borg=frames["borg.csv"],
        mvt=frames["mvt.csv"],
    )


def _read(path: Path) -> pd.DataFrame:
    name = path.name
    if not path.is_file():
        raise ValueError(f"{path}: missing file")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{path}: {size} bytes, over the {MAX_FILE_BYTES // (1024 * 1024)} MB limit")
    try:
        raw = pd.read_csv(path, dtype=str, keep_default_na=False, encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not UTF-8 ({e.reason} at byte {e.start})") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as e:
        raise ValueError(f"{path}: not a CSV table ({_one_line(str(e))})") from None
    schema = _SCHEMA[name]
    missing = [c for c, _, _ in schema if c not in raw.columns]
    if missing:
        raise ValueError(f"{path}: missing column {', '.join(repr(c) for c in missing)}")
    if raw.empty:
        raise ValueError(f"{path}: no rows")
    df = pd.DataFrame({c: _column(path, raw[c], kind, arg) for c, kind, arg in schema})
    _check_design(path, df, _KEYS[name])
    if name == "tracking.csv":
        _check_grid(path, df)
    if name == "isometric.csv":
        _check_isometric(path, df)
    order = {s: i for i, s in enumerate(SESSIONS)}
    keys = _KEYS[name]
    df = df.sort_values(keys, key=lambda c: c.map(order) if c.name == "session" else c)
    return df.reset_index(drop=True)


def _column(path: Path, text: pd.Series, kind: str, arg: Any) -> pd.Series:
    name = text.name
    if kind == "session" or kind == "choice":
        allowed = SESSIONS if kind == "session" else arg
        bad = ~text.isin(allowed)
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            what = "session" if kind == "session" else f"value in column {name!r}"
            raise ValueError(
                f"{path}: unknown {what} {text.iloc[i]!r} (line {i + 2}); "
                f"expected one of {', '.join(repr(a) for a in allowed)}"
            )
        return text.astype(object)
    values = np.empty(len(text))
    for i, s in enumerate(text):
        try:
            values[i] = float(s)  # exact, unlike a fast CSV float parser
        except ValueError:
            if not s.strip():
                raise ValueError(f"{path}: missing (empty) value in column {name!r} (line {i + 2})") from None
            raise ValueError(f"{path}: non-numeric value {s!r} in column {name!r} (line {i + 2})") from None
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{path}: non-finite value {text.iloc[i]!r} in column {name!r} (line {i + 2})")
    if kind in ("id", "int"):
        lo, hi = (1, math.inf) if kind == "id" else arg
        bad = (values != np.round(values)) | (values < lo) | (values > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            want = "an integer >= 1" if kind == "id" else f"an integer in {lo}..{hi}"
            raise ValueError(f"{path}: {name} {text.iloc[i]!r} (line {i + 2}) is not {want}")
        return pd.Series(values.astype(np.int64), name=name)
    if kind == "bounded":
        lo, hi = arg
        bad = (values < lo) | (values > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{path}: {name} {text.iloc[i]!r} (line {i + 2}) is outside [{lo:g}, {hi:g}]")
    return pd.Series(values, name=name)


def _check_design(path: Path, df: pd.DataFrame, keys: List[str]) -> None:
    """Every participant has every session the file has, and no key appears twice."""
    present = set(df["session"])
    sessions = [s for s in SESSIONS if s in present]
    have = df.groupby("participant")["session"].agg(set)
    for participant, got in have.items():
        for s in sessions:
            if s not in got:
                raise ValueError(f"{path}: participant {participant} has no rows for session {s!r}")
    dup = df.duplicated(keys)
    if dup.any():
        i = int(np.flatnonzero(dup.to_numpy())[0])
        row = ", ".join(f"{k} {_plain(df[k].iloc[i])!r}" for k in keys)
        raise ValueError(f"{path}: duplicate row for {row} (line {i + 2})")


def _check_grid(path: Path, df: pd.DataFrame) -> None:
    """tracking.csv: the same repetitions for every participant and session (the two-way ANOVA
    needs a balanced design)."""
    reps = sorted(set(df["repetition"]))
    for (participant, session), got in df.groupby(["participant", "session"])["repetition"]:
        lacking = sorted(set(reps) - set(got))
        if lacking:
            raise ValueError(
                f"{path}: participant {participant}, session {session!r} lacks repetition "
                f"{', '.join(map(str, lacking))} (others have {', '.join(map(str, reps))})"
            )


def _check_isometric(path: Path, df: pd.DataFrame) -> None:
    """isometric.csv: both muscles in every repetition of a task, and the two slopes' data
    (FCR in flexion, ECR in extension) over at least two repetitions per participant and session."""
    muscles = df.groupby(["participant", "session", "repetition", "task"])["muscle"].agg(set)
    for (participant, session, rep, task), got in muscles.items():
        if got != {"FCR", "ECR"}:
            lacking = sorted({"FCR", "ECR"} - got)
            raise ValueError(
                f"{path}: participant {participant}, session {session!r}, repetition {rep}, "
                f"task {task!r} lacks muscle {', '.join(lacking)}"
            )
    for (participant, session), part in df.groupby(["participant", "session"]):
        for muscle, task in _SLOPE_TASK.items():
            n = part.loc[(part["muscle"] == muscle) & (part["task"] == task), "repetition"].nunique()
            if n < 2:
                raise ValueError(
                    f"{path}: participant {participant}, session {session!r} has {n} {task} "
                    f"repetition(s) of the {muscle}; its median-frequency slope needs at least 2"
                )


# ---------------------------------------------------------------------------------------------
# Statistics


def analyse(tables: Tables) -> Dict[str, Any]:
    """The paper's statistics (Sec. 2.8) on ``tables``, as a JSON-serialisable dict (NaN and
    infinities become ``None``, with a ``"note"`` saying why)::

        {"meta": {...},
         "mvt": {"flexion_initial": {"anova": {"session": EFFECT}, "means": MEANS},
                 "extension_initial": {...}, "flexion_final": {"means": MEANS},
                 "extension_final": {"means": MEANS}},
         "task_error": {"repetitions": [2, ..., 6],
                        "anova": {"session": EFFECT, "repetition": EFFECT,
                                  "session:repetition": EFFECT},
                        "pairs": [{"a", "b", "t", "p", "n", "mean_difference"}, ...],
                        "means": MEANS},
         "metabolic_cost": {... as task_error},
         "slope": {"FCR": {"task": "flexion", "anova": {"session": EFFECT}, "pairs": [...],
                           "means": MEANS, "participants": [...], "values": {session: [...]}},
                   "ECR": {...}},
         "borg": {"friedman_initial": {"statistic", "p", "n", "k"}, "friedman_final": {...},
                  "pairs": [{"a", "b", "statistic", "p", "n", "n_nonzero"}, ...],
                  "means": MEANS (pf_final), "means_initial": MEANS}}

    with EFFECT = {"F", "p", "df_num", "df_den"} and MEANS = {session: {"mean", "std", "n"}}.
    Pairs run over every two sessions present, ``a`` before ``b`` in the paper's order; the
    differences are ``a - b``."""
    try:
        import scipy
        import statsmodels
    except ImportError as e:  # pragma: no cover - the extra is installed in the tests
        raise ImportError(f"exo.stiffness_stats needs SciPy and statsmodels: pip install 'exo[stats]' ({e})") from e

    participants = sorted(set(tables.tracking["participant"]))
    result: Dict[str, Any] = {
        "meta": {
            "paper": PAPER,
            "participants": len(participants),
            "sessions": _sessions(tables.tracking),
            "first_repetition_kept": FIRST_REPETITION_KEPT,
            "std": "sample standard deviation (ddof=1)",
            "scipy": scipy.__version__,
            "statsmodels": statsmodels.__version__,
        },
        "mvt": _mvt(tables.mvt),
        "task_error": _tracking_measure(tables.tracking, "task_error_deg"),
        "metabolic_cost": _tracking_measure(tables.tracking, "metabolic_cost"),
        "slope": _slopes(tables.isometric),
        "borg": _borg(tables.borg),
    }
    return result


def _sessions(df: pd.DataFrame) -> List[str]:
    present = set(df["session"])
    return [s for s in SESSIONS if s in present]


def _mvt(mvt: pd.DataFrame) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    data = mvt[["participant", "session"]].copy()
    for measure, column in _MVT_MEASURES.items():
        data[measure] = mvt[column].abs()
        entry: Dict[str, Any] = {}
        if measure in _MVT_ANOVA:
            entry["anova"] = _rm_anova(data, measure, ["session"])
        entry["means"] = _means(data, measure)
        out[measure] = entry
    return out


def _tracking_measure(tracking: pd.DataFrame, column: str) -> Dict[str, Any]:
    kept = tracking[tracking["repetition"] >= FIRST_REPETITION_KEPT]
    reps = sorted(int(r) for r in set(kept["repetition"]))
    wide = kept.pivot(index=["participant", "repetition"], columns="session", values=column)
    return {
        "repetitions": reps,
        "anova": _rm_anova(kept, column, ["session", "repetition"]),
        "pairs": _pairs(wide, _sessions(kept), _ttest),
        "means": _means(kept, column),
    }


def _slopes(isometric: pd.DataFrame) -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for muscle, task in _SLOPE_TASK.items():
        part = isometric[(isometric["muscle"] == muscle) & (isometric["task"] == task)]
        rows = []
        for (participant, session), g in part.groupby(["participant", "session"], sort=False):
            slope = np.polyfit(g["repetition"].to_numpy(float), g["median_frequency_hz"].to_numpy(), 1)[0]
            rows.append((participant, session, float(slope)))
        slopes = pd.DataFrame(rows, columns=["participant", "session", "slope"])
        wide = slopes.pivot(index="participant", columns="session", values="slope")
        sessions = _sessions(slopes)
        out[muscle] = {
            "task": task,
            "unit": "Hz per repetition",
            "anova": _rm_anova(slopes, "slope", ["session"]),
            "pairs": _pairs(wide, sessions, _ttest),
            "means": _means(slopes, "slope"),
            "participants": [int(p) for p in wide.index],
            "values": {s: [_num(v) for v in wide[s]] for s in sessions},
        }
    return out


def _borg(borg: pd.DataFrame) -> Dict[str, Any]:
    sessions = _sessions(borg)
    initial = borg.pivot(index="participant", columns="session", values="pf_initial")
    final = borg.pivot(index="participant", columns="session", values="pf_final")
    return {
        "friedman_initial": _friedman(initial, sessions),
        "friedman_final": _friedman(final, sessions),
        "pairs": _pairs(final, sessions, _wilcoxon),
        "means": _means(borg, "pf_final"),
        "means_initial": _means(borg, "pf_initial"),
    }


def _rm_anova(df: pd.DataFrame, depvar: str, within: List[str]) -> Dict[str, Any]:
    """statsmodels' AnovaRM (subject = participant); each effect {F, p, df_num, df_den} or Nones
    and a note when the design or the data cannot give one."""
    from statsmodels.stats.anova import AnovaRM

    terms = list(within) + ([":".join(within)] if len(within) == 2 else [])
    note = None
    levels = {w: df[w].nunique() for w in within}
    few = [w for w, n in levels.items() if n < 2]
    if few:
        note = f"needs at least 2 levels of {', '.join(few)} (has {', '.join(str(levels[w]) for w in few)})"
    elif df["participant"].nunique() < 2:
        note = "needs at least 2 participants"
    else:
        y = df[depvar].to_numpy(float)
        centred = y - df.groupby("participant")[depvar].transform("mean").to_numpy(float)
        if np.max(np.abs(centred)) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            note = "no variation within participants (constant values): F undefined"
    if note is None:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                table = AnovaRM(df, depvar, "participant", within=list(within)).fit().anova_table
        except ValueError as e:
            note = f"AnovaRM: {_one_line(str(e))}"
    if note is not None:
        return {t: {"F": None, "p": None, "df_num": None, "df_den": None, "note": note} for t in terms}
    out: Dict[str, Any] = {}
    for t in terms:
        row = table.loc[t]
        effect: Dict[str, Any] = {
            "F": _num(row["F Value"]),
            "p": _num(row["Pr > F"]),
            "df_num": int(round(row["Num DF"])),
            "df_den": int(round(row["Den DF"])),
        }
        if effect["F"] is None or effect["p"] is None:
            effect["F"] = effect["p"] = None
            effect["note"] = "F undefined (no error variance)"
        out[t] = effect
    return out


_PairTest = Callable[[np.ndarray, np.ndarray], Dict[str, Any]]


def _pairs(wide: pd.DataFrame, sessions: Sequence[str], test: _PairTest) -> List[Dict[str, Any]]:
    out = []
    for a, b in combinations(sessions, 2):
        x, y = wide[a].to_numpy(float), wide[b].to_numpy(float)
        out.append({"a": a, "b": b, **test(x, y)})
    return out


def _ttest(x: np.ndarray, y: np.ndarray) -> Dict[str, Any]:
    from scipy.stats import ttest_rel

    d = x - y
    entry: Dict[str, Any] = {"t": None, "p": None, "n": int(len(d)), "mean_difference": _num(np.mean(d))}
    if np.all(d == 0):
        entry.update(p=1.0, note="identical")
    elif len(d) < 2 or np.all(d == d[0]):
        entry["note"] = "the differences have no variance: t undefined"
    else:
        r = ttest_rel(x, y)
        entry.update(t=_num(r.statistic), p=_num(r.pvalue))
        if entry["t"] is None or entry["p"] is None:
            entry.update(t=None, p=None, note="t undefined")
    return entry


def _wilcoxon(x: np.ndarray, y: np.ndarray) -> Dict[str, Any]:
    from scipy.stats import wilcoxon

    d = x - y
    nonzero = int(np.count_nonzero(d))
    entry: Dict[str, Any] = {"statistic": None, "p": None, "n": int(len(d)), "n_nonzero": nonzero}
    if nonzero == 0:
        entry.update(p=1.0, note="identical")
        return entry
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = wilcoxon(x, y)
    except ValueError as e:
        entry["note"] = f"wilcoxon: {_one_line(str(e))}"
        return entry
    entry.update(statistic=_num(r.statistic), p=_num(r.pvalue))
    if entry["statistic"] is None or entry["p"] is None:
        entry.update(statistic=None, p=None, note="Wilcoxon statistic undefined")
    return entry


def _friedman(wide: pd.DataFrame, sessions: Sequence[str]) -> Dict[str, Any]:
    from scipy.stats import friedmanchisquare

    entry: Dict[str, Any] = {"statistic": None, "p": None, "n": int(len(wide)), "k": len(sessions)}
    if len(sessions) < 3:
        entry["note"] = f"needs at least 3 sessions (has {len(sessions)})"
        return entry
    columns = [wide[s].to_numpy(float) for s in sessions]
    if all(np.all(c == columns[0]) for c in columns):
        entry["note"] = "identical: every participant gave every session the same rating"
        return entry
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = friedmanchisquare(*columns)
    entry.update(statistic=_num(r.statistic), p=_num(r.pvalue))
    if entry["statistic"] is None or entry["p"] is None:
        entry.update(statistic=None, p=None, note="Friedman statistic undefined")
    return entry


def _means(df: pd.DataFrame, column: str) -> Dict[str, Dict[str, Any]]:
    out: Dict[str, Dict[str, Any]] = {}
    for s in _sessions(df):
        v = df.loc[df["session"] == s, column].to_numpy(float)
        entry: Dict[str, Any] = {"mean": _num(np.mean(v)), "std": None, "n": int(len(v))}
        if len(v) > 1:
            entry["std"] = _num(np.std(v, ddof=1))
        else:
            entry["note"] = "one value: std undefined"
        out[s] = entry
    return out


def _num(x: Any) -> Optional[float]:
    v = float(x)
    return v if math.isfinite(v) else None


def _plain(v: Any) -> Any:
    """A numpy scalar as the Python value (whose repr is ``3``, not ``np.int64(3)``)."""
    return v.item() if isinstance(v, np.generic) else v


def _one_line(s: str) -> str:
    return " ".join(s.split())


# ---------------------------------------------------------------------------------------------
# Report


def report_markdown(result: Dict[str, Any]) -> str:
    """``analyse``'s result as Markdown tables, one section per measure (Sec. 3.1-3.5); p-values
    to 3 significant digits, F and t to 4."""
    meta = result.get("meta", {})
    lines = [
        "# Statistics of the stiffness-command sessions",
        "",
        f"After {meta.get('paper', PAPER)}: {meta.get('participants', '?')} participants, sessions "
        f"{', '.join(meta.get('sessions', []))}. SciPy {meta.get('scipy', '?')}, statsmodels "
        f"{meta.get('statsmodels', '?')}; std is the {meta.get('std', 'sample standard deviation')}; "
        "post-hoc tests uncorrected, as in the paper.",
        "",
        "## Maximum voluntary torques (Sec. 3.1)",
        "",
        "One-way repeated-measures ANOVA across sessions on the initial MVT magnitudes.",
        "",
    ]
    mvt = result["mvt"]
    lines += _anova_table({f"MVT {k.replace('_', ' ')}": mvt[k]["anova"]["session"] for k in _MVT_ANOVA}, "measure")
    lines += ["", "MVT magnitude, N·m (mean ± std across participants):", ""]
    lines += _means_table({f"{k.replace('_', ' ')}": mvt[k]["means"] for k in _MVT_MEASURES})
    for key, title, unit in (
        ("task_error", "Task error (Sec. 3.2)", "deg"),
        ("metabolic_cost", "Metabolic cost (Sec. 3.3)", "a.u."),
    ):
        m = result[key]
        reps = m.get("repetitions", [])
        span = f"{reps[0]}..{reps[-1]}" if reps else "none"
        lines += [
            "",
            f"## {title}",
            "",
            f"Two-way repeated-measures ANOVA (session x repetition) over repetitions {span}; "
            "paired t-tests pair by (participant, repetition).",
            "",
        ]
        lines += _anova_table(m["anova"], "effect")
        lines += [""] + _pairs_table(m["pairs"], "t")
        lines += ["", f"{unit}, mean ± std across participants and repetitions:", ""]
        lines += _means_table({key.replace("_", " "): m["means"]})
    lines += ["", "## Median-frequency slope (Sec. 3.4)", ""]
    for muscle, m in result["slope"].items():
        lines += [
            f"### {muscle}, isometric {m['task']}",
            "",
            f"Least-squares slope of the median frequency over the repetitions ({m.get('unit', '')}); "
            "one-way repeated-measures ANOVA across sessions; paired t-tests pair by participant.",
            "",
        ]
        lines += _anova_table({"session": m["anova"]["session"]}, "effect")
        lines += [""] + _pairs_table(m["pairs"], "t")
        lines += ["", "Slope, mean ± std across participants:", ""]
        lines += _means_table({"slope": m["means"]})
        lines += [""]
    b = result["borg"]
    lines += [
        "## Perceived fatigue (Sec. 3.5)",
        "",
        "Friedman test across sessions (Borg CR10); Wilcoxon signed-rank on the final rating per pair.",
        "",
        "| rating | χ² | k | n | p | note |",
        "|---|---|---|---|---|---|",
    ]
    for label, key in (("initial", "friedman_initial"), ("final", "friedman_final")):
        f = b[key]
        lines.append(
            f"| {label} | {_g(f['statistic'], 4)} | {f['k']} | {f['n']} | {_g(f['p'], 3)} | {_note(f)} |"
        )
    lines += [""] + _pairs_table(b["pairs"], "statistic")
    lines += ["", "Rating, mean ± std across participants:", ""]
    lines += _means_table({"initial": b["means_initial"], "final": b["means"]})
    return "\n".join(lines) + "\n"


def _anova_table(effects: Dict[str, Dict[str, Any]], label: str) -> List[str]:
    out = [f"| {label} | F | df | p | note |", "|---|---|---|---|---|"]
    for name, e in effects.items():
        df = f"{e['df_num']}, {e['df_den']}" if e.get("df_num") is not None else "—"
        out.append(f"| {name} | {_g(e['F'], 4)} | {df} | {_g(e['p'], 3)} | {_note(e)} |")
    return out


def _pairs_table(pairs: List[Dict[str, Any]], stat: str) -> List[str]:
    head = "t" if stat == "t" else "W"
    out = [f"| session a | session b | {head} | n | p | note |", "|---|---|---|---|---|---|"]
    for q in pairs:
        out.append(f"| {q['a']} | {q['b']} | {_g(q[stat], 4)} | {q['n']} | {_g(q['p'], 3)} | {_note(q)} |")
    return out


def _means_table(columns: Dict[str, Dict[str, Dict[str, Any]]]) -> List[str]:
    sessions = [s for s in SESSIONS if any(s in m for m in columns.values())]
    out = ["| session | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for s in sessions:
        cells = []
        for m in columns.values():
            e = m.get(s)
            cells.append("—" if e is None else f"{_g(e['mean'], 4)} ± {_g(e['std'], 3)} (n = {e['n']})")
        out.append(f"| {s} | " + " | ".join(cells) + " |")
    return out


def _g(x: Optional[float], digits: int) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def _note(entry: Dict[str, Any]) -> str:
    return str(entry.get("note", "")).replace("|", "\\|")


# ---------------------------------------------------------------------------------------------
# Command line


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m exo.stiffness_stats DIR``: write ``DIR/statistics.json`` and
    ``DIR/statistics.md`` and print one line. Exit code 0; 2 with a one-line error on stderr when
    the input is bad; 1 when the output cannot be written."""
    p = argparse.ArgumentParser(
        prog="python -m exo.stiffness_stats",
        description="The statistics of Borzelli et al. 2020 (Sec. 2.8) on the CSV tables of "
        "`exo experiment stiffness`; writes DIR/statistics.json and DIR/statistics.md.",
    )
    p.add_argument("dir", help="the directory holding tracking.csv, isometric.csv, borg.csv and mvt.csv")
    args = p.parse_args(argv)
    prog = "exo.stiffness_stats"
    try:
        result = analyse(load(args.dir))
    except ValueError as e:
        print(f"{prog}: error: {_one_line(str(e))}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"{prog}: error: {_one_line(str(e))}", file=sys.stderr)
        return 1
    root = Path(args.dir)
    try:
        (root / "statistics.json").write_text(json.dumps(result, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        (root / "statistics.md").write_text(report_markdown(result), encoding="utf-8")
    except OSError as e:
        print(f"{prog}: error: cannot write the results: {_one_line(str(e))}", file=sys.stderr)
        return 1
    meta = result["meta"]
    print(
        f"{prog}: wrote {root / 'statistics.json'} and {root / 'statistics.md'} "
        f"({meta['participants']} participants, {len(meta['sessions'])} sessions)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
