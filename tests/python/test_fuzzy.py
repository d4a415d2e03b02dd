"""exo.fuzzy against scikit-fuzzy 0.5.0, computed here the way
crates/exo-fuzzy/tests/fixtures/gen_skfuzzy.py computes its oracle (low-level API, rule by rule,
input degrees by interp_membership on np.linspace(-1, 1, 201), inputs clipped to the universe),
on the paper's rule bases, random tables and a sparse rule list with trapezoids; and the
engine's refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo import fuzzy

fuzz = pytest.importorskip("skfuzzy")
from skfuzzy.defuzzify.exceptions import EmptyMembershipError  # noqa: E402

STANDARD = [("tri", [-1.0, -1.0, -0.5]), ("tri", [-1.0, -0.5, 0.0]), ("tri", [-0.5, 0.0, 0.5]),
            ("tri", [0.0, 0.5, 1.0]), ("tri", [0.5, 1.0, 1.0])]
NB, NS, Z, PS, PB = range(5)
PAPER = [[PB, PB, PB, PS, Z], [PB, PB, PS, Z, NS], [PB, PS, Z, NS, NB], [PS, Z, NS, NB, NB], [Z, NS, NB, NB, NB]]
X_IN = np.linspace(-1.0, 1.0, 201)
UNEVEN = [("trap", [-1.0, -1.0, -0.7, -0.3]), ("tri", [-0.6, -0.2, 0.1]), ("tri", [-0.1, 0.15, 0.6]),
          ("trap", [0.3, 0.8, 1.0, 1.0])]
UNEVEN_OUT = [("tri", [0.0, 0.0, 2.5]), ("tri", [1.0, 3.0, 4.0]), ("trap", [3.5, 5.0, 6.0, 8.5]),
              ("tri", [7.0, 10.0, 10.0])]
SPARSE = [(0, 4, 3, "and"), (3, 0, 0, "or"), (1, None, 1, "and"), (None, 2, 2, "and"), (2, 3, 1, "and")]


def sample(x, mf):
    kind, p = mf
    return fuzz.trimf(x, p) if kind == "tri" else fuzz.trapmf(x, p)


def oracle(inputs, output, rules, x_out):
    """gen_skfuzzy.make_evaluator: None where scikit-fuzzy finds nothing fired."""
    in_mfs = [[sample(X_IN, mf) for mf in sets] for sets in inputs]
    out_mfs = [sample(x_out, mf) for mf in output]

    def evaluate(x0, x1):
        xs = [float(np.clip(x0, -1.0, 1.0)), float(np.clip(x1, -1.0, 1.0))]
        mu = [[fuzz.interp_membership(X_IN, mf, x) for mf in mfs] for mfs, x in zip(in_mfs, xs)]
        aggregate = np.zeros_like(x_out)
        for if0, if1, then, op in rules:
            present = [d for d in (mu[0][if0] if if0 is not None else None,
                                   mu[1][if1] if if1 is not None else None) if d is not None]
            if len(present) == 1:
                strength = present[0]
            else:
                strength = np.fmin(*present) if op == "and" else np.fmax(*present)
            aggregate = np.fmax(aggregate, np.fmin(strength, out_mfs[then]))
        try:
            return float(fuzz.defuzz(x_out, aggregate, "centroid"))
        except EmptyMembershipError:
            return None

    return evaluate


def table_rules(table):
    return [(i, j, k, "and") for i, row in enumerate(table) for j, k in enumerate(row)]


def points(rng, grid=9, random=60):
    g = np.linspace(-1, 1, grid)
    pts = [(a, b) for a in g for b in g]
    pts += [tuple(p) for p in rng.uniform(-1, 1, (random, 2))]
    pts += [tuple(p) for p in rng.uniform(-3, 3, (8, 2))]  # clamped
    return np.array(pts)


def standard() -> fuzzy.Variable:
    return fuzzy.Variable("v", sets=STANDARD)


def check(system, evaluate, x, centre):
    want = [evaluate(a, b) for a, b in x]
    values, statuses = system.infer_many(x)
    np.testing.assert_allclose(system.evaluate_many(x), values, atol=0)
    for (a, b), w, v, s in zip(x, want, values, statuses):
        if w is None:
            assert (v, s) == (centre, "no_rule_fired"), (a, b)
        else:
            assert s == "fired", (a, b)
            assert abs(v - w) <= 1e-9, (a, b, v, w)
    return values


@pytest.mark.parametrize(
    "make, points_",
    [(lambda **kw: fuzzy.motion(**kw), 101), (lambda **kw: fuzzy.de_weight(**kw), 201)],
    ids=["motion", "de_weight"],
)
def test_the_paper_rule_bases_match_scikit_fuzzy(make, points_: int) -> None:
    rng = np.random.default_rng(11)
    system = make(points=points_)
    assert [s[0] for s in system.output.sets] == list(fuzzy.TERMS)
    assert fuzzy.MOTION == [[fuzzy.TERMS[k] for k in row] for row in PAPER]
    assert fuzzy.DE_WEIGHT == fuzzy.MOTION
    assert system.rules == table_rules(PAPER)
    evaluate = oracle([STANDARD, STANDARD], STANDARD, table_rules(PAPER), np.linspace(-1, 1, points_))
    check(system, evaluate, points(rng, grid=17, random=40), 0.0)
    # The default is 101 points, as MATLAB's.
    np.testing.assert_array_equal(make().grid, np.linspace(-1, 1, 101))


def test_a_table_built_from_python_is_the_paper_system() -> None:
    built = fuzzy.Mamdani(inputs=(standard(), standard()), output=standard(), table=PAPER)
    by_name = fuzzy.Mamdani(
        inputs=(fuzzy.Variable.standard_five("e"), fuzzy.Variable.standard_five("de")),
        output=fuzzy.Variable.standard_five("u"),
        table=fuzzy.MOTION,
    )
    x = np.random.default_rng(2).uniform(-1.2, 1.2, (300, 2))
    np.testing.assert_array_equal(built.evaluate_many(x), fuzzy.motion().evaluate_many(x))
    np.testing.assert_array_equal(by_name.evaluate_many(x), fuzzy.motion().evaluate_many(x))


@pytest.mark.parametrize("seed, n_points", [(0, 21), (1, 51), (2, 101), (3, 1001), (4, 7)])
def test_random_tables_match_scikit_fuzzy(seed: int, n_points: int) -> None:
    rng = np.random.default_rng(500 + seed)
    table = rng.integers(0, 5, size=(5, 5)).tolist()
    system = fuzzy.Mamdani(inputs=(standard(), standard()), output=standard(), table=table, points=n_points)
    evaluate = oracle([STANDARD, STANDARD], STANDARD, table_rules(table), np.linspace(-1, 1, n_points))
    check(system, evaluate, points(rng, grid=5), 0.0)


def test_an_arange_universe_matches_scikit_fuzzy() -> None:
    system = fuzzy.motion(step=0.01)
    x_out = np.arange(-1.0, 1.0 + 0.01, 0.01)
    x_out = x_out[x_out <= 1.0 + 0.005]
    np.testing.assert_array_equal(system.grid, x_out)
    check(system, oracle([STANDARD, STANDARD], STANDARD, table_rules(PAPER), x_out), points(np.random.default_rng(5)), 0.0)


def test_uneven_sets_and_a_sparse_rule_list_match_scikit_fuzzy_including_nothing_fired() -> None:
    rng = np.random.default_rng(9)
    system = fuzzy.Mamdani(
        inputs=(fuzzy.Variable("a", sets=UNEVEN), standard()),
        output=fuzzy.Variable("y", sets=UNEVEN_OUT, universe=(0.0, 10.0)),
        rules=SPARSE,
        step=0.05,
    )
    x_out = np.arange(0.0, 10.0 + 0.05, 0.05)
    x_out = x_out[x_out <= 10.0 + 0.025]
    x = points(rng, grid=9)
    values = check(system, oracle([UNEVEN, STANDARD], UNEVEN_OUT, SPARSE, x_out), x, 5.0)
    assert np.all((values >= 0.0) & (values <= 10.0))
    assert "no_rule_fired" in system.infer_many(x)[1]
    # x0 in the first trapezoid's core only, x1 at the feet of Z and PB: nothing fires.
    out = system.infer(-0.8, 0.5)
    assert (out.value, out.status) == (5.0, "no_rule_fired")
    assert np.all(system.activation == 0.0)


def test_exact_centroid_is_the_limit_of_the_sampled_one() -> None:
    exact = fuzzy.motion(defuzzifier="exact")
    assert exact.grid is None
    x = np.random.default_rng(4).uniform(-1, 1, (20, 2))
    fine = oracle([STANDARD, STANDARD], STANDARD, table_rules(PAPER), np.linspace(-1, 1, 20001))
    np.testing.assert_allclose(exact.evaluate_many(x), [fine(a, b) for a, b in x], atol=1e-8)


def test_status_clamping_and_activation() -> None:
    system = fuzzy.motion()
    out = system.infer(0.3, -0.1)
    assert out.status == "fired" and out.value < 0.0 and out.clamped == (False, False)
    assert system.evaluate(0.3, -0.1) == out.value
    edge, beyond = system.infer(1.0, -1.0), system.infer(7.0, -3.5)
    assert beyond.value == edge.value and beyond.clamped == (True, True)
    # A single rule: the value is the consequent's centre; activation = min of the degrees.
    one = fuzzy.Mamdani(inputs=(standard(), standard()), output=standard(), rules=[("s2", "s2", "s3")])
    assert one.evaluate(0.1, -0.2) == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(one.activation, [0, 0, 0, 0.6, 0], atol=1e-15)
    # An output set narrower than the grid step: rules fire, the sampled output has no area.
    spike = fuzzy.Variable("y", sets=[("tri", [0.001, 0.002, 0.003])])
    empty = fuzzy.Mamdani(inputs=(standard(), standard()), output=spike, rules=[(2, None, 0)], points=11)
    assert (empty.infer(0.0, 0.0).value, empty.infer(0.0, 0.0).status) == (0.0, "empty_output")
    np.testing.assert_allclose(standard().degrees(0.25), [0, 0, 0.5, 0.5, 0], atol=1e-15)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_raise_value_error(bad: float) -> None:
    system = fuzzy.de_weight()
    with pytest.raises(ValueError, match="fuzzy input 1 is not finite"):
        system.evaluate(0.0, bad)
    with pytest.raises(ValueError, match="fuzzy input 0 is not finite"):
        system.infer(bad, 0.0)
    with pytest.raises(ValueError, match=r"row 2: fuzzy input 0 is not finite"):
        system.evaluate_many([[0.0, 0.0], [0.5, 0.5], [bad, 0.1]])
    with pytest.raises(ValueError, match="not finite"):
        system.infer_many(np.array([[bad, bad]]))
    # The engine still works afterwards.
    assert system.evaluate(0.0, 0.0) == pytest.approx(0.0, abs=1e-15)


def test_construction_errors_name_what_is_wrong() -> None:
    s = standard()
    with pytest.raises(ValueError, match=r"rule table is 3x5 but the inputs have 5x5 sets"):
        fuzzy.Mamdani(inputs=(s, s), output=s, table=PAPER[:3])
    with pytest.raises(ValueError, match="same length"):
        fuzzy.Mamdani(inputs=(s, s), output=s, table=[[0] * 5] * 4 + [[0] * 4])
    with pytest.raises(ValueError, match="rule 1 refers to set 7 of `v`, which has 5 sets"):
        fuzzy.Mamdani(inputs=(s, s), output=s, rules=[(0, 0, 0), (0, 1, 7)])
    with pytest.raises(ValueError, match='rule 0: variable `v` has no set "XX"'):
        fuzzy.Mamdani(inputs=(s, s), output=s, rules=[("XX", 0, 0)])
    with pytest.raises(ValueError, match="exactly one of table and rules"):
        fuzzy.Mamdani(inputs=(s, s), output=s)
    with pytest.raises(ValueError, match="the rule base is empty"):
        fuzzy.Mamdani(inputs=(s, s), output=s, rules=[])
    with pytest.raises(ValueError, match="connective must be 'and' or 'or'"):
        fuzzy.Mamdani(inputs=(s, s), output=s, rules=[(0, 0, 0, "xor")])
    with pytest.raises(ValueError, match="points = 1"):
        fuzzy.motion(points=1)
    with pytest.raises(ValueError, match="points or step, not both"):
        fuzzy.motion(points=11, step=0.1)
    with pytest.raises(ValueError, match="defuzzifier must be"):
        fuzzy.motion(defuzzifier="bisector")
    with pytest.raises(ValueError, match="invalid parameters"):
        fuzzy.Variable("v", sets=[("tri", [0.0, 1.5, 1.0])])
    with pytest.raises(ValueError, match="a trapezoid needs 4 parameters"):
        fuzzy.Variable("v", sets=[("trap", [0.0, 0.5, 1.0])])
    with pytest.raises(ValueError, match="must be sorted by core"):
        fuzzy.Variable("v", sets=[("tri", [0.0, 0.5, 1.0]), ("tri", [-1.0, -0.5, 0.0])])
    with pytest.raises(ValueError, match="invalid universe"):
        fuzzy.Variable("v", sets=STANDARD, universe=(1.0, -1.0))
    with pytest.raises(ValueError, match=r"x must have shape \(m, 2\)"):
        fuzzy.motion().evaluate_many([[0.0, 0.0, 0.0]])
