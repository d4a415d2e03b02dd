"""The papers' experiments from Python, as pandas DataFrames: the MFAC paper's (Table I; Sec. IV:
Figs. 7, 9, 10), the upper-limb paper's (Sec. 3: Tables 12-13, Figs. 12 and 14) and the
stiffness-command study's (Borzelli et al.: five sessions, Figs. 5 and 8-10).

``run(...)`` runs them with exo-experiment, the same code as ``exo experiment`` (the controller
``exo-controller`` deploys, lock-step, on the simulated subjects), into ``out`` (a temporary
folder if none is given), and reads its files back::

    import exo.experiments
    results = exo.experiments.run("static-squat", subjects=["s1"])
    squat = results["static-squat"]
    squat.summary                      # one row per trial: law, time to V = 0.8, energy ...
    squat.series[("s1", "mfac")]       # the 100 Hz series: tension, p, E, V-GPR, V-EMG, true V ...
    print(squat.report)                # the paper's values beside the simulation's

``run("stiffness")`` runs the stiffness-command study on its nine simulated participants
(``exo_sim::wrist``): ``summary`` is ``tracking.csv`` (one row per participant, session and
tracking block: task error, metabolic cost, co-contraction, perturbation scale), ``cycles`` is
``isometric.csv`` (each isometric block's median frequencies), ``series["borg"]``,
``series["mvt"]``, ``series["slopes"]`` and ``series["example"]`` (participant 1's Fig. 5 block
of every session) the other tables, and ``statistics`` the Sec. 2.8 tests that
``exo.stiffness_stats`` computed (with the ``stats`` extra; None without it).

``run("all")`` runs the six: ``table1`` (Table I: each subject's motions recorded, its GPR
fitted by ``exo-train``, the RMSE per motion and split; its ``summary`` is the table, and the
models it leaves under ``OUT/table1/models`` serve S2 and S3 in the others), the three of
Sec. IV (the periodic ones also have ``cycles``: per-cycle mean power, peak tension, V) and
``upper-limb`` (the exoskeleton's PID and extended fuzzy laws at Table 9's three conditions and
the human alone, on the simulated arm; ``summary`` has one row per (law, condition) with RMSE,
MAE and MAT, eqs 8-10, and ``series[("pid", 3)]`` is a trial's 100 Hz series; beyond the
paper, condition 4, a human tiring over eight raise-and-hold cycles: ``cycles`` per cycle and
``series[("fatigue", "alone" | "deficit" | "pid" | "fuzzy")]`` at 10 Hz with V and the
strength; ``subjects`` and the MFAC settings do not apply to it). Runs are deterministic for a seed, and a re-run into the same ``out`` reuses
every trial whose inputs are unchanged. The GIL is released while the trials run. A refused
setting raises ValueError naming it.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Dict, Iterable, List, Mapping, Optional, Tuple, Union

from exo._exo import _experiment as _native

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["EXPERIMENTS", "ExperimentResult", "run"]

#: The experiments ``run`` knows, in the paper's order.
EXPERIMENTS = ("table1", "static-squat", "periodic-squat", "stairs", "upper-limb", "stiffness")

PathLike = Union[str, "os.PathLike[str]"]


@dataclass
class ExperimentResult:
    """One experiment's results, read from the files it wrote under ``folder``."""

    name: str
    folder: Path
    summary: "pd.DataFrame"
    #: Per-cycle measures of the periodic experiments (empty for the static squat).
    cycles: "pd.DataFrame"
    #: ``(subject, law)`` -> the trial's 100 Hz series, indexed by time ``t_s`` (s); ``law`` is
    #: ``none``, ``constant`` or ``mfac`` (the file's name; ``summary`` labels them ``15%``, ``MFAC``).
    #: For ``upper-limb``: ``(law, condition)``, law ``none``, ``pid`` or ``fuzzy``, condition 1-3.
    #: For ``stiffness``: ``"borg"``, ``"mvt"``, ``"slopes"``, ``"example"``.
    series: Dict[Union[str, Tuple[str, Union[str, int]]], "pd.DataFrame"] = field(repr=False)
    #: ``report.md``: the paper's values beside the simulation's, with the reason of every gap.
    report: str = field(repr=False)
    #: Every file written (data, figures, report).
    files: List[Path] = field(repr=False)
    #: ``stiffness``: ``statistics.json`` as a dict (None when the statistics did not run).
    statistics: Optional[dict] = field(default=None, repr=False)


def _exo_train() -> str:
    """The ``exo-train`` beside this interpreter (the package's console script), else on PATH."""
    import shutil
    import sys

    here = Path(sys.executable).parent / ("exo-train.exe" if os.name == "nt" else "exo-train")
    found = os.environ.get("EXO_TRAIN") or (os.fspath(here) if here.is_file() else shutil.which("exo-train"))
    if not found:
        raise FileNotFoundError("table1 needs exo-train, the console script of this package: pip install 'exo[train]'")
    return found


