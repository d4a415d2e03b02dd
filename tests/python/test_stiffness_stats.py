"""exo.stiffness_stats: the statistics of Borzelli et al. 2020 (Sec. 2.8) on synthetic tables with
built-in session effects, against SciPy and statsmodels called here on the tables as generated
(the first tracking repetition and the FCR-flexion / ECR-extension data selected here, not by
the module), the two-way within-subjects ANOVA against plain numpy sums of squares, the
degenerate cases (identical pairs, constant data, an absent session), each bad input named,
and the command line."""

from __future__ import annotations

import contextlib
import io
import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.stats as ss
from statsmodels.stats.anova import AnovaRM

import exo.stiffness_stats as st

SESSIONS = ["Baseline", "Proportional", "Integral 1s", "Integral 2s", "Control"]
N_PARTICIPANTS, N_TRACKING, N_ISOMETRIC = 9, 6, 7
TOL = dict(rtol=1e-12, atol=1e-12)

# Built-in session effects, roughly the paper's Figs. 7-10.
ERROR_DEG = {"Baseline": 6.0, "Proportional": 4.2, "Integral 1s": 4.1, "Integral 2s": 4.3, "Control": 3.6}
COST = {"Baseline": 30.0, "Proportional": 22.0, "Integral 1s": 18.0, "Integral 2s": 20.0, "Control": 12.0}
SLOPE_HZ = {"Baseline": 3.0, "Proportional": 1.2, "Integral 1s": 0.8, "Integral 2s": 1.1, "Control": 0.6}
PF_FINAL = {"Baseline": 7.0, "Proportional": 5.0, "Integral 1s": 3.5, "Integral 2s": 5.0, "Control": 2.5}


def make_tables(seed: int = 2020) -> dict[str, pd.DataFrame]:
    rng = np.random.default_rng(seed)
    tracking, isometric, borg, mvt = [], [], [], []
    for p in range(1, N_PARTICIPANTS + 1):
        aided = rng.permutation([2, 3, 4])
        day = {"Baseline": 1, "Proportional": aided[0], "Integral 1s": aided[1], "Integral 2s": aided[2], "Control": 5}
        skill, strength, mf0 = rng.normal(0, 0.8), rng.normal(0, 1.0), rng.normal(90, 8)
        for s in SESSIONS:
            for r in range(1, N_TRACKING + 1):
                familiar = 2.0 if r == 1 else 0.0  # Sec. 2.4's first-repetition drop
                tracking.append(
                    dict(
                        participant=p,
                        session=s,
                        day=int(day[s]),
                        repetition=r,
                        task_error_deg=ERROR_DEG[s] + skill + familiar - 0.05 * r + rng.normal(0, 0.4),
                        metabolic_cost=COST[s] + 3 * strength - 0.6 * r + rng.normal(0, 1.5),
                        mean_co_contraction=abs(rng.normal(0.2, 0.05)),
                        mean_scale=float(np.clip(rng.normal(0.5, 0.2), 0, 1)),
                    )
                )
            slope = SLOPE_HZ[s] + rng.normal(0, 0.6)
            for r in range(1, N_ISOMETRIC + 1):
                for task in ("flexion", "extension"):
                    for muscle in ("FCR", "ECR"):
                        agonist = (task, muscle) in (("flexion", "FCR"), ("extension", "ECR"))
                        mf = mf0 + (slope if agonist else 0.2) * r + rng.normal(0, 2.0)
                        isometric.append(
                            dict(participant=p, session=s, repetition=r, task=task, muscle=muscle, median_frequency_hz=mf)
                        )
            borg.append(
                dict(
                    participant=p,
                    session=s,
                    pf_initial=float(np.clip(np.round(rng.normal(1.0, 0.6) * 2) / 2, 0, 10)),
                    pf_final=float(np.clip(np.round((PF_FINAL[s] + rng.normal(0, 0.8)) * 2) / 2, 0, 10)),
                )
            )
            mvt.append(
                dict(
                    participant=p,
                    session=s,
                    mvt_flexion_initial_nm=-(8.0 + strength + rng.normal(0, 0.5)),
                    mvt_extension_initial_nm=6.0 + 0.8 * strength + rng.normal(0, 0.4),
                    mvt_flexion_final_nm=-(7.0 + strength + rng.normal(0, 0.5)),
                    mvt_extension_final_nm=5.2 + 0.8 * strength + rng.normal(0, 0.4),
                )
            )
    return {
        "tracking.csv": pd.DataFrame(tracking),
        "isometric.csv": pd.DataFrame(isometric),
        "borg.csv": pd.DataFrame(borg),
        "mvt.csv": pd.DataFrame(mvt),
    }


