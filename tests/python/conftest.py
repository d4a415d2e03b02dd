"""Shared fixtures of the Python tests."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures"


def cargo_bin(name: str, env_var: str) -> Path:
    """Binary `name`: ${env_var}, else built with cargo (a no-op when up to date)."""
    if os.environ.get(env_var):
        return Path(os.environ[env_var])
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    exe = target / "debug" / name
    if shutil.which("cargo"):
        subprocess.run(["cargo", "build", "--quiet", "--bin", name], cwd=ROOT, check=True)
    if not exe.exists():
        pytest.fail(f"no {name} binary at {exe}: build it with `cargo build --bin {name}` or set {env_var}")
    return exe


@pytest.fixture(scope="session")
def exo_bin() -> Path:
    """The `exo` binary: $EXO_BIN, else built with cargo."""
    return cargo_bin("exo", "EXO_BIN")


@pytest.fixture(scope="session")
def exo_controller_bin() -> Path:
    """The `exo-controller` binary: $EXO_CONTROLLER_BIN, else built with cargo."""
    return cargo_bin("exo-controller", "EXO_CONTROLLER_BIN")


@pytest.fixture(scope="session")
def fixtures_dir() -> Path:
    return FIXTURES


@pytest.fixture(scope="session")
def template_urdf() -> Path:
    return FIXTURES / "lower_limb.urdf"


@pytest.fixture(scope="session")
def pinocchio_cases() -> list[dict]:
    return json.loads((FIXTURES / "lower_limb_torques.json").read_text())["cases"]
