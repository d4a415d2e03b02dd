#!/usr/bin/env bash
# Runs every test of exo: the Rust workspace (cargo test) and the Python package (pytest) against
# its oracles. Creates its own virtualenv (.venv, or $EXO_VENV), installs requirements-test.txt,
# builds the wheel with maturin and installs it there. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

venv="${EXO_VENV:-.venv}"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    echo "== creating virtualenv $venv"
    "$python" -m venv "$venv"
fi
echo "== installing test requirements"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements-test.txt

# A one-off build gains nothing from incremental compilation, whose caches take gigabytes.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

echo "== cargo test (workspace)"
cargo test --workspace --locked

echo "== building and installing the Python wheel"
rm -rf target/wheels
"$venv/bin/maturin" build --release --quiet -m crates/exo-py/Cargo.toml -o target/wheels
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/exo-*.whl

echo "== pytest"
"$venv/bin/python" -m pytest tests/python -q "$@"
