"""The live view in Foxglove: :class:`FoxgloveLive`, a Foxglove WebSocket server that
carries every channel of the flight log while the fleet flies (``fly-mission --foxglove``).

It is a :class:`mission.telemetry.sinks.MessageSink` of the flight log's writer: the
writer hands it each message it writes to the MCAP file, already JSON-encoded, with its
topic, schema and log time (the flight clock's, so the simulator's time warp shows as in
the log). The server is the ``foxglove-sdk``'s (its own :class:`foxglove.Context`, so
nothing else of the process is published): a channel per topic with the log's JSON schema
(:data:`mission.telemetry.schemas.ALL`), advertised when it is first written or when
:meth:`FoxgloveLive.advertise` is called (``fly-mission`` advertises every drone's streams
and the scene before it connects to the vehicles, so a client sees them all at once).

The WebSocket protocol has no "latched" messages: a client that subscribes after the
scene was sent would never see it. The live view keeps the plan's messages (``/scene``,
``/tf``, ``/plan/...``: :func:`mission.formats.scene.is_plan_topic`) and logs them again
when a client subscribes to one of them; other subscribers of that channel get them twice,
which changes nothing (scene entities replace their namesakes; the Map panel draws a
planned point twice).

Protocol: the SDK 0.30 negotiates the WebSocket subprotocol ``foxglove.sdk.v1``, which
is the Foxglove WebSocket protocol v1 (``foxglove/ws-protocol``) under its new name; the
Foxglove app opens it as "Foxglove WebSocket" (``ws://localhost:8765``). Clients that
offer only the old name ``foxglove.websocket.v1`` (older Foxglove Studio, Lichtblick
before the rename) are refused by the SDK with HTTP 400.

The server binds to loopback (127.0.0.1) unless told another host: flight telemetry is
not published to the network by accident.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

from mission.errors import FlightError
from mission.formats.scene import is_plan_topic
from mission.telemetry import schemas as S

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"


class LiveViewError(FlightError):
    """The live view's server cannot start (port taken, bad host)."""


@dataclass(frozen=True)
class LiveViewParams:
    """Where the live view listens.

    host : interface to bind (``127.0.0.1``: this machine only; ``0.0.0.0``: every one).
    port : TCP port in [0, 65535] (0: any free port; :attr:`FoxgloveLive.port` tells which).
    name : the server's name shown in Foxglove.
    """

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    name: str = "colony fly-mission"

    def __post_init__(self) -> None:
        if not isinstance(self.port, int) or not 0 <= self.port <= 65535:
            raise LiveViewError(f"--foxglove: port must be in [0, 65535], got {self.port}")
        if not self.host or any(c.isspace() for c in self.host):
            raise LiveViewError(f"--foxglove-host: must be a host name or address, got {self.host!r}")


class FoxgloveLive:
    """A running Foxglove WebSocket server fed with the flight log's messages.

    Start it with :meth:`start`; stop it with :meth:`close` (or use it as a context manager).
    """

    def __init__(self, server: Any, context: Any, host: str = DEFAULT_HOST) -> None:
        self._server = server
        self._host = host
        self._context = context
        self._channels: dict[str, Any] = {}
        self._plan: dict[str, list[tuple[int, bytes]]] = {}
        self._lock = threading.Lock()
        self.messages_sent = 0

    @classmethod
    def start(cls, params: LiveViewParams = LiveViewParams()) -> FoxgloveLive:
        """Start the server (a :class:`LiveViewError` naming host and port if it cannot)."""
        import foxglove
        from foxglove.websocket import ServerListener

        live: FoxgloveLive | None = None

        class _Listener(ServerListener):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                if live is not None:
                    live._resend_plan(channel.topic)

        ctx = foxglove.Context()
        try:
            server = foxglove.start_server(name=params.name, host=params.host, port=params.port, context=ctx,
                                           server_listener=_Listener())
        except (RuntimeError, OSError, ValueError, TypeError) as e:
            raise LiveViewError(f"--foxglove: cannot listen on {params.host}:{params.port}: {e}") from e
        live = cls(server, ctx, params.host)
        log.info("Foxglove live view on %s", live.url)
        return live

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://HOST:PORT`` to open in Foxglove (``localhost`` for the loopback and for
        every interface)."""
        host = "localhost" if self._host in ("127.0.0.1", "0.0.0.0", "::", "::1", "localhost") else self._host
        return f"ws://{host}:{self.port}"

    def _channel(self, topic: str, schema_name: str) -> Any:
        import foxglove

        with self._lock:
            ch = self._channels.get(topic)
            if ch is None:
                schema = foxglove.Schema(name=schema_name, encoding=S.SCHEMA_ENCODING, data=S.schema_bytes(schema_name))
                ch = foxglove.Channel(topic, schema=schema, message_encoding=S.MESSAGE_ENCODING, context=self._context)
                self._channels[topic] = ch
            return ch

    def advertise(self, topic: str, schema_name: str) -> None:
        """Advertise a channel before its first message (``schema_name``: a key of
        :data:`mission.telemetry.schemas.ALL`)."""
        self._channel(topic, schema_name)

    def add_message(self, topic: str, schema_name: str, log_time_ns: int, data: bytes) -> None:
        """The sink interface: publish one message of the flight log."""
        ch = self._channel(topic, schema_name)
        if is_plan_topic(topic):
            with self._lock:
                self._plan.setdefault(topic, []).append((int(log_time_ns), bytes(data)))
        ch.log(data, log_time=int(log_time_ns))
        self.messages_sent += 1

    def _resend_plan(self, topic: str) -> None:
        """Log the plan's messages of ``topic`` again (a client just subscribed to it)."""
        with self._lock:
            msgs = list(self._plan.get(topic, ()))
            ch = self._channels.get(topic)
        if ch is None:
            return
        for t, data in msgs:
            ch.log(data, log_time=t)

    def close(self) -> None:
        """Stop the server (clients are disconnected)."""
        try:
            self._server.stop()
        except Exception as e:  # noqa: BLE001 -- stopping must not hide the flight's outcome
            log.warning("Foxglove live view: stopping the server failed: %s", e)

    def __enter__(self) -> FoxgloveLive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "FoxgloveLive", "LiveViewError", "LiveViewParams"]
