"""Reading the flight log back: :func:`read_flight_log` (the mcap stream reader, a log
cut short by a crash included) and :func:`validate_flight_log` (every message against
its channel's JSON schema). Layout: :mod:`mission.telemetry.topics`."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from mission.errors import LogError
from mission.telemetry.topics import drone_of_topic, drone_topic


@dataclass
class LoggedMessage:
    """One decoded message: topic, schema name, log time and the JSON payload."""

    topic: str
    schema_name: str
    log_time_ns: int
    data: dict[str, Any]


@dataclass
class FlightLog:
    """A flight log as read back: messages by topic (in log-time order), schemas by
    name (decoded JSON), attachments by name, metadata, and whether the file ended early
    (a crash: no footer)."""

    messages: dict[str, list[LoggedMessage]] = field(default_factory=dict)
    schemas: dict[str, dict[str, Any]] = field(default_factory=dict)
    channel_schema: dict[str, str] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    truncated: bool = False
    truncation_reason: str = ""

    def drone_ids(self) -> list[int]:
        """The drones with a stream in the log, in id order."""
        ids = {drone_of_topic(topic) for topic in self.channel_schema}
        return sorted(i for i in ids if i is not None)

    def drone(self, drone_id: int, stream: str) -> list[LoggedMessage]:
        """One drone's messages of ``stream`` (``location``, ``battery``, ...)."""
        return self.messages.get(drone_topic(drone_id, stream), [])


def read_flight_log(source: str | Path | IO[bytes]) -> FlightLog:
    """Read an MCAP flight log with the mcap stream reader.

    A file cut short (the writer crashed before its footer) is read up to the last
    complete record; ``FlightLog.truncated`` tells it. A file that is not MCAP at all
    raises :class:`mission.errors.LogError`.
    """
    own = not hasattr(source, "read")
    try:
        stream = open(source, "rb") if own else source  # type: ignore[arg-type]
    except OSError as e:
        raise LogError(f"{source}: cannot read the flight log: {e}") from e
    log = FlightLog()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    seen_any = False
    try:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                seen_any = True
                if isinstance(record, Schema):
                    schemas[record.id] = record
                    try:
                        log.schemas[record.name] = json.loads(record.data)
                    except ValueError as e:
                        raise LogError(f"schema {record.name} is not JSON: {e}") from e
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    sch = schemas.get(record.schema_id)
                    log.channel_schema[record.topic] = sch.name if sch else ""
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is None:
                        raise LogError(f"message on unknown channel {record.channel_id}")
                    try:
                        data = json.loads(record.data)
                    except ValueError as e:
                        raise LogError(f"{ch.topic}: message is not JSON: {e}") from e
                    log.messages.setdefault(ch.topic, []).append(
                        LoggedMessage(ch.topic, log.channel_schema.get(ch.topic, ""), record.log_time, data)
                    )
                elif isinstance(record, Attachment):
                    log.attachments[record.name] = bytes(record.data)
                elif isinstance(record, Metadata):
                    log.metadata[record.name] = dict(record.metadata)
        except LogError:
            raise
        except (McapError, EOFError, ValueError, OSError, Exception) as e:  # noqa: BLE001
            # mcap raises a mix of McapError, struct.error and zstd errors on a cut file.
            if not seen_any:
                raise LogError(f"{source}: not a readable MCAP file ({type(e).__name__}: {e or 'no data'})") from e
            log.truncated = True
            log.truncation_reason = f"{type(e).__name__}: {e}"
    finally:
        if own:
            stream.close()
    for msgs in log.messages.values():
        msgs.sort(key=lambda m: m.log_time_ns)
    return log


def validate_flight_log(log: FlightLog) -> list[str]:
    """Check every schema is valid JSON Schema and every message valid against its
    channel's schema. Returns the problems found (empty when valid)."""
    import jsonschema

    problems: list[str] = []
    validators: dict[str, Any] = {}
    for name, schema in log.schemas.items():
        cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
        try:
            cls.check_schema(schema)
        except jsonschema.SchemaError as e:
            problems.append(f"schema {name}: {e.message}")
            continue
        validators[name] = cls(schema)
    for topic, msgs in log.messages.items():
        v = validators.get(log.channel_schema.get(topic, ""))
        if v is None:
            problems.append(f"{topic}: no valid schema")
            continue
        for m in msgs:
            for err in v.iter_errors(m.data):
                problems.append(f"{topic} @ {m.log_time_ns}: {err.message}")
                break
    return problems
