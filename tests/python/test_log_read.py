"""`exo.log.read`: a controller's MCAP log as pandas DataFrames, decoded in Rust by exo-log,
checked against the independent `mcap` Python reader's decoding of the same file.

The log comes from the real controller (`exo-controller`, lock-step on the simulated S1).
Checked: one DataFrame per channel, one row per message, `time_s` the index (seconds since the
session start); columns named after the record fields, each equal to the JSON value the `mcap`
reader decodes at that field's key (NaN where the JSON has null); units and descriptions from
the field table; the session metadata; and bad input (missing, truncated, corrupt, empty files,
a directory) raising FileNotFoundError or `exo.log.LogFileError` with a clear message.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

import exo
import exo.log

ROOT = Path(__file__).resolve().parents[2]
JOINTS = ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"]
IMUS = ["thigh", "calf", "rear_shoe", "front_shoe"]


@pytest.fixture(scope="module")
def controller_log(tmp_path_factory, exo_controller_bin: Path) -> Path:
    log = tmp_path_factory.mktemp("log-read") / "session.mcap"
    run = subprocess.run(
        [str(exo_controller_bin), "--duration", "6", "--log", str(log)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    return log


def mcap_messages(path: Path):
    """({topic: [(log_time, decoded JSON)]}, metadata by name), read with the `mcap` package."""
    by_topic: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return by_topic, metadata


def as_float(x) -> float:
    return math.nan if x is None else float(x)


def same(column: pd.Series, values: list) -> None:
    """`column` equals `values` exactly, NaN where a value is None (JSON null)."""
    expected = np.array([as_float(v) for v in values])
    got = column.to_numpy(dtype=float)
    assert got.shape == expected.shape, (column.name, got.shape, expected.shape)
    assert np.array_equal(got, expected, equal_nan=True), column.name


# Column of exo.log -> how the `mcap` reader's JSON holds it (field table: record field -> key).
COLUMNS = {
    "/exo/knee": {
        "knee_flexion": lambda d: d["flexion"],
        "tau_kf": lambda d: d["tau_kf"],
        "tau_d": lambda d: d["tau_d"],
        "tau_hat": lambda d: d["tau_hat"],
    },
    "/exo/activation": {
        "activation": lambda d: d["E"],
        "activation_mean": lambda d: d["mean"],
        "activation_std": lambda d: d["std"],
    },
    "/exo/fatigue": {"fatigue": lambda d: d["V"], "fatigue_mode_code": lambda d: d["mode_code"]},
    "/exo/actuator": {
        "force_ref": lambda d: d["force_ref"],
        "force_measured": lambda d: d["force_measured"],
        "motor_current": lambda d: d["motor_current"],
        "power": lambda d: d["power"],
    },
    "/exo/mfac": {
        "plan_p[0]": lambda d: d["plan_p"][0] if d["plan_p"] else None,
        "solver_cost": lambda d: d["cost"],
        "horizon": lambda d: d["horizon"],
        "w_r": lambda d: d["w_r"],
    },
    "/exo/supervisor": {"supervisor_code": lambda d: d["state_code"], "faults": lambda d: d["faults"]},
    "/exo/joints": {
        **{f"q.{j}": (lambda j: lambda d: d["q"][j])(j) for j in JOINTS},
        "gravity_base.z": lambda d: d["gravity_base"]["z"],
    },
    "/exo/wrenches": {
        "wrench_front.force.z": lambda d: d["front"]["force"]["z"],
        "wrench_rear.torque.x": lambda d: d["rear"]["torque"]["x"],
    },
    "/exo/timing": {"compute_time": lambda d: d["compute_time"], "overruns": lambda d: d["overruns"]},
    "/exo/sensors": {
        **{f"imu_euler_deg.{imu}.pitch": (lambda imu: lambda d: d["imu"][imu]["pitch"])(imu) for imu in IMUS},
        "sensor_status.load_cell": lambda d: d["load_cell"]["status"],
    },
}


def test_every_channel_is_a_dataframe_equal_to_the_mcap_readers_decoding(controller_log: Path):
    log = exo.log.read(controller_log)
    by_topic, metadata = mcap_messages(controller_log)
    assert set(log) == set(by_topic)
    start = int(metadata["exo.session"]["start_unix_ns"])
    assert log.session == metadata["exo.session"]
    assert log.metadata["exo.config"]["text"] == metadata["exo.config"]["text"]
    assert log.incomplete_tail is None

    for topic, messages in by_topic.items():
        df = log[topic]
        assert isinstance(df, pd.DataFrame)
        assert len(df) == len(messages), topic
        assert df.index.name == "time_s"
        times = np.array([(t - start) * 1e-9 for t, _ in messages])
        assert np.allclose(df.index.to_numpy(), times, rtol=0, atol=1e-9), topic
        if "tick" in df:
            assert df["tick"].tolist() == [d["tick"] for _, d in messages], topic
        for column, get in COLUMNS.get(topic, {}).items():
            same(df[column], [get(d) for _, d in messages])

    knee = log["knee"]
    assert knee is log["/exo/knee"]
    assert len(knee) > 500, "6 s of 100 Hz ticks"
    assert knee.index.is_monotonic_increasing
    sup = log["supervisor"]
    assert sup["supervisor"].tolist() == [d["state"] for _, d in by_topic["/exo/supervisor"]]
    assert sup["faults_names"].tolist() == [",".join(d["fault_names"]) for _, d in by_topic["/exo/supervisor"]]
    assert "assisting" in set(sup["supervisor"])
    fatigue = log["fatigue"]
    assert fatigue["fatigue_mode"].tolist() == [d["mode"] for _, d in by_topic["/exo/fatigue"]]
    events = log["events"]
    assert events["to_state"].tolist() == [d["to_state"] for _, d in by_topic["/exo/events"]]
    assert events["message"].tolist() == [d["message"] for _, d in by_topic["/exo/events"]]


def test_columns_carry_the_units_and_descriptions_of_the_field_table(controller_log: Path):
    log = exo.log.read(controller_log)
    units = log.units("knee")
    assert units["tau_hat"] == "N m" and units["knee_flexion"] == "rad"
    assert log.units("actuator")["force_ref"] == "N" and log.units("actuator")["force_measured"] == "N"
    assert log.units("activation")["activation"] == ""
    assert log.units("joints")["gravity_base.x"] == "m/s^2"
    assert log.units("sensors")["imu_euler_deg.thigh.yaw"] == "deg"
    assert log.units("wrenches")["wrench_front.torque.y"] == "N m"
    assert "eq 4" in log["knee"].attrs["descriptions"]["tau_hat"]
    assert set(log["knee"].attrs["units"]) == set(log["knee"].columns) | {"time_s"}
    with pytest.raises(KeyError, match="/exo/knee"):
        log["kneee"]
    assert "knee" in log and "/exo/knee" in log and "kneee" not in log


def test_a_missing_file_raises_file_not_found(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="nothing.mcap"):
        exo.log.read(tmp_path / "nothing.mcap")


def test_a_truncated_log_raises_log_file_error_saying_to_recover(controller_log: Path, tmp_path: Path):
    data = controller_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(exo.log.LogFileError, match="recover"):
        exo.log.read(cut)
    assert issubclass(exo.log.LogFileError, OSError)


@pytest.mark.parametrize(
    "content",
    [b"", b"not an mcap file at all", b"\x89MCAP0\r\n" + b"\x00" * 64],
    ids=["empty", "text", "magic-then-zeros"],
)
def test_a_file_that_is_not_a_log_raises_log_file_error(tmp_path: Path, content: bytes):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    with pytest.raises(exo.log.LogFileError) as info:
        exo.log.read(bad)
    assert "bad.mcap" in str(info.value)


def test_corrupt_bytes_inside_a_log_raise_not_crash(controller_log: Path, tmp_path: Path):
    data = bytearray(controller_log.read_bytes())
    # Scramble a stretch in the middle (chunk data): the CRC or the JSON fails, never Python.
    mid = len(data) // 2
    data[mid : mid + 256] = bytes((b * 7 + 13) % 256 for b in data[mid : mid + 256])
    bad = tmp_path / "scrambled.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(exo.log.LogFileError):
        exo.log.read(bad)


def test_a_directory_is_refused(tmp_path: Path):
    with pytest.raises(OSError, match=str(tmp_path.name)):
        exo.log.read(tmp_path)
