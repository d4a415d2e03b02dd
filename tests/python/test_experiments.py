"""exo.experiments.run and exo.sweep.run: the paper's experiments and population sweeps from
Python as DataFrames, through the same Rust code as `exo experiment` (its own tests check the
physics; these check that Python gets the same results, deterministically, with errors named).

The sweep runs through the local backend and through Ray (a local Ray instance: Ray has no
in-process "local mode" since 2.4x), and the two tables must be identical for the same seed.
"""

import json
import warnings
from pathlib import Path

import pandas as pd
import pytest

import exo
import exo.experiments
import exo.sweep


@pytest.fixture(scope="module")
def squat(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    return out, exo.experiments.run("static-squat", out=out)


def test_static_squat_returns_the_summary_series_and_report(squat):
    out, results = squat
    assert list(results) == ["static-squat"]
    r = results["static-squat"]
    assert r.folder == out / "static-squat"
    s = r.summary
    assert len(s) == 3 and set(s["subject"]) == {"s1"}
    # The paper's ordering: assistance delays fatigue, MFAC most (MFAC assists less than 15 %
    # while V is low, so it needs the paper's V = 0.8 to come out ahead).
    assert list(s["law"]) == ["none", "15%", "MFAC"]
    none, constant, mfac = s["time_to_v08_gpr_s"]
    assert none < constant < mfac, s["time_to_v08_gpr_s"]
    # Every trial's series came back, indexed by time, and V-GPR crossed the stop level.
    assert sorted(r.series) == [("s1", "constant"), ("s1", "mfac"), ("s1", "none")]
    for (subject, law), frame in r.series.items():
        assert frame.index.name == "t_s" and frame.index.is_monotonic_increasing
        assert {"v_gpr", "v_emg", "v_true"} <= set(frame.columns), frame.columns
        assert frame["v_gpr"].max() >= 0.8
    # The report is the file's.
    assert r.report == (r.folder / "report.md").read_text()
    assert all(p.exists() for p in r.files)
    assert any(p.suffix == ".png" for p in r.files) and any(p.suffix == ".svg" for p in r.files)
    assert r.cycles.empty


def test_the_summary_equals_the_json_and_a_rerun_reuses_it(squat):
    out, results = squat
    r = results["static-squat"]
    rows = json.loads((r.folder / "summary.json").read_text())
    for row, (_, frame_row) in zip(rows, r.summary.iterrows()):
        assert row["spec"]["subject"] == frame_row["subject"]
        assert row["metrics"]["energy_j"] == pytest.approx(frame_row["energy_j"], abs=1e-3)
    again = exo.experiments.run("static-squat", out=out)["static-squat"]
    pd.testing.assert_frame_equal(again.summary, r.summary)
    assert again.report == r.report


def test_periodic_squat_has_cycles_and_the_papers_ordering(tmp_path):
    r = exo.experiments.run(["periodic-squat"], out=tmp_path)["periodic-squat"]
    c = r.cycles
    assert not c.empty and {"subject", "law", "cycle", "mean_power_w"} <= set(c.columns), c.columns
    first = c[c["cycle"] == c["cycle"].min()].set_index("law")["mean_power_w"]
    assert first["15%"] > first["MFAC"], first
    assert c.groupby("law")["cycle"].count().eq(8).all(), c


def test_upper_limb_returns_tables_12_13_as_frames_equal_to_its_files(tmp_path):
    results = exo.experiments.run("upper-limb", out=tmp_path)
    assert list(results) == ["upper-limb"]
    r = results["upper-limb"]
    assert r.folder == tmp_path / "upper-limb"
    # Both laws at the three conditions, the human alone at conditions 1 and 2.
    assert sorted(zip(r.summary.law, r.summary.condition)) == sorted(
        [("none", 1), ("none", 2)] + [(law, c) for law in ("pid", "fuzzy") for c in (1, 2, 3)]
    )
    rows = json.loads((r.folder / "summary.json").read_text())
    for row in rows:
        frame = r.summary[(r.summary.law == row["law"]) & (r.summary.condition == row["condition"])]
        assert frame.rmse_deg.item() == pytest.approx(row["rmse_deg"], abs=1e-6)
        series = r.series[(row["law"], row["condition"])]
        # Eq 8 from the 100 Hz series is the 1 kHz trial's RMSE to within its sampling.
        assert (series.error_deg**2).mean() ** 0.5 == pytest.approx(row["rmse_deg"], rel=0.02)
        assert series.error_deg.abs().max() <= row["mae_deg"] + 1e-6
    pid = r.summary.set_index(["law", "condition"]).loc["pid"]
    assert pid.rmse_deg[2] > max(pid.rmse_deg[1], pid.rmse_deg[3]), "condition 2 tracks worst"
    assert "Table 12" in r.report and any(f.suffix == ".png" for f in r.files)
    # Condition 4: eight cycles of four variants; unassisted, the human ends more tired.
    assert len(r.cycles) == 32 and set(r.cycles.variant) == {"alone", "deficit", "pid", "fuzzy"}
    last = r.cycles[r.cycles.cycle == 8].set_index("variant")
    assert last.v_end_of_hold["alone"] > max(last.v_end_of_hold[["deficit", "pid", "fuzzy"]])
    assert r.series[("fatigue", "alone")].fatigue.iloc[-1] > 0


def test_without_out_the_frames_outlive_the_temporary_folder():
    r = exo.experiments.run("static-squat", stop_v=0.2)["static-squat"]
    assert not r.folder.exists()
    assert len(r.summary) == 3 and len(r.series) == 3


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(names="squats"), "experiment must be table1, static-squat, periodic-squat, stairs, upper-limb, stiffness or all, got 'squats'"),
        (dict(names="static-squat", subjects=["s9"]), "subject must be s1, s2, s3, got 's9'"),
        (dict(names="static-squat", stop_v=1.5), "stop_v must be in (0, 1), got '1.5'"),
        (dict(names="static-squat", w_r=float("nan")), "w_r must be within [0, 1], got 'NaN'"),
        (dict(names="static-squat", subjects=["s2"]), "no GPR model for subject s2"),
        (dict(names="static-squat", c_f={"s1": -3.0}), "C_F of s1 must be > 0 s, got '-3'"),
        (dict(names="static-squat", config="/dev/zero"), "/dev/zero"),
    ],
)
def test_bad_settings_raise_value_error_naming_them(tmp_path, kwargs, message):
    names = kwargs.pop("names")
    with pytest.raises(ValueError) as e:
        exo.experiments.run(names, out=tmp_path, **kwargs)
    assert message in str(e.value)
    # Nothing ran.
    assert not (tmp_path / "static-squat" / "summary.json").exists()


