"""The scikit-fuzzy reference that exo-fuzzy's Rust tests compare against (crates/exo-fuzzy/tests/
skfuzzy.rs, to 1e-9) is reproduced by scikit-fuzzy itself: its generator, run here against the
installed scikit-fuzzy, gives the committed fixture again."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("skfuzzy")

FIXTURES = Path(__file__).resolve().parents[2] / "crates" / "exo-fuzzy" / "tests" / "fixtures"


def test_the_committed_scikit_fuzzy_fixture_is_what_scikit_fuzzy_computes(tmp_path: Path) -> None:
    script = tmp_path / "gen_skfuzzy.py"
    shutil.copy(FIXTURES / "gen_skfuzzy.py", script)
    subprocess.run([sys.executable, str(script)], check=True, capture_output=True, text=True)
    fresh = json.loads((tmp_path / "skfuzzy_mamdani.json").read_text())
    committed = json.loads((FIXTURES / "skfuzzy_mamdani.json").read_text())
    assert [s["name"] for s in fresh["systems"]] == [s["name"] for s in committed["systems"]]
    for new, old in zip(fresh["systems"], committed["systems"]):
        assert len(new["cases"]) == len(old["cases"]), new["name"]
        for a, b in zip(new["cases"], old["cases"]):
            assert a[0] == pytest.approx(b[0], abs=1e-12), new["name"]
            if b[2] is None:
                assert a[2] is None, (new["name"], a)
            else:
                assert a[2] == pytest.approx(b[2], abs=1e-12), (new["name"], a, b)
