"""Type stubs of exo.stiffness_stats (pure Python: the statistics of Borzelli et al. 2020, Sec. 2.8)."""

import os
from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import pandas as pd

SESSIONS: Tuple[str, ...]
FILES: Tuple[str, ...]
MAX_FILE_BYTES: int
PAPER: str
FIRST_REPETITION_KEPT: int

@dataclass(frozen=True)
class Tables:
    """The four validated tables of one run of ``exo experiment stiffness``."""

    tracking: pd.DataFrame
    isometric: pd.DataFrame
    borg: pd.DataFrame
    mvt: pd.DataFrame

def load(directory: Union[str, os.PathLike[str]]) -> Tables:
    """Read and validate DIR's tracking.csv, isometric.csv, borg.csv, mvt.csv; ValueError naming the file and the problem."""

def analyse(tables: Tables) -> Dict[str, Any]:
    """The paper's RM ANOVAs, paired t-tests, Friedman and Wilcoxon tests and means, as a JSON-serialisable dict."""

def report_markdown(result: Dict[str, Any]) -> str:
    """``analyse``'s result as Markdown tables (p-values to 3 significant digits)."""

def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m exo.stiffness_stats DIR``: writes DIR/statistics.json and DIR/statistics.md; 2 on bad input."""