SMALL = exo.sweep.SweepSpec(population=2, laws=["none", "mfac"], w_r=[0.5, 0.95], duration_s=30.0)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep-local")
    return out, exo.sweep.run(SMALL, out=out, threads=2)


def test_a_local_sweep_has_one_row_per_trial(local_sweep):
    out, table = local_sweep
    assert len(table) == 2 * 3
    assert list(table["wearer"]) == [0, 0, 0, 1, 1, 1]
    assert list(table["law"]) == ["none", "mfac", "mfac"] * 2
    assert table["w_r"].isna().tolist() == [True, False, False] * 2
    assert table["error"].isna().all(), table["error"]
    assert (table["energy_j"] > 0).all() and table["c_f"].between(5, 40).all(), table
    # MFAC with more weight on assistance spends more: w_r weighs fatigue against effort (eq 26).
    for _, wearer in table[table["law"] == "mfac"].groupby("wearer"):
        assert wearer["mean_p"].iloc[1] != wearer["mean_p"].iloc[0]
    assert table.attrs["spec"]["population"] == 2
    assert {"sweep.csv", "sweep.json", "sweep.png", "sweep.svg"} <= {p.name for p in out.iterdir()}
    # The CSV is the table.
    csv = pd.read_csv(out / "sweep.csv")
    assert list(csv["subject"]) == list(table["subject"])
    assert csv["energy_j"].to_numpy() == pytest.approx(table["energy_j"].to_numpy(), abs=1e-3)


def test_the_same_seed_gives_the_same_table_on_one_thread(local_sweep):
    _, table = local_sweep
    again = exo.sweep.run(SMALL, threads=1)
    pd.testing.assert_frame_equal(again, table)


