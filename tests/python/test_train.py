"""The training pipeline (exo.train, `exo-train`): end to end on a synthetic recording with a
known activation map, the Fig. 5 processing against SciPy, and recording validation errors.

Synthetic recording: knee trajectories (torque, angle) at 200 Hz for four motion patterns, a
known nonlinear activation map a(torque, angle), and EMG = band-limited Gaussian noise (20-450
Hz) times a(t) at 1000 Hz; the MVC is the envelope level of the same noise at a = 1. The
pipeline must recover the map (oracle: the map itself) and its model must load in Rust
(exo.gpr.GprModel.load) and reproduce the report.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

scipy_signal = pytest.importorskip("scipy.signal")
pytest.importorskip("sklearn")

from exo import train  # noqa: E402
from exo.gpr import GprModel  # noqa: E402

FS_EMG, FS_KNEE, DURATION = 1000.0, 200.0, 24.0


def true_activation(torque, angle):
    return 1.0 / (1.0 + np.exp(-(torque - 35.0) / 10.0)) * (0.45 + 0.4 * np.sin(1.6 * angle))


def trajectories(motion: str, t: np.ndarray):
    """(angle rad, knee torque, internal torque) of four distinct motion patterns."""
    w = 2 * np.pi / {"M1": 6.0, "M2": 4.0, "M3": 5.0, "M4": 3.0}[motion]
    if motion == "M1":  # stand to squat
        angle = 0.9 + 0.75 * np.sin(w * t)
        torque = 15.0 + 45.0 * angle
    elif motion == "M2":  # lift, lateral
        angle = 0.6 + 0.5 * np.sin(w * t)
        torque = 40.0 + 30.0 * np.sin(w * t + 0.7)
    elif motion == "M3":  # lift, front
        angle = 1.0 + 0.6 * np.sin(w * t)
        torque = 55.0 + 25.0 * np.sin(2 * w * t)
    else:  # stairs
        angle = 0.8 + 0.6 * np.abs(np.sin(w * t))
        torque = 20.0 + 60.0 * np.abs(np.sin(w * t + 0.3))
    internal = torque - 5.0 * (1 + np.sin(w * t))  # the device carries a little (eq 4)
    return angle, torque, internal


def band_noise(n: int, rng) -> np.ndarray:
    sos = scipy_signal.butter(4, [20.0, 450.0], btype="bandpass", fs=FS_EMG, output="sos")
    x = scipy_signal.sosfilt(sos, rng.standard_normal(n + 2000))[2000:]
    return x / np.std(x)


def make_recording(root: Path, *, angle_unit: str = "rad", seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    gain = 0.8  # mV
    motions = {}
    for mid in ("M1", "M2", "M3", "M4"):
        t_emg = np.arange(int(DURATION * FS_EMG)) / FS_EMG
        t_knee = np.arange(int(DURATION * FS_KNEE)) / FS_KNEE
        a_emg = true_activation(*[trajectories(mid, t_emg)[i] for i in (2, 0)])
        angle, torque, internal = trajectories(mid, t_knee)
        motions[mid] = {
            "t_emg": t_emg,
            "emg": gain * a_emg * band_noise(len(t_emg), rng),
            "t_knee": t_knee,
            "knee_angle": np.degrees(angle) if angle_unit == "deg" else angle,
            "knee_torque": torque,
            "knee_internal_torque": internal,
        }
    mvc = float(np.mean(train.envelope(gain * band_noise(int(30 * FS_EMG), rng), FS_EMG)[3000:-3000]))
    meta = {
        "subject": {"id": "SYN1", "height_m": 1.76, "mass_kg": 72.0},
        "emg": {"muscle": "vastus_lateralis", "unit": "mV", "sample_rate_hz": FS_EMG, "mvc": mvc},
        "knee": {"sample_rate_hz": FS_KNEE, "angle_unit": angle_unit, "torque_unit": "N*m"},
        "motions": [{"id": m, "description": d} for m, d in
                    zip(motions, ["stand to squat", "lift lateral", "lift front", "stairs"])],
    }
    return train.write_recording(root, meta, motions)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return make_recording(tmp_path_factory.mktemp("rec") / "SYN1")


def test_emg_chain_matches_scipy(recording):
    rec = train.read_recording(recording)
    m = rec.motions[0]
    band = scipy_signal.butter(4, [20.0, 450.0], btype="bandpass", fs=FS_EMG, output="sos")
    low = scipy_signal.butter(2, 1.0, btype="low", fs=FS_EMG, output="sos")
    env = scipy_signal.sosfiltfilt(low, np.abs(scipy_signal.sosfilt(band, m.emg)))
    np.testing.assert_allclose(train.envelope(m.emg, FS_EMG), env, rtol=0, atol=1e-9)
    ref = np.clip(env / rec.mvc, 0.0, 1.0)
    np.testing.assert_allclose(train.activation(m.emg, FS_EMG, rec.mvc), ref, rtol=0, atol=1e-9)
    # A rest level comes off in power: electrode noise adds to the muscle's signal in power.
    rest = 0.05 * rec.mvc
    ref_rest = np.sqrt(np.clip(env**2 - rest**2, 0.0, None) / (rec.mvc**2 - rest**2)).clip(0.0, 1.0)
    np.testing.assert_allclose(train.activation(m.emg, FS_EMG, rec.mvc, rest), ref_rest, rtol=0, atol=1e-9)
    X, y = train.motion_samples(rec, m)
    np.testing.assert_allclose(y, np.interp(m.t_knee, m.t_emg, ref), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(X[:, 0], m.knee_internal_torque)


def test_split_uses_equally_spaced_points_of_each_half():
    X = np.arange(40.0).reshape(20, 2)
    y = np.arange(20.0)
    Xtr, ytr, Xte, yte = train.split_halves(X, y, 4)
    np.testing.assert_array_equal(ytr, np.round(np.linspace(0, 9, 4)))
    np.testing.assert_array_equal(yte, 10 + np.round(np.linspace(0, 9, 4)))
    with pytest.raises(train.RecordingError, match="fewer than --points-per-pattern 11"):
        train.split_halves(X, y, 11, "M1")


def test_pipeline_end_to_end(recording, tmp_path, capsys):
    out = tmp_path / "models" / "syn1.gpr.json"
    progress = tmp_path / "progress.txt"
    with progress.open("w") as stream:
        report = train.train(recording, out, restarts=1, seed=3, points_per_pattern=80, progress=stream)
    text = progress.read_text()
    assert "optimizer run 1/2" in text and "optimizer run 2/2" in text and "evaluations" in text

    report_path = tmp_path / "models" / "syn1.gpr.report.json"
    assert json.loads(report_path.read_text()) == report
    assert list(report["motions"]) == ["M1", "M2", "M3", "M4"]
    assert report["total"]["n_train"] == 320 and report["total"]["n_test"] == 320
    for m in report["motions"].values():
        assert m["rmse_train"] < 0.08 and m["rmse_test"] < 0.1, report["motions"]
    assert report["total"]["rmse_test"] < 0.07, report["total"]

    # The exported model loads in Rust and reproduces the report's test RMSE.
    model = GprModel.load(out)
    s = model.summary()
    assert s["provenance"]["subject_id"] == "SYN1"
    assert s["inputs"]["units"] == ["N*m", "rad"]
    assert s["provenance"]["training"]["settings"] == {"points_per_pattern": 80, "restarts": 1, "seed": 3}
    rec = train.read_recording(recording)
    err = []
    for motion in rec.motions:
        X, y = train.motion_samples(rec, motion)
        _, _, Xte, yte = train.split_halves(X, y, 80)
        pred = model.predict(Xte)
        assert train.rmse(pred, yte) == pytest.approx(report["motions"][motion.id]["rmse_test"], abs=1e-9)
        err.append(pred - true_activation(Xte[:, 0], Xte[:, 1]))
    # Against the known map itself (the oracle): the EMG-derived estimate recovers it.
    assert float(np.sqrt(np.mean(np.concatenate(err) ** 2))) < 0.06

    table = train.format_table(report)
    assert re.search(r"^Train(\s+\d\.\d{3}){5}$", table, re.M) and re.search(r"^Test(\s+\d\.\d{3}){5}$", table, re.M)


def test_cli_module_and_console_script(recording, tmp_path):
    out = tmp_path / "cli.json"
    cmd = [sys.executable, "-m", "exo.train", str(recording), "--out", str(out),
           "--restarts", "0", "--points-per-pattern", "40", "--subject", "S7"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "RMSE of measured and estimated muscle activation (subject S7)" in r.stdout
    assert "optimizer run 1/1" in r.stderr
    assert GprModel.load(out).summary()["provenance"]["subject_id"] == "S7"
    assert (tmp_path / "cli.report.json").is_file()

    r = subprocess.run([sys.executable, "-m", "exo.train", str(tmp_path / "nope"), "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1
    assert "exo-train: error:" in r.stderr and "meta.json is missing" in r.stderr

    script = shutil.which("exo-train") or str(Path(sys.executable).parent / "exo-train")
    if not os.path.exists(script):
        pytest.skip("exo-train console script not installed in this environment")
    r = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "--points-per-pattern" in r.stdout


def test_degrees_are_converted(tmp_path):
    rad = train.read_recording(make_recording(tmp_path / "rad", angle_unit="rad", seed=1))
    deg = train.read_recording(make_recording(tmp_path / "deg", angle_unit="deg", seed=1))
    np.testing.assert_allclose(deg.motions[0].knee_angle, rad.motions[0].knee_angle, atol=1e-12)


def test_mvc_trial(tmp_path):
    root = make_recording(tmp_path / "r", seed=2)
    meta = json.loads((root / "meta.json").read_text())
    t = np.arange(5000) / FS_EMG
    emg = 0.5 * np.sin(2 * np.pi * 80 * t)
    with (root / "MVC_emg.csv").open("w") as f:
        f.write("t,emg\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, emg)))
    del meta["emg"]["mvc"]
    meta["emg"]["mvc_trial"] = "MVC_emg.csv"
    (root / "meta.json").write_text(json.dumps(meta))
    rec = train.read_recording(root)
    assert rec.mvc == pytest.approx(np.max(train.envelope(emg, FS_EMG)), rel=1e-12)
    assert rec.mvc_source == "max envelope of MVC_emg.csv"


def _edit_meta(root: Path, edit) -> None:
    meta = json.loads((root / "meta.json").read_text())
    edit(meta)
    (root / "meta.json").write_text(json.dumps(meta))


def _edit_csv(path: Path, line: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")


BAD_META = [
    (lambda m: m.update(format_version=2), "meta.json: format_version 2 is not supported (this exo reads version 1)"),
    (lambda m: m.update(format="other"), "meta.json: format must be 'exo-recording' (got 'other')"),
    (lambda m: m["subject"].pop("id"), "meta.json: subject.id must be a non-empty string (got None)"),
    (lambda m: m["subject"].update(mass_kg=-3), "meta.json: subject.mass_kg must be a positive number (got -3)"),
    (lambda m: m["emg"].update(sample_rate_hz="fast"), "meta.json: emg.sample_rate_hz must be a positive number (got 'fast')"),
    (lambda m: m["emg"].update(sample_rate_hz=800), "meta.json: emg.sample_rate_hz must exceed 900 Hz for the 450 Hz band edge (got 800)"),
    (lambda m: m["emg"].pop("mvc"), "meta.json: give exactly one of emg.mvc (a number) or emg.mvc_trial (a CSV file)"),
    (lambda m: m["emg"].update(rest=1e9), "must exceed emg.rest"),
    (lambda m: m["knee"].update(angle_unit="grad"), "meta.json: knee.angle_unit must be 'rad' or 'deg' (got 'grad')"),
    (lambda m: m["knee"].update(torque_unit="lbf*ft"), "meta.json: knee.torque_unit must be 'N*m' (got 'lbf*ft')"),
    (lambda m: m.update(motions=[]), "meta.json: motions must be a non-empty list"),
    (lambda m: m["motions"].append({"id": "M1"}), "meta.json: motions[4].id 'M1' is repeated"),
    (lambda m: m["motions"].append({"id": "M 5"}), "meta.json: motions[4].id must match"),
    (lambda m: m["motions"].append({"id": "M5"}), "M5_emg.csv: file is missing"),
    (lambda m: m.update(extra=1), "meta.json: unknown field 'extra'"),
]


@pytest.mark.parametrize("edit,message", BAD_META, ids=[m[:40] for _, m in BAD_META])
def test_bad_meta_is_refused(recording, tmp_path, edit, message):
    root = Path(shutil.copytree(recording, tmp_path / "bad"))
    _edit_meta(root, edit)
    with pytest.raises(train.RecordingError, match=re.escape(message)):
        train.read_recording(root)


BAD_CSV = [
    ("M2_knee.csv", 1, "t,angle,knee_torque,knee_internal_torque",
     "M2_knee.csv: header must be t,knee_angle,knee_torque,knee_internal_torque (got t,angle,knee_torque,knee_internal_torque)"),
    ("M2_knee.csv", 10, "0.04,abc,1,1", "M2_knee.csv line 10: knee_angle is not a number ('abc')"),
    ("M2_knee.csv", 10, "0.04,nan,1,1", "M2_knee.csv line 10: knee_angle is not finite (nan)"),
    ("M2_knee.csv", 10, "0.04,1,1", "M2_knee.csv line 10: 3 values, expected 4"),
    ("M1_emg.csv", 6, "0.003,0.1", "M1_emg.csv line 6: t is not strictly increasing (0.003 after 0.003)"),
    ("M1_emg.csv", 6, "0.0049,0.1", "M1_emg.csv line 6: sample spacing 0.0019 s does not match emg.sample_rate_hz = 1000 Hz"),
]


@pytest.mark.parametrize("name,line,text,message", BAD_CSV, ids=[m[:40] for *_, m in BAD_CSV])
def test_bad_csv_is_refused(recording, tmp_path, name, line, text, message):
    root = Path(shutil.copytree(recording, tmp_path / "bad"))
    _edit_csv(root / name, line, text)
    with pytest.raises(train.RecordingError, match=re.escape(message)):
        train.read_recording(root)


def test_bad_pipeline_arguments(recording, tmp_path):
    with pytest.raises(ValueError, match=re.escape("restarts must be >= 0 (got -1)")):
        train.train(recording, tmp_path / "m.json", restarts=-1)
    with pytest.raises(ValueError, match=re.escape("points_per_pattern must be >= 2 (got 1)")):
        train.train(recording, tmp_path / "m.json", points_per_pattern=1)
    with pytest.raises(train.RecordingError, match="fewer than --points-per-pattern 5000"):
        train.train(recording, tmp_path / "m.json", points_per_pattern=5000)