def _read(name: str, folder: Path, files: List[Path], report: str) -> ExperimentResult:
    import pandas as pd

    if name == "table1":
        table = pd.read_csv(folder / "table1.csv")
        return ExperimentResult(name, folder, table, pd.DataFrame(), {}, report, [Path(f) for f in files])
    if name == "stiffness":
        tables = {k: pd.read_csv(folder / f"{k}.csv") for k in ("borg", "mvt", "slopes")}
        tables["example"] = pd.read_csv(folder / "example-p1.csv")
        stats_path = folder / "statistics.json"
        statistics = json.loads(stats_path.read_text()) if stats_path.is_file() else None
        return ExperimentResult(
            name,
            folder,
            pd.read_csv(folder / "tracking.csv"),
            pd.read_csv(folder / "isometric.csv"),
            tables,
            report,
            [Path(f) for f in files],
            statistics,
        )
    if name == "upper-limb":
        summary = pd.read_csv(folder / "summary.csv")
        trials = {
            (row.law, int(row.condition)): pd.read_csv(folder / row.series).set_index("t_s")
            for row in summary.itertuples()
        }
        for variant in ("alone", "deficit", "pid", "fuzzy"):
            path = folder / f"fatigue-{variant}.csv"
            if path.is_file():
                trials[("fatigue", variant)] = pd.read_csv(path).set_index("t_s")
        cycles_path = folder / "fatigue-cycles.csv"
        cycles = pd.read_csv(cycles_path) if cycles_path.is_file() else pd.DataFrame()
        return ExperimentResult(name, folder, summary, cycles, trials, report, [Path(f) for f in files])
    summary = pd.read_csv(folder / "summary.csv")
    cycles_path = folder / "cycles.csv"
    cycles = pd.read_csv(cycles_path) if cycles_path.is_file() else pd.DataFrame()
    series = {}
    for subject_dir in sorted(p for p in folder.iterdir() if p.is_dir()):
        for csv in sorted(subject_dir.glob("*.csv")):
            frame = pd.read_csv(csv)
            if "t_s" in frame:
                frame = frame.set_index("t_s")
            series[(subject_dir.name, csv.stem)] = frame
    return ExperimentResult(name, folder, summary, cycles, series, report, [Path(f) for f in files])


def run(
    names: Union[str, Iterable[str]] = "all",
    *,
    subjects: Iterable[str] = ("s1",),
    out: Optional[PathLike] = None,
    seed: int = 0,
    threads: int = 0,
    config: Optional[PathLike] = None,
    models: Optional[Mapping[str, PathLike]] = None,
    c_f: Optional[Mapping[str, float]] = None,
    stop_v: float = 0.8,
    periodic_s: Optional[float] = None,
    w_r: Optional[float] = None,
    progress: bool = False,
    participants: int = 9,
    evaluations: int = 150,
) -> Dict[str, ExperimentResult]:
    """Runs the named experiments (``"table1"``, ``"static-squat"``, ``"periodic-squat"``,
    ``"stairs"``, ``"upper-limb"``, a list of them, or ``"all"``) and returns their results by name.

    ``subjects``: of ``s1``, ``s2``, ``s3`` (S2 and S3 need ``models``, trained by ``exo-train``);
    ``out``: the output folder (kept; a temporary one, removed, when None: the DataFrames are
    read before it goes); ``threads``: workers (0: every core); ``config``: the device
    configuration the trials start from (default: the bundled one); ``models`` and ``c_f``: per
    subject, its GPR model file and its C_F of eq 8 (as ``exo calibrate-cf`` gives it);
    ``stop_v``: the static squat's stop level of V-GPR; ``periodic_s``: the periodic trials'
    length (default: the motion's eight cycles); ``w_r``: MFAC's eq 26 weight (default: the
    configuration's); ``progress``: print progress on stderr; ``participants`` and
    ``evaluations``: for ``stiffness``, how many of the nine participants, and each one's
    scorings of their internal model per repetition.
    """
    if isinstance(names, str):
        names = list(EXPERIMENTS) if names == "all" else [names]
    else:
        names = list(names)
    if isinstance(subjects, str):
        subjects = [subjects]
    models = {str(k): os.fspath(v) for k, v in (models or {}).items()}
    c_f = {str(k): float(v) for k, v in (c_f or {}).items()}

    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"experiment must be {', '.join(EXPERIMENTS)} or all, got {unknown[0]!r}")

    def go(folder: Path) -> Dict[str, ExperimentResult]:
        results = {}
        if "table1" in names:
            d, files, report = _native.table1(
                os.fspath(folder), list(subjects), int(seed), _exo_train(), int(threads), bool(progress)
            )
            results["table1"] = _read("table1", Path(d), files, report)
        if "upper-limb" in names:
            d, files, report = _native.upper_limb(os.fspath(folder), int(threads))
            results["upper-limb"] = _read("upper-limb", Path(d), files, report)
        if "stiffness" in names:
            d, files, report, _ = _native.stiffness(
                os.fspath(folder), int(seed), int(participants), int(evaluations), int(threads), sys.executable
            )
            results["stiffness"] = _read("stiffness", Path(d), files, report)
        rest = [n for n in names if n not in ("table1", "upper-limb", "stiffness")]
        if not rest:
            return results
        done = _native.run(
            rest,
            os.fspath(folder),
            list(subjects),
            int(seed),
            int(threads),
            None if config is None else os.fspath(config),
            models,
            c_f,
            float(stop_v),
            None if periodic_s is None else float(periodic_s),
            None if w_r is None else float(w_r),
            bool(progress),
        )
        results.update({name: _read(name, Path(d), files, report) for name, d, files, report in done})
        return results

    if out is not None:
        return go(Path(out))
    with tempfile.TemporaryDirectory(prefix="exo-experiments-") as tmp:
        return go(Path(tmp))
