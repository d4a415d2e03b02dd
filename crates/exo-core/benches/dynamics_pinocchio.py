#!/usr/bin/env python3
"""Peer of crates/exo-core/benches/dynamics.rs: Pinocchio's crba, rnea, nonLinearEffects, aba on the
same 5-DoF template leg and inputs, timed from Python.

Each figure is the median over REPEATS batches of the mean time per call, ns. From Python every call
also pays the binding (argument conversion, dispatch, the result's numpy wrapper); `call_overhead`
estimates that as the same call on a model without joints, and the `- overhead` column subtracts
it: a rough stand-in for Pinocchio called from C++, where there is no such cost.

With `--criterion DIR` (criterion's output directory, e.g. target/criterion) it reads the bench's
median estimates from DIR/dynamics/<name>/new/estimates.json and prints Pinocchio / exo ratios.

    cargo bench -p exo-core --bench dynamics
    .venv/bin/python crates/exo-core/benches/dynamics_pinocchio.py --criterion target/criterion
"""

from __future__ import annotations

import argparse
import json
import statistics
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[3]
URDF = ROOT / "tests" / "fixtures" / "lower_limb.urdf"

# The inputs, also in dynamics.rs.
Q = np.array([0.9, -0.05, 0.2, 0.03, 0.1])
V = np.array([1.2, -0.4, 2.0, 0.3, -1.5])
A = np.array([3.0, -1.0, 5.0, 0.5, -2.0])
TAU = np.array([10.0, -2.0, 3.0, 0.2, 0.5])
GRAVITY = np.array([0.4, -0.2, -9.79])

NUMBER = 20_000
REPEATS = 15


def per_call_ns(fn) -> float:
    fn()  # warm-up
    times = timeit.repeat(fn, number=NUMBER, repeat=REPEATS)
    return statistics.median(times) / NUMBER * 1e9


def criterion_median_ns(directory: Path, name: str) -> float | None:
    path = directory / "dynamics" / name / "new" / "estimates.json"
    if not path.is_file():
        return None
    return json.loads(path.read_text())["median"]["point_estimate"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--criterion", type=Path, help="criterion output directory, for the ratios")
    args = parser.parse_args()

    model = pin.buildModelFromUrdf(str(URDF))
    model.gravity.linear = GRAVITY
    data = model.createData()
    names = [model.names[k] for k in range(1, model.njoints)]
    assert names == ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"], names

    # What was computed, to set beside the bench's own print-out.
    m = pin.crba(model, data, Q)
    print(f"pinocchio {pin.__version__}: M[0,0] = {m[0, 0]:.12f}")
    print(f"     rnea = {np.array2string(pin.rnea(model, data, Q, V, A), precision=12)}")
    print(f"     aba  = {np.array2string(pin.aba(model, data, Q, V, TAU), precision=12)}")

    empty = pin.Model()
    empty_data = empty.createData()
    z = np.zeros(0)
    overhead = {
        "crba": per_call_ns(lambda: pin.crba(empty, empty_data, z)),
        "rnea": per_call_ns(lambda: pin.rnea(empty, empty_data, z, z, z)),
        "bias_forces": per_call_ns(lambda: pin.nonLinearEffects(empty, empty_data, z, z)),
        "aba": per_call_ns(lambda: pin.aba(empty, empty_data, z, z, z)),
    }
    timed = {
        "crba": per_call_ns(lambda: pin.crba(model, data, Q)),
        "rnea": per_call_ns(lambda: pin.rnea(model, data, Q, V, A)),
        "bias_forces": per_call_ns(lambda: pin.nonLinearEffects(model, data, Q, V)),
        "aba": per_call_ns(lambda: pin.aba(model, data, Q, V, TAU)),
    }

    header = "| workload | exo | Pinocchio (Python) | call_overhead | Pinocchio - overhead | raw / exo | (raw - overhead) / exo |"
    print()
    print(header)
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name, t in timed.items():
        exo = criterion_median_ns(args.criterion, name) if args.criterion else None
        lean = t - overhead[name]
        if exo:
            print(f"| `{name}` | {exo:.0f} | {t:.0f} | {overhead[name]:.0f} | {lean:.0f} | {t / exo:.2f} | {lean / exo:.2f} |")
        else:
            print(f"| `{name}` | - | {t:.0f} | {overhead[name]:.0f} | {lean:.0f} | - | - |")
    if args.criterion and criterion_median_ns(args.criterion, "crba+cholesky"):
        print(f"\nexo crba+cholesky (no Pinocchio peer timed): {criterion_median_ns(args.criterion, 'crba+cholesky'):.0f} ns")


if __name__ == "__main__":
    main()
