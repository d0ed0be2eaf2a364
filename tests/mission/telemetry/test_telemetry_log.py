"""The MCAP flight log: Foxglove schemas, read back by the real mcap reader, crash safety."""

from __future__ import annotations

import io
import json

import jsonschema
import pytest
from mcap.reader import make_reader

from mission.errors import LogError
from mission.telemetry import schemas as S
from mission.telemetry.reader import read_flight_log, validate_flight_log
from mission.telemetry.writer import FlightLogWriter

T0 = 1_700_000_000 * 10**9


def _write_all_streams(w: FlightLogWriter, n: int = 50) -> None:
    for i in range(n):
        t = T0 + i * 100_000_000
        for d in (1, 2):
            w.location(d, t, 47.39 + i * 1e-6, 8.54, 500.0 + d)
            w.pose(d, t, (i * 0.1, d * 1.0, 10.0), (1.0, 0.0, 0.0, 0.0))
            w.battery(d, t, 16.2, 100 - i * 0.1)
            w.gimbal(d, t, -30.0, 5.0, 0.0)
    w.flight_mode(1, T0, "MISSION")
    w.armed(1, T0, True, True)
    w.mission_progress(1, T0, 1, 3, 10)
    w.photo(1, T0, index=0, lat_deg=47.39, lon_deg=8.54, alt_amsl_m=500.0, relative_alt_m=12.0,
            gimbal_pitch_deg=-30.0, gimbal_yaw_deg=0.0)
    w.event(T0, "WARNING", "uav2 fell behind")


def test_log_reads_back_with_mcap_reader_and_every_message_is_valid():
    buf = io.BytesIO()
    with FlightLogWriter(buf) as w:
        _write_all_streams(w)
        w.attach("uav1.plan", b'{"fileType": "Plan"}')
        w.attach("missions.json", b'{"version": 1}')
    reader = make_reader(io.BytesIO(buf.getvalue()))
    summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count > 0
    names = {s.name for s in summary.schemas.values()}
    assert {S.LOCATION_FIX_NAME, S.POSE_IN_FRAME_NAME, S.LOG_NAME, S.BATTERY_NAME, S.PHOTO_NAME} <= names
    count = 0
    for schema, channel, message in reader.iter_messages():
        assert schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        sch = json.loads(schema.data)
        jsonschema.Draft202012Validator.check_schema(sch)
        jsonschema.validate(json.loads(message.data), sch, cls=jsonschema.Draft202012Validator)
        data = json.loads(message.data)
        # the Foxglove timestamp is the MCAP log time
        assert data["timestamp"]["sec"] * 10**9 + data["timestamp"]["nsec"] == message.log_time
        count += 1
    assert count == summary.statistics.message_count
    atts = {a.name for a in make_reader(io.BytesIO(buf.getvalue())).iter_attachments()}
    assert atts == {"uav1.plan", "missions.json"}
    log = read_flight_log(io.BytesIO(buf.getvalue()))
    assert not log.truncated
    assert validate_flight_log(log) == []
    assert log.drone_ids() == [1, 2]


def test_foxglove_schemas_have_foxglove_fields():
    # the fields Foxglove's LocationFix, PoseInFrame and FrameTransform require
    assert S.LOCATION_FIX["required"] == [
        "timestamp", "frame_id", "latitude", "longitude", "altitude",
        "position_covariance", "position_covariance_type",
    ]
    assert S.POSE_IN_FRAME["required"] == ["timestamp", "frame_id", "pose"]
    assert set(S.POSE_IN_FRAME["properties"]["pose"]["properties"]) == {"position", "orientation"}
    assert S.FRAME_TRANSFORM["required"] == ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
    for name, schema in S.ALL.items():
        assert schema["title"] == name
        jsonschema.Draft202012Validator.check_schema(schema)


def test_crash_leaves_a_readable_log(tmp_path):
    path = tmp_path / "crash.mcap"
    w = FlightLogWriter(path, flush_interval_s=0.0)  # flush after every message
    _write_all_streams(w, n=30)
    w.flush()
    # the process "dies" here: no close(), no footer
    size = path.stat().st_size
    log = read_flight_log(path)
    assert log.truncated
    assert len(log.drone(1, "location")) == 30
    assert validate_flight_log(log) == []
    # a cut in the middle of a record: everything before the cut survives
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: size * 2 // 3])
    log2 = read_flight_log(cut)
    assert log2.truncated
    assert 0 < len(log2.drone(1, "location")) < 30
    assert validate_flight_log(log2) == []
    w.close()


def test_periodic_flush_writes_chunks_while_flying(tmp_path):
    path = tmp_path / "live.mcap"
    w = FlightLogWriter(path, flush_interval_s=0.0)
    w.location(1, T0, 47.0, 8.0, 500.0)
    w.location(1, T0 + 1, 47.0, 8.0, 501.0)
    assert len(read_flight_log(path).drone(1, "location")) == 2
    w.close()
    assert not read_flight_log(path).truncated


@pytest.mark.parametrize(
    "data",
    [b"", b"not an mcap file at all", b"\x89MCAP0\r\n" + b"\xff" * 3],
    ids=["empty", "text", "magic-then-garbage"],
)
def test_unreadable_logs_raise_log_error(tmp_path, data):
    p = tmp_path / "bad.mcap"
    p.write_bytes(data)
    with pytest.raises(LogError):
        read_flight_log(p)


@pytest.mark.parametrize(
    "bad",
    [
        lambda w: w.location(1, T0, float("nan"), 8.0, 500.0),
        lambda w: w.pose(1, T0, (float("inf"), 0.0, 0.0)),
    ],
    ids=["nan-latitude", "inf-position"],
)
def test_non_finite_values_are_refused(bad):
    w = FlightLogWriter(io.BytesIO())
    with pytest.raises(LogError):
        bad(w)


def test_missing_values_are_null_and_valid():
    buf = io.BytesIO()
    with FlightLogWriter(buf) as w:
        w.battery(1, T0, float("nan"), None)
        w.photo(1, T0, index=3, lat_deg=47.0, lon_deg=8.0, alt_amsl_m=500.0)
    log = read_flight_log(io.BytesIO(buf.getvalue()))
    assert log.drone(1, "battery")[0].data["voltage_v"] is None
    assert validate_flight_log(log) == []


def test_validator_catches_a_message_that_breaks_its_schema():
    buf = io.BytesIO()
    with FlightLogWriter(buf) as w:
        w.write("/uav1/battery", S.BATTERY_NAME, T0, {"drone_id": 1, "voltage_v": "high", "remaining_percent": 50})
    problems = validate_flight_log(read_flight_log(io.BytesIO(buf.getvalue())))
    assert len(problems) == 1 and "/uav1/battery" in problems[0]


def test_write_after_close_raises():
    w = FlightLogWriter(io.BytesIO())
    w.close()
    with pytest.raises(LogError):
        w.flight_mode(1, T0, "HOLD")