def test_ray_gives_the_same_table_as_the_local_backend(local_sweep, tmp_path):
    ray = pytest.importorskip("ray")
    out, table = local_sweep
    on_ray = exo.sweep.run(
        SMALL,
        backend="ray",
        out=tmp_path,
        ray_init=dict(num_cpus=2, include_dashboard=False, log_to_driver=False),
    )
    assert not ray.is_initialized()  # the sweep started its Ray and shut it down
    pd.testing.assert_frame_equal(on_ray, table)
    assert (tmp_path / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()


def test_a_failed_calibration_is_reported_in_its_rows_not_dropped(monkeypatch):
    spec = exo.sweep.SweepSpec(population=2, laws=["none"], duration_s=5.0)
    real = exo.sweep._calibrate

    def flaky(spec_json, wearer):
        return (None, "calibration of wearer 1: endurance trial did not end") if wearer == 1 else real(spec_json, wearer)

    monkeypatch.setattr(exo.sweep, "_calibrate", flaky)
    with pytest.warns(RuntimeWarning, match="1 of 2 sweep trials failed"):
        table = exo.sweep.run(spec)
    assert len(table) == 2
    assert pd.isna(table["error"][0]) and table["energy_j"][0] > 0
    assert table["error"][1] == "calibration of wearer 1: endurance trial did not end"
    assert pd.isna(table["energy_j"][1]) and pd.isna(table["c_f"][1])


@pytest.mark.parametrize(
    "spec, message",
    [
        (dict(population=0), "population must be at least 1, got '0'"),
        (dict(laws=["mfac", "fuzzy"]), "law must be none, constant, constant:P or mfac, got 'fuzzy'"),
        (dict(w_r=[1.5]), "w_r must be within [0, 1], got '1.5'"),
        (dict(motion="walking"), "motion must be static_squat, periodic_squat, stair_stepping, got 'walking'"),
        (dict(duration_s=float("inf")), "duration_s must be in (0, 3600] s, got 'inf'"),
        (dict(population=2, bogus=1), "unexpected keyword argument 'bogus'"),
    ],
)
def test_bad_sweep_specs_are_refused_before_anything_runs(spec, message):
    with pytest.raises((ValueError, TypeError)) as e:
        exo.sweep.run(spec)
    assert message in str(e.value)


def test_a_bad_backend_and_a_bad_config_are_refused(tmp_path):
    with pytest.raises(ValueError, match="backend must be one of local, ray, got 'dask'"):
        exo.sweep.run(SMALL, backend="dask")
    bad = tmp_path / "bad.toml"
    bad.write_text("[device]\nname = 3\n")
    with pytest.raises(ValueError, match="bad.toml"):
        exo.sweep.run(SMALL, config=bad)
    with pytest.raises(ValueError, match="/dev/zero"):
        exo.sweep.run(SMALL, config="/dev/zero")


REPO = Path(__file__).resolve().parents[2]


def test_table1_for_s1_tabulates_exo_trains_fit_of_a_fresh_recording(tmp_path):
    """Table I for S1: S1's motions recorded, fitted by exo-train (the real pipeline), and the
    table is exactly the RMSEs exo-train's own report gives, beside the paper's."""
    pytest.importorskip("sklearn")
    r = exo.experiments.run("table1", subjects=["s1"], out=tmp_path)["table1"]
    t = r.summary.set_index(["motion", "split"])
    assert list(r.summary.columns) == ["subject", "motion", "split", "rmse", "rmse_paper"]
    assert len(t) == 10 and set(r.summary["subject"]) == {"s1"}
    report = json.loads((r.folder / "s1.train.json").read_text())
    for m in ("M1", "M2", "M3", "M4"):
        for split in ("train", "test"):
            assert t.loc[(m, split), "rmse"] == pytest.approx(report["motions"][m][f"rmse_{split}"], abs=1e-4)
            # The estimate tracks the EMG to a few hundredths, as in the paper.
            assert 0.005 < t.loc[(m, split), "rmse"] < 0.08
    assert t.loc[("total", "test"), "rmse"] == pytest.approx(report["total"]["rmse_test"], abs=1e-4)
    # The paper's column is Table I's S1 row.
    assert t.loc[("M4", "test"), "rmse_paper"] == pytest.approx(0.073)
    assert t.loc[("total", "train"), "rmse_paper"] == pytest.approx(0.055)
    # The model it left loads, was fitted on 1000 points, and names its recording by a relative path.
    model = tmp_path / "table1" / "models" / "s1.gpr.json"
    assert exo.gpr.GprModel.load(model).n_train == 1000
    assert json.loads(model.read_text())["payload"]["provenance"]["training"]["recording"] == "s1-rec"
    assert "| S1 | test |" in r.report and f"{t.loc[('M1', 'test'), 'rmse']:.3f}" in r.report
    assert {"table1.csv", "table1.json", "table1.png", "table1.svg", "report.md"} <= {p.name for p in r.folder.iterdir()}
    # A re-run reuses the fit.
    stamp = model.stat().st_mtime_ns
    again = exo.experiments.run("table1", subjects=["s1"], out=tmp_path)["table1"]
    assert model.stat().st_mtime_ns == stamp
    pd.testing.assert_frame_equal(again.summary, r.summary)


def test_stiffness_returns_the_studys_tables_and_statistics(tmp_path):
    r = exo.experiments.run("stiffness", out=tmp_path, participants=3, evaluations=20)["stiffness"]
    assert len(r.summary) == 3 * 5 * 6, "three participants, five sessions, six tracking blocks"
    assert set(r.summary.session) == {"Baseline", "Proportional", "Integral 1s", "Integral 2s", "Control"}
    assert len(r.cycles) == 3 * 5 * 7 * 4, "seven isometric blocks, two tasks, two muscles"
    assert set(r.series) == {"borg", "mvt", "slopes", "example"}
    assert r.statistics is not None and r.statistics["meta"]["participants"] == 3
    assert "## Statistics (Sec. 2.8)" in r.report
    with pytest.raises(ValueError, match="participants must be in"):
        exo.experiments.run("stiffness", out=tmp_path, participants=12)
