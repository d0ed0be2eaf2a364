"""UDP link of one vehicle, with seeded fault injection.

The vehicle sends from an ephemeral port on ``bind_host`` to the ground station at
``gcs_addr`` (``udpout``, like PX4's multi-vehicle SITL: vehicle i sends to
127.0.0.1:14540+i, MAVSDK listens with ``udpin://0.0.0.0:14540+i``). Whoever sends to
the vehicle becomes the new destination (the vehicle learns the GCS address from
incoming packets).

Faults, per direction ("up" = ground station to vehicle, "down" = vehicle to ground
station): independent packet loss drawn from the vehicle's seeded
``numpy.random.Generator``; a one-way latency applied to both directions; a dead link
(everything dropped both ways until a wall-clock deadline). Loss is per UDP datagram,
and the vehicle sends one MAVLink message per datagram, so it is per message.
"""

from __future__ import annotations

import heapq
import itertools
import socket
import threading

import numpy as np

from sim.errors import LinkError

MAX_DATAGRAM = 65535


class Link:
    def __init__(self, gcs_addr: tuple[str, int], *, bind_host: str = "127.0.0.1",
                 rng: np.random.Generator) -> None:
        self._gcs = gcs_addr
        self._rng = rng
        self._lock = threading.Lock()
        self.drop_up = 0.0
        self.drop_down = 0.0
        self.latency_s = 0.0
        self.dead_until = 0.0
        self.sent = self.received = self.dropped_up = self.dropped_down = 0
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._count = itertools.count()
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((bind_host, 0))
            self._sock.setblocking(False)
        except OSError as e:
            raise LinkError(f"{bind_host}:0", str(e)) from e

    @property
    def local_port(self) -> int:
        return self._sock.getsockname()[1]

    @property
    def gcs_addr(self) -> tuple[str, int]:
        return self._gcs

    def fileno(self) -> int:
        return self._sock.fileno()

    def set_drop(self, up: float | None = None, down: float | None = None) -> None:
        with self._lock:
            if up is not None:
                self.drop_up = float(up)
            if down is not None:
                self.drop_down = float(down)

    def set_latency(self, latency_s: float) -> None:
        with self._lock:
            self.latency_s = float(latency_s)

    def kill(self, until_wall_s: float) -> None:
        with self._lock:
            self.dead_until = until_wall_s

    def is_dead(self, now: float) -> bool:
        return now < self.dead_until

    def _lost(self, p: float) -> bool:
        return p > 0.0 and self._rng.random() < p

    def receive(self, now: float) -> list[bytes]:
        """Datagrams from the ground station that survived the faults and are due now."""
        out: list[bytes] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ICMP port unreachable from an earlier send, or closed
                break
            with self._lock:
                if self.is_dead(now) or self._lost(self.drop_up):
                    self.dropped_up += 1
                    continue
                self._gcs = addr
                self.received += 1
                if self.latency_s > 0:
                    heapq.heappush(self._queue,
                                   (now + self.latency_s, next(self._count), "up", data))
                    continue
            out.append(data)
        out.extend(self._due(now, "up"))
        return out

    def send(self, data: bytes, now: float) -> None:
        with self._lock:
            if self.is_dead(now) or self._lost(self.drop_down):
                self.dropped_down += 1
                return
            if self.latency_s > 0:
                heapq.heappush(self._queue, (now + self.latency_s, next(self._count), "down", data))
                return
        self._sendto(data)

    def flush(self, now: float) -> None:
        """Send the delayed downlink datagrams that are due."""
        for data in self._due(now, "down"):
            self._sendto(data)

    def _due(self, now: float, direction: str) -> list[bytes]:
        out, keep = [], []
        with self._lock:
            while self._queue and self._queue[0][0] <= now:
                item = heapq.heappop(self._queue)
                (out if item[2] == direction else keep).append(item)
            for item in keep:
                heapq.heappush(self._queue, item)
        return [item[3] for item in out]

    def _sendto(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self._gcs)
            self.sent += 1
        except OSError:
            pass  # nobody listening yet: UDP, like a radio

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass
