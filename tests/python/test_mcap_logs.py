"""MCAP logs written by `exo`, read with the independent `mcap` Python reader.

The logs come from `exo log write-demo` (synthetic records through the real logger and writer
thread). Checked: the expected channels with their schema names and encodings; every schema a
valid JSON Schema (draft 2020-12, `jsonschema` package) and every message valid against it;
counts, times and values consistent; `exo log check` / `info` on good and cut-off files; a
writer killed with SIGKILL recovered by `exo log recover` with at most about a second lost;
`exo log export-csv` equal to the messages; a controller log with NaN sensor faults (from
`exo-controller`) carrying the raw readings on `/exo/sensors`, `null` where a reading was NaN
and its exact bits in `non_finite`.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import struct
import subprocess
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[2]

TICK_CHANNELS = {
    "/exo/joints": "exo.Joints",
    "/exo/wrenches": "exo.Wrenches",
    "/exo/knee": "exo.Knee",
    "/exo/activation": "exo.Activation",
    "/exo/fatigue": "exo.Fatigue",
    "/exo/mfac": "exo.Mfac",
    "/exo/actuator": "exo.Actuator",
    "/exo/supervisor": "exo.Supervisor",
    "/exo/timing": "exo.Timing",
    "/exo/sensors": "exo.Sensors",
}
IMUS = ["thigh", "calf", "rear_shoe", "front_shoe"]
CHANNELS = {**TICK_CHANNELS, "/exo/events": "exo.Event", "/exo/log": "exo.LogStats", "/exo/config": "exo.Config"}
JOINTS = ["knee_sagittal", "knee_coronal", "ankle_flexion", "ankle_inversion", "mtp"]
TICK_NS = 10_000_000
DEMO_SECONDS = 3


def exo(exo_bin: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run([str(exo_bin), *args], capture_output=True, text=True, timeout=120)
    if check and result.returncode != 0:
        raise AssertionError(f"exo {' '.join(args)} failed ({result.returncode}): {result.stderr}")
    return result


@pytest.fixture(scope="session")
def demo_log(exo_bin: Path, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "demo.mcap"
    exo(exo_bin, "log", "write-demo", "--out", str(path), "--seconds", str(DEMO_SECONDS))
    return path


def read_log(path: Path):
    """(header, summary, metadata by name, {topic: [(schema, channel, message, decoded)]})."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        by_topic: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((schema, channel, message, json.loads(message.data)))
    return header, summary, metadata, by_topic


def validators(summary) -> dict[int, jsonschema.Draft202012Validator]:
    out = {}
    for schema_id, schema in summary.schemas.items():
        doc = json.loads(schema.data)
        jsonschema.Draft202012Validator.check_schema(doc)  # a valid JSON Schema document
        assert doc["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert doc["title"] == schema.name
        out[schema_id] = jsonschema.Draft202012Validator(doc)
    return out


def null_is_number(checker, instance) -> bool:
    # The log writes a non-finite number as null (JSON has none), in fields typed "number".
    return instance is None or jsonschema.Draft202012Validator.TYPE_CHECKER.is_type(instance, "number")


NullAsNumberValidator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    type_checker=jsonschema.Draft202012Validator.TYPE_CHECKER.redefine("number", null_is_number),
)


def test_channels_schema_names_and_encodings(demo_log: Path):
    header, summary, metadata, _ = read_log(demo_log)
    assert header.profile == "exo"
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == set(CHANNELS)
    for topic, channel in topics.items():
        schema = summary.schemas[channel.schema_id]
        assert schema.name == CHANNELS[topic]
        assert schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        assert channel.metadata["start_unix_ns"] == metadata["exo.session"]["start_unix_ns"]
    assert topics["/exo/joints"].metadata["joint_names"] == ",".join(JOINTS)
    assert summary.statistics.chunk_count >= DEMO_SECONDS
    assert {"exo.session", "exo.config", "exo.log_close"} <= set(metadata)
    assert metadata["exo.log_close"]["dropped_records"] == "0"


def test_every_message_decodes_and_validates_against_its_schema(demo_log: Path):
    _, summary, _, by_topic = read_log(demo_log)
    check = validators(summary)
    counts = summary.statistics.channel_message_counts
    for topic, messages in by_topic.items():
        for schema, channel, _, decoded in messages:
            check[schema.id].validate(decoded)
        assert len(messages) == counts[messages[0][1].id]
    for topic in TICK_CHANNELS:
        assert len(by_topic[topic]) == DEMO_SECONDS * 100
    # A message that breaks its schema is caught (the check can fail).
    knee = by_topic["/exo/knee"][0]
    broken = dict(knee[3], tau_kf="12")
    with pytest.raises(jsonschema.ValidationError):
        check[knee[0].id].validate(broken)


def test_times_ticks_and_values_are_consistent(demo_log: Path):
    _, _, metadata, by_topic = read_log(demo_log)
    start = int(metadata["exo.session"]["start_unix_ns"])
    for topic in TICK_CHANNELS:
        ticks = [d["tick"] for *_, d in by_topic[topic]]
        assert ticks == list(range(DEMO_SECONDS * 100)), topic
        for _, _, message, decoded in by_topic[topic]:
            assert message.log_time == message.publish_time == start + decoded["tick"] * TICK_NS
    for *_, knee in by_topic["/exo/knee"]:
        # The synthetic session computes tau_hat = tau_kf - tau_d (eq 4) in f64: the decimal
        # round trip must reproduce it bit for bit.
        assert knee["tau_hat"] == knee["tau_kf"] - knee["tau_d"]
    for *_, joints in by_topic["/exo/joints"]:
        assert list(joints["q"]) == JOINTS and joints["n_joints"] == len(JOINTS)
    for *_, mfac in by_topic["/exo/mfac"]:
        assert len(mfac["plan_p"]) == len(mfac["plan_force"]) == len(mfac["plan_fatigue"]) == mfac["horizon"]
        assert mfac["path"] in ("warm", "active_set", "clarabel") and mfac["path_code"] in (2, 3, 4)
    for *_, sensors in by_topic["/exo/sensors"]:
        # The synthetic session's IMU readings are 1 ms + 0.25 ms per IMU old.
        assert list(sensors["imu"]) == IMUS
        for k, name in enumerate(IMUS):
            imu = sensors["imu"][name]
            assert imu["time_ns"] == max(0, sensors["tick"] * TICK_NS - 1_000_000 - 250_000 * k)
            assert imu["status"] == 0 and all(isinstance(imu[a], float) for a in ("yaw", "pitch", "roll"))
        assert sensors["load_cell"]["time_ns"] <= sensors["tick"] * TICK_NS
        assert sensors["request"] == "none" and sensors["request_code"] == 0
        assert sensors["non_finite"] == []
    events = [d for *_, d in by_topic["/exo/events"]]
    assert [(e["from_state"], e["to_state"]) for e in events[:2]] == [("startup", "calibrating"), ("calibrating", "assisting")]
    assert by_topic["/exo/log"][-1][3]["records_written"] == DEMO_SECONDS * 100 + len(events)


def test_check_and_info_on_a_good_and_a_cut_off_log(exo_bin: Path, demo_log: Path, tmp_path: Path):
    ok = exo(exo_bin, "log", "check", str(demo_log))
    assert "ok:" in ok.stdout
    info = exo(exo_bin, "log", "info", str(demo_log)).stdout
    for topic, schema in CHANNELS.items():
        assert topic in info and schema in info
    assert "dropped 0" in info and "duration  2.990 s" in info

    data = demo_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    bad = exo(exo_bin, "log", "check", str(cut), check=False)
    assert bad.returncode != 0
    assert "truncated" in bad.stderr and "exo log recover" in bad.stderr
    assert exo(exo_bin, "log", "info", str(cut), check=False).returncode != 0
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    bad = exo(exo_bin, "log", "check", str(not_mcap), check=False)
    assert bad.returncode != 0 and "not an MCAP file" in bad.stderr


def test_sigkill_mid_run_is_recovered_with_at_most_a_second_lost(exo_bin: Path, tmp_path: Path):
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [str(exo_bin), "log", "write-demo", "--out", str(path), "--seconds", "30", "--realtime", "--progress"],
        stdout=subprocess.PIPE,
        text=True,
    )
    last_ns = None
    try:
        assert child.stdout is not None
        for line in child.stdout:
            if line.startswith("pushed "):
                last_ns = int(line.split()[2])
                if last_ns >= 2_700_000_000:
                    child.send_signal(signal.SIGKILL)
                    break
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL
    assert last_ns is not None

    assert exo(exo_bin, "log", "check", str(path), check=False).returncode != 0
    out = tmp_path / "killed.recovered.mcap"
    report = exo(exo_bin, "log", "recover", str(path), "-o", str(out)).stdout
    assert "recovered" in report and "without a data-end record" in report
    exo(exo_bin, "log", "check", str(out))

    _, summary, metadata, by_topic = read_log(out)
    assert summary is not None and summary.statistics.message_count > 0
    assert "exo.recovery" in metadata and "exo.session" in metadata
    check = validators(summary)
    for messages in by_topic.values():
        for schema, _, _, decoded in messages:
            check[schema.id].validate(decoded)
    start = int(metadata["exo.session"]["start_unix_ns"])
    recovered_ns = summary.statistics.message_end_time - start
    lost_s = (last_ns - recovered_ns) * 1e-9
    assert 0 <= lost_s <= 1.25, f"lost {lost_s:.3f} s"
    ticks = [d["tick"] for *_, d in by_topic["/exo/knee"]]
    assert ticks == list(range(len(ticks))) and ticks[-1] * TICK_NS == recovered_ns


