"""Writing the flight log: :class:`FlightLogWriter`, one MCAP file per flight with the
``mcap`` library (layout: :mod:`mission.telemetry.topics`).

Choices:

* Chunks are small (64 KiB, zstd) and the writer is flushed at least every
  ``flush_interval_s`` of wall time, so a crash loses at most that much: the file up to the
  last flushed chunk reads back with the mcap stream reader
  (:func:`mission.telemetry.reader.read_flight_log` reads such a truncated file and says so).
* The log is written in place (not to a temporary file renamed at the end): a log that
  only appears after a clean landing would be lost in exactly the crash it is meant for.
* JSON has no NaN: a missing value is written as null; a non-finite position is refused
  (:class:`mission.errors.LogError`).
* Every message written is also handed, encoded, to the writer's ``sinks``
  (:mod:`mission.telemetry.sinks`: a live view gets the same messages as the file).
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from pathlib import Path
from typing import IO, Any, Sequence

from mcap.writer import CompressionType, Writer

from mission.errors import LogError
from mission.telemetry import schemas as S
from mission.telemetry.sinks import MessageSink, deliver
from mission.telemetry.attitude import compass_deg
from mission.telemetry.topics import DRONE_STREAMS, ENU_FRAME, EVENTS_TOPIC, drone_topic

#: Colours of the drones' LocationFix (Foxglove's Map panel draws each in its own).
_COLOURS = [
    (0.12, 0.47, 0.71),
    (1.0, 0.5, 0.05),
    (0.17, 0.63, 0.17),
    (0.84, 0.15, 0.16),
    (0.58, 0.4, 0.74),
    (0.55, 0.34, 0.29),
]


def stamp(t_ns: int) -> dict[str, int]:
    """A Foxglove ``time`` from nanoseconds."""
    t_ns = max(0, int(t_ns))
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _num(x: float | None) -> float | None:
    """JSON has no NaN: a missing value is null."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


