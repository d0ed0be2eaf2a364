"""The simulator's own record of where the vehicle was and how it was turned.

:class:`TruthTrack` keeps one :class:`TruthSample` per telemetry tick (every
``tick_wall_s`` of wall time, 20 ms by default): the true position (no GPS noise) and
attitude at the simulated time the tick's telemetry reports. A telemetry message sent
in that tick (ATTITUDE, ATTITUDE_QUATERNION, GLOBAL_POSITION_INT) carries the same
``time_boot_ms``, so a ground station's log can be checked against the truth at
exactly the moment the vehicle reported it. Bounded: the oldest samples are dropped
beyond ``maxlen`` (about 2 h of wall time at 50 ticks per second).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

#: Samples kept by default (50 ticks per wall second for about 2 hours).
TRUTH_MAXLEN = 400_000


@dataclass(frozen=True)
class TruthSample:
    """The vehicle at simulated time ``time_s``: ENU position (metres around its
    power-up point), attitude in degrees (roll right-wing-down positive, pitch nose-up
    positive, ``heading_deg`` the compass heading of the nose in [0, 360))."""

    time_s: float
    e_m: float
    n_m: float
    u_m: float
    roll_deg: float
    pitch_deg: float
    heading_deg: float


class TruthTrack:
    """Thread-safe, bounded list of :class:`TruthSample` in time order."""

    def __init__(self, maxlen: int = TRUTH_MAXLEN) -> None:
        self._lock = threading.Lock()
        self._samples: deque[TruthSample] = deque(maxlen=int(maxlen))

    def record(self, sample: TruthSample) -> None:
        with self._lock:
            if self._samples and sample.time_s <= self._samples[-1].time_s:
                # a tick that did not advance simulated time: one sample per instant,
                # the state the latest tick's telemetry reported
                self._samples[-1] = sample
                return
            self._samples.append(sample)

    def samples(self) -> list[TruthSample]:
        with self._lock:
            return list(self._samples)

    def __len__(self) -> int:
        with self._lock:
            return len(self._samples)
