"""``plan.mcap``: the plan's 3D scene as an MCAP file that Foxglove opens
(:func:`write_plan_log`), and read back for a flight's log and live view
(:func:`read_plan_scene`).

The messages are :func:`mission.formats.scene.plan_scene`'s (topics ``/tf``, ``/scene``,
``/plan/uavN/path``), written with the flight log's writer (:mod:`mission.telemetry.writer`:
the same schemas, JSON encoding, zstd chunks), so ``plan.mcap`` reads back with
:func:`mission.telemetry.reader.read_flight_log` and validates with
:func:`mission.telemetry.reader.validate_flight_log`. A ``plan`` metadata record names
the scenario and the counts drawn.

``plan-mission`` writes it into its staging folder (:mod:`mission.formats.outputs`), so
it appears in OUT whole or not at all. ``fly-mission`` reads it from OUT and writes the
same messages, re-stamped to the flight's start, into the flight log and the live view.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mission.errors import LogError
from mission.formats.scene import SCENE_TOPIC, SceneMessage, is_plan_topic
from mission.telemetry.reader import read_flight_log
from mission.telemetry.writer import FlightLogWriter

PLAN_LOG_NAME = "plan.mcap"
#: plan.mcap is written at once: larger chunks compress the model better.
CHUNK_BYTES = 1 << 20


def write_scene(writer: FlightLogWriter, messages: Sequence[SceneMessage]) -> None:
    """Write the scene's messages into an open log (as they are: their times included)."""
    for m in messages:
        writer.write_message(m.topic, m.schema_name, m.t_ns, m.message)


def write_plan_log(path: Path, messages: Sequence[SceneMessage], *, metadata: dict[str, str] | None = None) -> None:
    """Write ``plan.mcap`` at ``path`` (a :class:`mission.errors.LogError` if it cannot)."""
    with FlightLogWriter(path, chunk_size=CHUNK_BYTES, flush_interval_s=3600.0) as w:
        write_scene(w, messages)
        if metadata:
            w.metadata("plan", metadata)


def read_plan_scene(path: Path) -> list[SceneMessage]:
    """The scene's messages of a ``plan.mcap``, in the order written, topic by topic.

    Raises :class:`mission.errors.LogError` naming the file when it cannot be read, is
    cut short, or has no ``/scene``.
    """
    log = read_flight_log(path)
    if log.truncated:
        raise LogError(f"{path}: cut short ({log.truncation_reason}); plan again to rewrite it")
    out = [SceneMessage(topic, m.schema_name, m.log_time_ns, m.data)
           for topic, msgs in log.messages.items() if is_plan_topic(topic) for m in msgs]
    if not any(m.topic == SCENE_TOPIC for m in out):
        raise LogError(f"{path}: no /scene channel (not a plan.mcap of plan-mission)")
    return out


__all__ = ["PLAN_LOG_NAME", "read_plan_scene", "write_plan_log", "write_scene"]
