"""Where the flight log's messages go besides the MCAP file: :class:`MessageSink`.

The flight log writer (:class:`mission.telemetry.writer.FlightLogWriter`) is the one
place every message of a flight passes: it encodes each message once (JSON), writes it
to the MCAP file, then hands the same bytes to each sink it was given
(:func:`deliver`). A live view (``fly-mission --foxglove``:
:class:`mission.flight.foxglove_live.FoxgloveLive`) is such a sink, so the file and the
live view carry the same messages on the same topics with the same schemas and times.

A sink that raises is dropped with one warning: a live view that fails must never stop
the log or the flight. Sinks are closed by whoever made them, not by the writer.
"""

from __future__ import annotations

import logging
from typing import Protocol, runtime_checkable

log = logging.getLogger(__name__)


@runtime_checkable
class MessageSink(Protocol):
    """Receives every message the flight log writes, already encoded."""

    def add_message(self, topic: str, schema_name: str, log_time_ns: int, data: bytes) -> None:
        """One message: its topic, the name of its schema (a key of
        :data:`mission.telemetry.schemas.ALL`), log time in ns, JSON bytes."""


def deliver(sinks: list[MessageSink], topic: str, schema_name: str, log_time_ns: int, data: bytes) -> None:
    """Hand one message to every sink; a sink that raises is removed from ``sinks``."""
    for sink in list(sinks):
        try:
            sink.add_message(topic, schema_name, log_time_ns, data)
        except Exception as e:  # noqa: BLE001 -- any failure of a sink is the sink's, not the log's
            log.warning("%s stopped receiving the flight log's messages: %s: %s", type(sink).__name__,
                        type(e).__name__, e)
            sinks.remove(sink)


__all__ = ["MessageSink", "deliver"]