def test_export_csv_equals_the_messages(exo_bin: Path, demo_log: Path, tmp_path: Path):
    out_dir = tmp_path / "csv"
    exo(exo_bin, "log", "export-csv", str(demo_log), "-o", str(out_dir), "--channel", "knee", "--channel", "mfac")
    assert sorted(p.name for p in out_dir.iterdir()) == ["exo_knee.csv", "exo_mfac.csv"]
    _, _, _, by_topic = read_log(demo_log)
    with open(out_dir / "exo_mfac.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(by_topic["/exo/mfac"])
    for row, (_, _, message, decoded) in zip(rows, by_topic["/exo/mfac"]):
        assert int(row["log_time_ns"]) == message.log_time
        assert row["law"] == decoded["law"]
        for i, value in enumerate(decoded["plan_force"]):
            assert float(row[f"plan_force[{i}]"]) == value
        assert float(row["cost"]) == decoded["cost"]
    with open(out_dir / "exo_knee.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header == ["log_time_ns", "time_s", "tick", "flexion", "tau_kf", "tau_d", "tau_hat"]


def test_a_controller_log_with_nan_readings_keeps_them_exactly(exo_controller_bin: Path, tmp_path: Path):
    model = ROOT / "models" / "s1-default.gpr.json"
    text = (ROOT / "config" / "default.toml").read_text()
    text = text.replace('gpr_model = "../models/s1-default.gpr.json"', f"gpr_model = {json.dumps(str(model))}", 1)
    text += '\n[[sim.faults]]\ntarget = "imu.calf"\nkind = "nan"\nstart_s = 2.0\nduration_s = 0.05\n'
    config = tmp_path / "device.toml"
    config.write_text(text)
    log = tmp_path / "nan.mcap"
    run = subprocess.run(
        [str(exo_controller_bin), "--config", str(config), "--duration", "3", "--log", str(log)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    # The NaN burst faults the session, and the exit code says so (3: ended in fault).
    assert run.returncode == 3, run.stdout + run.stderr
    assert "session: faulted (exit code 3)" in run.stdout

    _, summary, _, by_topic = read_log(log)
    assert set(TICK_CHANNELS) <= set(by_topic)
    schemas = {s.name: json.loads(s.data) for s in summary.schemas.values()}
    sensors_schema = schemas["exo.Sensors"]
    NullAsNumberValidator.check_schema(sensors_schema)
    check = {name: NullAsNumberValidator(doc) for name, doc in schemas.items()}
    for topic in TICK_CHANNELS:
        for schema, _, _, decoded in by_topic[topic]:
            check[schema.name].validate(decoded)
    sensors = [d for *_, d in by_topic["/exo/sensors"]]
    assert [d["tick"] for d in sensors] == [d["tick"] for *_, d in by_topic["/exo/knee"]]

    faulted = [d for d in sensors if d["imu"]["calf"]["pitch"] is None]
    assert faulted, "the NaN calf readings are in the log"
    for d in faulted:
        calf = d["imu"]["calf"]
        assert calf["yaw"] is None and calf["roll"] is None
        entries = {(e["field"], e["index"]): e for e in d["non_finite"]}
        for index in (3, 4, 5):  # calf yaw, pitch, roll in TickRecord.imu_euler_deg
            entry = entries[("imu_euler_deg", index)]
            assert entry["value"] == "NaN"
            assert math.isnan(struct.unpack("<d", struct.pack("<Q", entry["bits"]))[0])
    clean = [d for d in sensors if d["imu"]["calf"]["pitch"] is not None]
    assert all(isinstance(d["imu"]["calf"]["pitch"], float) for d in clean)
    assert not any(e["field"] == "imu_euler_deg" for d in clean for e in d["non_finite"])
    assert any(d["fault_names"] for *_, d in by_topic["/exo/supervisor"]), "the NaN raised a fault"