class FlightLogWriter:
    """Write one flight's telemetry to MCAP.

    Parameters
    ----------
    output : path or binary stream
        Where to write; a path is opened (and closed by :meth:`close`).
    chunk_size : int
        Bytes per MCAP chunk before it is written out.
    flush_interval_s : float
        Wall-clock seconds between forced flushes (chunk closed, stream flushed).
    sinks : sequence of MessageSink
        Also receive every message written (:mod:`mission.telemetry.sinks`).
    """

    def __init__(
        self,
        output: str | Path | IO[bytes],
        *,
        chunk_size: int = 64 * 1024,
        flush_interval_s: float = 1.0,
        sinks: Sequence[MessageSink] = (),
    ) -> None:
        self._own = not hasattr(output, "write")
        try:
            self._stream: IO[bytes] = open(output, "wb") if self._own else output  # type: ignore[arg-type]
        except OSError as e:
            raise LogError(f"{output}: cannot write the flight log: {e}") from e
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=S.PROFILE, library="colony-inspect")
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._seq: dict[int, int] = defaultdict(int)
        self._flush_interval_s = flush_interval_s
        self._last_flush = time.monotonic()
        self._closed = False
        self._sinks: list[MessageSink] = list(sinks)
        self.message_count = 0

    # -- plumbing ---------------------------------------------------------------
    def _channel(self, topic: str, schema_name: str) -> int:
        cid = self._channel_ids.get(topic)
        if cid is None:
            sid = self._schema_ids.get(schema_name)
            if sid is None:
                sid = self._writer.register_schema(
                    name=schema_name, encoding=S.SCHEMA_ENCODING, data=S.schema_bytes(schema_name)
                )
                self._schema_ids[schema_name] = sid
            cid = self._writer.register_channel(
                topic=topic, message_encoding=S.MESSAGE_ENCODING, schema_id=sid
            )
            self._channel_ids[topic] = cid
        return cid

    def write(self, topic: str, schema_name: str, t_ns: int, message: dict[str, Any]) -> None:
        """Write one message (its ``timestamp`` is set from ``t_ns``)."""
        self.write_message(topic, schema_name, t_ns, {"timestamp": stamp(t_ns), **message})

    def write_message(self, topic: str, schema_name: str, t_ns: int, message: dict[str, Any]) -> None:
        """Write one message as it is (a ``foxglove.SceneUpdate`` has no top-level timestamp)."""
        if self._closed:
            raise LogError("the flight log is already closed")
        cid = self._channel(topic, schema_name)
        t = max(0, int(t_ns))
        try:
            data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
            self._writer.add_message(channel_id=cid, log_time=t, publish_time=t, data=data, sequence=self._seq[cid])
        except (OSError, ValueError) as e:
            raise LogError(f"cannot write to the flight log: {e}") from e
        self._seq[cid] += 1
        deliver(self._sinks, topic, schema_name, t, data)
        self.message_count += 1
        if time.monotonic() - self._last_flush >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and flush the stream: the log so far is readable."""
        if self._closed:
            return
        try:
            self._writer.flush()
        except OSError as e:
            raise LogError(f"cannot flush the flight log: {e}") from e
        self._last_flush = time.monotonic()

    def attach(self, name: str, data: bytes, *, media_type: str = "application/json", t_ns: int = 0) -> None:
        """Attach a file (a ``.plan``, ``missions.json``, the scenario)."""
        self._writer.add_attachment(
            create_time=int(t_ns), log_time=int(t_ns), name=name, media_type=media_type, data=data
        )

    def attach_file(self, path: Path, *, media_type: str | None = None, t_ns: int = 0) -> None:
        """Attach the file at ``path`` under its base name."""
        path = Path(path)
        if media_type is None:
            media_type = {
                ".plan": "application/json",
                ".json": "application/json",
                ".yaml": "application/yaml",
                ".yml": "application/yaml",
                ".waypoints": "text/plain",
                ".ply": "application/octet-stream",
            }.get(path.suffix.lower(), "application/octet-stream")
        try:
            data = path.read_bytes()
        except OSError as e:
            raise LogError(f"{path}: cannot attach to the flight log: {e}") from e
        self.attach(path.name, data, media_type=media_type, t_ns=t_ns)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """Add an MCAP metadata record (string -> string)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def close(self) -> None:
        """Finish the file (summary, footer) and close it if this writer opened it."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            if self._own:
                self._stream.close()

    def __enter__(self) -> "FlightLogWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- typed helpers ----------------------------------------------------------
    def _drone(self, drone_id: int, stream: str, t_ns: int, message: dict[str, Any]) -> None:
        """Write one message of a drone's stream (a :data:`DRONE_STREAMS` name)."""
        self.write(drone_topic(drone_id, stream), DRONE_STREAMS[stream], t_ns, message)

    def location(self, drone_id: int, t_ns: int, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        r, g, b = _COLOURS[(drone_id - 1) % len(_COLOURS)]
        self._drone(drone_id, "location", t_ns, {
            "frame_id": f"uav{drone_id}",
            "latitude": float(lat_deg),
            "longitude": float(lon_deg),
            "altitude": float(alt_amsl_m),
            "position_covariance": [0.0] * 9,
            "position_covariance_type": 0,
            "color": {"r": r, "g": g, "b": b, "a": 1.0},
        })

    def pose(
        self,
        drone_id: int,
        t_ns: int,
        enu_m: tuple[float, float, float],
        quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        """``enu_m``: position east/north/up in metres around the plan's origin;
        ``quat_wxyz``: attitude, body FLU -> ENU (:func:`mission.telemetry.attitude.enu_from_ned`
        of the autopilot's FRD -> NED attitude)."""
        w, x, y, z = (float(v) if math.isfinite(v) else 0.0 for v in quat_wxyz)
        if w == x == y == z == 0.0:
            w = 1.0
        self._drone(drone_id, "pose", t_ns, {
            "frame_id": ENU_FRAME,
            "pose": {
                "position": {"x": float(enu_m[0]), "y": float(enu_m[1]), "z": float(enu_m[2])},
                "orientation": {"x": x, "y": y, "z": z, "w": w},
            },
        })

    def battery(self, drone_id: int, t_ns: int, voltage_v: float | None, remaining_percent: float | None) -> None:
        pct = _num(remaining_percent)
        if pct is not None:
            pct = min(100.0, max(0.0, pct))
        self._drone(drone_id, "battery", t_ns,
                    {"drone_id": drone_id, "voltage_v": _num(voltage_v), "remaining_percent": pct})

    def flight_mode(self, drone_id: int, t_ns: int, mode: str) -> None:
        self._drone(drone_id, "flight_mode", t_ns, {"drone_id": drone_id, "mode": str(mode)})

    def armed(self, drone_id: int, t_ns: int, armed: bool, in_air: bool | None) -> None:
        self._drone(drone_id, "armed", t_ns,
                    {"drone_id": drone_id, "armed": bool(armed), "in_air": None if in_air is None else bool(in_air)})

    def mission_progress(self, drone_id: int, t_ns: int, sortie: int, current: int, total: int) -> None:
        self._drone(drone_id, "mission", t_ns,
                    {"drone_id": drone_id, "sortie": int(sortie), "current": int(current), "total": max(0, int(total))})

    def gimbal(self, drone_id: int, t_ns: int, pitch_deg: float, yaw_deg: float, roll_deg: float | None = None) -> None:
        self._drone(drone_id, "gimbal", t_ns, {
            "drone_id": drone_id,
            "roll_deg": _num(roll_deg),
            "pitch_deg": _num(pitch_deg) or 0.0,
            "yaw_deg": _num(yaw_deg) or 0.0,
        })

    def attitude(self, drone_id: int, t_ns: int, *, roll_deg: float, pitch_deg: float, heading_deg: float,
                 source: str, vehicle_time_s: float | None = None) -> None:
        """One attitude sample (``colony.Attitude``); ``source``: quaternion, euler or heading."""
        vals = [_num(roll_deg), _num(pitch_deg), _num(heading_deg)]
        if any(v is None for v in vals):
            raise LogError(f"uav{drone_id}: an attitude sample needs finite angles, got {vals}")
        self._drone(drone_id, "attitude", t_ns, {
            "drone_id": drone_id,
            "roll_deg": vals[0],
            "pitch_deg": vals[1],
            "heading_deg": compass_deg(vals[2]),
            "source": str(source),
            "vehicle_time_s": _num(vehicle_time_s),
        })

    def photo(
        self,
        drone_id: int,
        t_ns: int,
        *,
        index: int,
        lat_deg: float,
        lon_deg: float,
        alt_amsl_m: float,
        relative_alt_m: float | None = None,
        gimbal_pitch_deg: float | None = None,
        gimbal_yaw_deg: float | None = None,
        success: bool = True,
        camera_q_ned: tuple[float, float, float, float] | None = None,
        camera_heading_deg: float | None = None,
        camera_pitch_deg: float | None = None,
        camera_roll_deg: float | None = None,
        vehicle_time_s: float | None = None,
    ) -> None:
        """One photo (``colony.Photo``): ``camera_q_ned`` is CAMERA_IMAGE_CAPTURED.q
        (camera FRD -> NED, w x y z), the angles derive from it (see the schema)."""
        q = None
        if camera_q_ned is not None:
            q = [_num(c) for c in camera_q_ned]
            if len(q) != 4 or any(c is None for c in q):
                q = None
        heading = _num(camera_heading_deg)
        self._drone(drone_id, "photo", t_ns, {
            "drone_id": drone_id,
            "index": int(index),
            "latitude": float(lat_deg),
            "longitude": float(lon_deg),
            "altitude": float(alt_amsl_m),
            "relative_altitude_m": _num(relative_alt_m),
            "gimbal_pitch_deg": _num(gimbal_pitch_deg),
            "gimbal_yaw_deg": _num(gimbal_yaw_deg),
            "success": bool(success),
            "camera_q_ned": q,
            "camera_heading_deg": None if heading is None else compass_deg(heading),
            "camera_pitch_deg": _num(camera_pitch_deg),
            "camera_roll_deg": _num(camera_roll_deg),
            "vehicle_time_s": _num(vehicle_time_s),
        })

    def event(self, t_ns: int, level: str, message: str, *, name: str = "fleet") -> None:
        """A fleet event (``level``: DEBUG, INFO, WARNING, ERROR, FATAL)."""
        self.write(
            EVENTS_TOPIC,
            S.LOG_NAME,
            t_ns,
            {"level": S.LOG_LEVELS.get(level.upper(), 0), "message": message, "name": name, "file": "", "line": 0},
        )
