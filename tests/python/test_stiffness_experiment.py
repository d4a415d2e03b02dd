"""`exo experiment stiffness` end to end with its statistics: the command line runs the five
sessions on the nine simulated participants and `python -m exo.stiffness_stats` (this
interpreter, which has the built package) on its tables. Checked: the statistics files are
written and the report carries them; the statistics are SciPy's on the experiment's own
tables (the paired t-test of the task error, the Friedman test of the final perceived
fatigue); and the Sec. 2.7 slopes of `slopes.csv` are numpy's least-squares slopes of
`isometric.csv`.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

ROOT = Path(__file__).resolve().parents[2]

@pytest.fixture(scope="module")
def study(tmp_path_factory, exo_bin: Path) -> Path:
    out = tmp_path_factory.mktemp("stiffness")
    run = subprocess.run(
        [str(exo_bin), "experiment", "stiffness", "--out", str(out), "--evaluations", "20", "--python", sys.executable],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "statistics not run" not in run.stdout
    return out / "stiffness"


def test_the_statistics_are_written_and_reported(study: Path) -> None:
    for name in ("statistics.json", "statistics.md"):
        assert (study / name).is_file()
    report = (study / "report.md").read_text()
    assert "## Task error (Sec. 3.2)" in report and "## Perceived fatigue (Sec. 3.5)" in report
    assert "The statistics were not run" not in report


def test_the_statistics_are_scipys_on_the_experiments_tables(study: Path) -> None:
    result = json.loads((study / "statistics.json").read_text())
    tracking = pd.read_csv(study / "tracking.csv")
    kept = tracking[tracking.repetition > 1]

    def by(session: str) -> np.ndarray:
        return kept[kept.session == session].sort_values(["participant", "repetition"]).task_error_deg.to_numpy()

    pair = next(p for p in result["task_error"]["pairs"] if (p["a"], p["b"]) == ("Baseline", "Proportional"))
    want = stats.ttest_rel(by("Baseline"), by("Proportional"))
    assert pair["n"] == 45
    assert pair["t"] == pytest.approx(want.statistic, rel=1e-12)
    assert pair["p"] == pytest.approx(want.pvalue, rel=1e-9, abs=1e-300)
    borg = pd.read_csv(study / "borg.csv").pivot(index="participant", columns="session", values="pf_final")
    sessions = ["Baseline", "Proportional", "Integral 1s", "Integral 2s", "Control"]
    friedman = stats.friedmanchisquare(*(borg[s].to_numpy() for s in sessions))
    assert result["borg"]["friedman_final"]["statistic"] == pytest.approx(friedman.statistic, rel=1e-12)


def test_the_slopes_are_least_squares_over_the_isometric_blocks(study: Path) -> None:
    iso = pd.read_csv(study / "isometric.csv")
    slopes = pd.read_csv(study / "slopes.csv")
    for _, row in slopes.iterrows():
        mine = iso[(iso.participant == row.participant) & (iso.session == row.session)]
        fcr = mine[(mine.task == "flexion") & (mine.muscle == "FCR")].sort_values("repetition")
        ecr = mine[(mine.task == "extension") & (mine.muscle == "ECR")].sort_values("repetition")
        assert row.fcr_flexion_hz_per_block == pytest.approx(np.polyfit(fcr.repetition, fcr.median_frequency_hz, 1)[0], abs=1e-6)
        assert row.ecr_extension_hz_per_block == pytest.approx(np.polyfit(ecr.repetition, ecr.median_frequency_hz, 1)[0], abs=1e-6)