def write(tables: dict[str, pd.DataFrame], directory: Path) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    for name, df in tables.items():
        df.to_csv(directory / name, index=False)
    return directory


@pytest.fixture(scope="module")
def data() -> dict[str, pd.DataFrame]:
    return make_tables()


@pytest.fixture(scope="module")
def run(data, tmp_path_factory) -> tuple[Path, str, dict]:
    """main() on the full data set, once (the exact Wilcoxon tests dominate the run time):
    the directory, what it printed, and analyse()'s result as main wrote it."""
    directory = write(data, tmp_path_factory.mktemp("run"))
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert st.main([str(directory)]) == 0
    return directory, out.getvalue(), json.loads((directory / "statistics.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def result(run) -> dict:
    return run[2]


def close(got, want):
    np.testing.assert_allclose(got, want, **TOL)


def check_anova(got: dict, table: pd.DataFrame):
    for term, row in table.iterrows():
        close(got[term]["F"], row["F Value"])
        close(got[term]["p"], row["Pr > F"])
        assert (got[term]["df_num"], got[term]["df_den"]) == (row["Num DF"], row["Den DF"])


def check_means(got: dict, df: pd.DataFrame, column: str):
    assert list(got) == SESSIONS
    for s in SESSIONS:
        v = df.loc[df["session"] == s, column].to_numpy()
        close(got[s]["mean"], v.mean())
        close(got[s]["std"], v.std(ddof=1))
        assert got[s]["n"] == len(v)


@pytest.mark.parametrize("key, column", [("task_error", "task_error_deg"), ("metabolic_cost", "metabolic_cost")])
def test_tracking_measures_match_statsmodels_and_scipy(data, result, key, column):
    df = data["tracking.csv"]
    kept = df[df["repetition"] > 1]  # Sec. 2.4 / 2.5
    got = result[key]
    assert got["repetitions"] == [2, 3, 4, 5, 6]
    check_anova(got["anova"], AnovaRM(kept, column, "participant", within=["session", "repetition"]).fit().anova_table)
    assert [(q["a"], q["b"]) for q in got["pairs"]] == list(combinations(SESSIONS, 2))
    for q in got["pairs"]:
        xa = kept[kept["session"] == q["a"]].sort_values(["participant", "repetition"])[column].to_numpy()
        xb = kept[kept["session"] == q["b"]].sort_values(["participant", "repetition"])[column].to_numpy()
        want = ss.ttest_rel(xa, xb)
        close(q["t"], want.statistic)
        close(q["p"], want.pvalue)
        assert q["n"] == N_PARTICIPANTS * 5
    check_means(got["means"], kept, column)


def test_built_in_effects_are_found(result):
    assert result["task_error"]["anova"]["session"]["p"] < 1e-6
    assert result["metabolic_cost"]["anova"]["repetition"]["p"] < 1e-3
    baseline_pairs = [q for q in result["task_error"]["pairs"] if q["a"] == "Baseline"]
    assert all(q["p"] < 1e-3 and q["t"] > 0 for q in baseline_pairs)
    assert result["slope"]["ECR"]["anova"]["session"]["p"] < 0.05
    assert result["borg"]["friedman_final"]["p"] < 0.01
    assert result["mvt"]["extension_initial"]["anova"]["session"]["p"] > 0.01


def test_mvt_anova_on_magnitudes(data, result):
    df = data["mvt.csv"].copy()
    for measure in ("flexion_initial", "extension_initial"):
        df[measure] = df[f"mvt_{measure}_nm"].abs()
        check_anova(result["mvt"][measure]["anova"], AnovaRM(df, measure, "participant", within=["session"]).fit().anova_table)
        check_means(result["mvt"][measure]["means"], df, measure)
    assert all(m["mean"] > 0 for m in result["mvt"]["flexion_final"]["means"].values())


@pytest.mark.parametrize("muscle, task", [("FCR", "flexion"), ("ECR", "extension")])
def test_median_frequency_slopes_match_linregress(data, result, muscle, task):
    iso = data["isometric.csv"]
    part = iso[(iso["muscle"] == muscle) & (iso["task"] == task)]
    slopes = (
        part.groupby(["participant", "session"])
        .apply(lambda g: ss.linregress(g["repetition"], g["median_frequency_hz"]).slope, include_groups=False)
        .rename("slope")
        .reset_index()
    )
    got = result["slope"][muscle]
    assert got["task"] == task
    for s in SESSIONS:
        want = slopes[slopes["session"] == s].sort_values("participant")["slope"].to_numpy()
        close(got["values"][s], want)
    check_anova(got["anova"], AnovaRM(slopes, "slope", "participant", within=["session"]).fit().anova_table)
    for q in got["pairs"]:
        xa = slopes[slopes["session"] == q["a"]].sort_values("participant")["slope"].to_numpy()
        xb = slopes[slopes["session"] == q["b"]].sort_values("participant")["slope"].to_numpy()
        want = ss.ttest_rel(xa, xb)
        close(q["t"], want.statistic)
        close(q["p"], want.pvalue)
        assert q["n"] == N_PARTICIPANTS
    check_means(got["means"], slopes, "slope")


def test_borg_matches_friedman_and_wilcoxon(data, result):
    borg = data["borg.csv"]
    by = {s: borg[borg["session"] == s].sort_values("participant") for s in SESSIONS}
    for key, column in (("friedman_initial", "pf_initial"), ("friedman_final", "pf_final")):
        want = ss.friedmanchisquare(*[by[s][column].to_numpy() for s in SESSIONS])
        close(result["borg"][key]["statistic"], want.statistic)
        close(result["borg"][key]["p"], want.pvalue)
    for q in result["borg"]["pairs"]:
        xa, xb = by[q["a"]]["pf_final"].to_numpy(), by[q["b"]]["pf_final"].to_numpy()
        if np.all(xa == xb):
            assert q["p"] == 1.0 and q["note"] == "identical"
            continue
        want = ss.wilcoxon(xa, xb)
        close(q["statistic"], want.statistic)
        close(q["p"], want.pvalue)
    check_means(result["borg"]["means"], borg, "pf_final")


def two_way_within_f(y: np.ndarray) -> dict[str, float]:
    """F of A, B and AxB of a two-way within-subjects ANOVA; y has shape (subjects, a, b)."""
    n, a, b = y.shape
    g = y.mean()
    ms, ma, mb = y.mean(axis=(1, 2)), y.mean(axis=(0, 2)), y.mean(axis=(0, 1))
    mas, mbs, mab = y.mean(axis=2), y.mean(axis=1), y.mean(axis=0)
    ss_a = n * b * np.sum((ma - g) ** 2)
    ss_b = n * a * np.sum((mb - g) ** 2)
    ss_ab = n * np.sum((mab - ma[:, None] - mb[None, :] + g) ** 2)
    ss_as = b * np.sum((mas - ms[:, None] - ma[None, :] + g) ** 2)
    ss_bs = a * np.sum((mbs - ms[:, None] - mb[None, :] + g) ** 2)
    resid = (
        y - mab[None] - mas[:, :, None] - mbs[:, None, :]
        + ma[None, :, None] + mb[None, None, :] + ms[:, None, None] - g
    )
    ss_abs = np.sum(resid**2)
    return {
        "session": (ss_a / (a - 1)) / (ss_as / ((a - 1) * (n - 1))),
        "repetition": (ss_b / (b - 1)) / (ss_bs / ((b - 1) * (n - 1))),
        "session:repetition": (ss_ab / ((a - 1) * (b - 1))) / (ss_abs / ((a - 1) * (b - 1) * (n - 1))),
    }


@pytest.mark.parametrize("key, column", [("task_error", "task_error_deg"), ("metabolic_cost", "metabolic_cost")])
def test_two_way_anova_matches_sums_of_squares(data, result, key, column):
    df = data["tracking.csv"]
    kept = df[df["repetition"] > 1]
    y = np.empty((N_PARTICIPANTS, len(SESSIONS), N_TRACKING - 1))
    for row in kept.itertuples():
        y[row.participant - 1, SESSIONS.index(row.session), row.repetition - 2] = getattr(row, column)
    for term, f in two_way_within_f(y).items():
        np.testing.assert_allclose(result[key]["anova"][term]["F"], f, rtol=1e-9)


def test_identical_constant_and_absent_sessions_do_not_crash(data, tmp_path):
    three = ["Baseline", "Proportional", "Integral 2s"]
    t = {k: v[v["session"].isin(three)].copy() for k, v in data.items()}
    borg = t["borg.csv"]
    borg.loc[borg["session"] == "Integral 2s", "pf_final"] = borg.loc[borg["session"] == "Proportional", "pf_final"].to_numpy()
    t["tracking.csv"]["metabolic_cost"] = 4.25
    r = st.analyse(st.load(write(t, tmp_path / "a")))
    pair = next(q for q in r["borg"]["pairs"] if (q["a"], q["b"]) == ("Proportional", "Integral 2s"))
    assert pair["p"] == 1.0 and pair["note"] == "identical" and pair["statistic"] is None
    for effect in r["metabolic_cost"]["anova"].values():
        assert effect["F"] is None and effect["p"] is None and "constant" in effect["note"]
    assert all(q["p"] == 1.0 and q["note"] == "identical" for q in r["metabolic_cost"]["pairs"])
    json.dumps(r, allow_nan=False)
    st.report_markdown(r)

    # Only Baseline and Control: the Friedman test needs 3 sessions; the rest runs on two.
    two = {k: v[v["session"].isin(["Baseline", "Control"])] for k, v in data.items()}
    r = st.analyse(st.load(write(two, tmp_path / "b")))
    assert r["meta"]["sessions"] == ["Baseline", "Control"]
    assert r["borg"]["friedman_final"]["p"] is None and "3 sessions" in r["borg"]["friedman_final"]["note"]
    assert [(q["a"], q["b"]) for q in r["task_error"]["pairs"]] == [("Baseline", "Control")]
    assert r["task_error"]["anova"]["session"]["F"] is not None
    json.dumps(r, allow_nan=False)

    one = {k: v[v["session"] == "Control"] for k, v in data.items()}
    r = st.analyse(st.load(write(one, tmp_path / "c")))
    assert r["slope"]["FCR"]["anova"]["session"]["F"] is None and "2 levels" in r["slope"]["FCR"]["anova"]["session"]["note"]
    assert r["task_error"]["pairs"] == []
    json.dumps(r, allow_nan=False)


def _drop_column(t):
    t["tracking.csv"] = t["tracking.csv"].drop(columns="metabolic_cost")


def _unknown_session(t):
    t["borg.csv"].loc[3, "session"] = "Integral 3s"


def _nan(t):
    df = t["isometric.csv"]
    df["median_frequency_hz"] = df["median_frequency_hz"].astype(object)
    df.loc[5, "median_frequency_hz"] = "NaN"


def _empty(t):
    t["isometric.csv"].loc[5, "median_frequency_hz"] = np.nan  # pandas writes NaN as an empty cell


def _inf(t):
    t["mvt.csv"].loc[0, "mvt_flexion_initial_nm"] = np.inf


def _missing_session(t):
    df = t["mvt.csv"]
    t["mvt.csv"] = df[~((df["participant"] == 4) & (df["session"] == "Control"))]


def _missing_repetition(t):
    df = t["tracking.csv"]
    t["tracking.csv"] = df[~((df["participant"] == 2) & (df["session"] == "Baseline") & (df["repetition"] == 4))]


def _missing_muscle(t):
    df = t["isometric.csv"]
    t["isometric.csv"] = df.drop(index=df.index[(df["muscle"] == "ECR")][0])


def _duplicate(t):
    t["borg.csv"] = pd.concat([t["borg.csv"], t["borg.csv"].iloc[[0]]])


def _duplicate_isometric(t):
    t["isometric.csv"] = pd.concat([t["isometric.csv"], t["isometric.csv"].iloc[[0]]])


def _bad_borg(t):
    t["borg.csv"].loc[2, "pf_final"] = 11.0


def _bad_repetition(t):
    t["tracking.csv"].loc[0, "repetition"] = 7


def _text(t):
    t["tracking.csv"]["task_error_deg"] = t["tracking.csv"]["task_error_deg"].astype(object)
    t["tracking.csv"].loc[1, "task_error_deg"] = "abc"


@pytest.mark.parametrize(
    "spoil, file, words",
    [
        (_drop_column, "tracking.csv", "missing column 'metabolic_cost'"),
        (_unknown_session, "borg.csv", "unknown session 'Integral 3s'"),
        (_nan, "isometric.csv", "non-finite value 'NaN' in column 'median_frequency_hz' (line 7)"),
        (_empty, "isometric.csv", "missing (empty) value in column 'median_frequency_hz' (line 7)"),
        (_inf, "mvt.csv", "non-finite value 'inf'"),
        (_missing_session, "mvt.csv", "participant 4 has no rows for session 'Control'"),
        (_missing_repetition, "tracking.csv", "participant 2, session 'Baseline' lacks repetition 4"),
        (_missing_muscle, "isometric.csv", "lacks muscle ECR"),
        (_duplicate, "borg.csv", "duplicate row for participant 1, session 'Baseline' (line 47)"),
        (_duplicate_isometric, "isometric.csv", "duplicate row for participant 1, session 'Baseline', repetition 1, task 'flexion', muscle 'FCR'"),
        (_bad_borg, "borg.csv", "outside [0, 10]"),
        (_bad_repetition, "tracking.csv", "repetition '7'"),
        (_text, "tracking.csv", "non-numeric value 'abc'"),
    ],
)
def test_bad_input_is_named(data, tmp_path, spoil, file, words):
    t = {k: v.copy() for k, v in data.items()}
    spoil(t)
    write(t, tmp_path)
    with pytest.raises(ValueError) as e:
        st.load(tmp_path)
    assert file in str(e.value) and words in str(e.value), str(e.value)


def test_missing_and_oversized_files_are_refused(data, tmp_path):
    write(data, tmp_path)
    (tmp_path / "borg.csv").unlink()
    with pytest.raises(ValueError, match=r"borg\.csv: missing file"):
        st.load(tmp_path)
    write(data, tmp_path)
    with open(tmp_path / "mvt.csv", "r+b") as f:
        f.truncate(st.MAX_FILE_BYTES + 1)  # sparse: costs no disk
    with pytest.raises(ValueError, match=r"mvt\.csv: .* over the 50 MB limit"):
        st.load(tmp_path)


def test_main_writes_json_and_markdown(run):
    directory, out, result = run
    assert out.count("\n") == 1 and "statistics.json" in out and "statistics.md" in out
    assert set(result) == {"meta", "mvt", "task_error", "metabolic_cost", "slope", "borg"}
    assert result["meta"]["participants"] == N_PARTICIPANTS and result["meta"]["sessions"] == SESSIONS
    md = (directory / "statistics.md").read_text(encoding="utf-8")
    for section in (
        "## Maximum voluntary torques",
        "## Task error",
        "## Metabolic cost",
        "## Median-frequency slope",
        "### FCR, isometric flexion",
        "### ECR, isometric extension",
        "## Perceived fatigue",
    ):
        assert section in md, section
    p = result["task_error"]["anova"]["session"]["p"]
    assert f"{p:.3g}" in md
    for s in SESSIONS:
        assert f"| {s} |" in md


def test_main_bad_input_exits_2_with_one_line(data, tmp_path, capsys):
    t = {k: v.copy() for k, v in data.items()}
    _unknown_session(t)
    write(t, tmp_path)
    assert st.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "borg.csv" in err and "unknown session" in err
    assert not (tmp_path / "statistics.json").exists()
