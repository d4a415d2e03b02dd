#!/usr/bin/env python3
"""Times scikit-fuzzy 0.5.0 on the system of `benches/mamdani.rs` (the paper's fuzzy-based
motion rule base, 5x5, five triangles per variable on [-1, 1], max-min, centroid) and exo's
criterion bench in the same run, and prints the ratios.

scikit-fuzzy is timed two ways on the same 256 inputs as the bench:
- `lowlevel`: `interp_membership`, `np.fmin`/`np.fmax` per rule and `defuzz(..., 'centroid')`
  on np.linspace(-1, 1, N): the computation exo's sampled centroid reproduces to 1e-9
  (`tests/fixtures/gen_skfuzzy.py`), for N = 101 and 201;
- `control`: `skfuzzy.control.ControlSystemSimulation.compute()` (cache off) on the same
  universe of 101 points; it needs networkx and is skipped, with the reason printed, without
  it. Its defuzzification adds the cut points to the universe, so its value differs from the
  low-level one by the discretisation error (printed).

Usage (repository root): python crates/exo-fuzzy/benches/skfuzzy_peer.py [--measurement-time 3]
[--no-exo] (CARGO_TARGET_DIR is honoured; cargo builds at nice 19 with -j 1, the bench runs at the
script's own priority).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import timeit
from pathlib import Path

import numpy as np
import skfuzzy as fuzz

ROOT = Path(__file__).resolve().parents[3]
NB, NS, Z, PS, PB = range(5)
MOTION = [
    [PB, PB, PB, PS, Z],
    [PB, PB, PS, Z, NS],
    [PB, PS, Z, NS, NB],
    [PS, Z, NS, NB, NB],
    [Z, NS, NB, NB, NB],
]
PARAMS = [[-1, -1, -0.5], [-1, -0.5, 0], [-0.5, 0, 0.5], [0, 0.5, 1], [0.5, 1, 1]]
INPUTS = [(-1 + 2 * ((i * 37) % 256) / 255, -1 + 2 * ((i * 101) % 256) / 255) for i in range(256)]


def lowlevel(points: int):
    x_in = np.linspace(-1, 1, 201)
    x_out = np.linspace(-1, 1, points)
    mf_in = [fuzz.trimf(x_in, p) for p in PARAMS]
    mf_out = [fuzz.trimf(x_out, p) for p in PARAMS]

    def evaluate(e, de):
        mu_e = [fuzz.interp_membership(x_in, m, e) for m in mf_in]
        mu_de = [fuzz.interp_membership(x_in, m, de) for m in mf_in]
        agg = np.zeros_like(x_out)
        for i in range(5):
            for j in range(5):
                agg = np.fmax(agg, np.fmin(np.fmin(mu_e[i], mu_de[j]), mf_out[MOTION[i][j]]))
        return fuzz.defuzz(x_out, agg, "centroid")

    return evaluate


def control():
    from skfuzzy import control as ctrl  # needs networkx

    x = np.linspace(-1, 1, 101)
    e, de, u = ctrl.Antecedent(x, "e"), ctrl.Antecedent(x, "de"), ctrl.Consequent(x, "u")
    names = ["NB", "NS", "Z", "PS", "PB"]
    for v in (e, de, u):
        for n, p in zip(names, PARAMS):
            v[n] = fuzz.trimf(x, p)
    rules = [ctrl.Rule(e[names[i]] & de[names[j]], u[names[MOTION[i][j]]]) for i in range(5) for j in range(5)]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=False)

    def evaluate(a, b):
        sim.input["e"] = a
        sim.input["de"] = b
        sim.compute()
        return sim.output["u"]

    return evaluate


def per_call_ns(evaluate, repeats: int) -> float:
    """Median over 7 batches of the mean time per call, cycling through the 256 inputs."""
    k = [0]

    def one():
        a, b = INPUTS[k[0]]
        k[0] = (k[0] + 1) & 255
        evaluate(a, b)

    one()
    times = timeit.repeat(one, number=repeats, repeat=7)
    return float(np.median(times)) / repeats * 1e9


def criterion(measurement_time: float) -> dict[str, float]:
    """Runs the criterion bench; returns {name: median ns}."""
    # Build at low priority, but time at the priority the peer was timed at: a niced bench on a
    # loaded machine reads several times slower than it is.
    build = ["nice", "-n", "19", "cargo", "bench", "-j", "1", "-p", "exo-fuzzy", "--bench", "mamdani", "--no-run"]
    run = ["cargo", "bench", "-p", "exo-fuzzy", "--bench", "mamdani", "--",
           "--warm-up-time", "1", "--measurement-time", str(measurement_time)]
    for cmd in (build, run):
        print("$ " + " ".join(cmd), file=sys.stderr)
        out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"cargo bench failed:\n{out.stderr[-3000:]}")
    unit = {"ps": 1e-3, "ns": 1.0, "µs": 1e3, "us": 1e3, "ms": 1e6, "s": 1e9}
    results, name = {}, None
    for line in out.stdout.splitlines():
        m = re.match(r"^mamdani_5x5/(\S+)", line)
        if m:
            name = m.group(1)
        t = re.search(r"time:\s+\[\S+ \S+ (\S+) (\S+) \S+ \S+\]", line)
        if t and name:
            results[name] = float(t.group(1)) * unit[t.group(2)]
            name = None
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--measurement-time", type=float, default=3.0, help="criterion seconds per bench")
    p.add_argument("--repeats", type=int, default=500, help="scikit-fuzzy calls per timing batch")
    p.add_argument("--no-exo", action="store_true", help="time scikit-fuzzy only")
    args = p.parse_args()
    print(f"scikit-fuzzy {fuzz.__version__}, numpy {np.__version__}, nproc {os.cpu_count()}")

    peer = {f"lowlevel_{n}": per_call_ns(lowlevel(n), args.repeats) for n in (101, 201)}
    try:
        ctl = control()
        peer["control_101"] = per_call_ns(ctl, max(args.repeats // 10, 20))
        gap = max(abs(ctl(a, b) - lowlevel(101)(a, b)) for a, b in INPUTS[:64])
        print(f"control API vs low-level centroid on 101 points: max difference {gap:.2e}")
    except ImportError as err:
        print(f"control API skipped: {err}")
    exo = {} if args.no_exo else criterion(args.measurement_time)

    print("\n| workload | scikit-fuzzy (ns) | exo (ns) | ratio |")
    print("| --- | ---: | ---: | ---: |")
    for name, bench in [("lowlevel_101", "centroid_101"), ("lowlevel_201", "centroid_201"),
                        ("control_101", "centroid_101"), ("lowlevel_101", "exact")]:
        if name not in peer:
            continue
        ours = exo.get(bench)
        ratio = f"{peer[name] / ours:.0f}" if ours else "-"
        print(f"| skfuzzy {name} vs exo {bench} | {peer[name]:.0f} | {ours or float('nan'):.1f} | {ratio} |")


if __name__ == "__main__":
    main()
