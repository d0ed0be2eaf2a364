"""The flight log's time base: :class:`FlightClock`.

The clock runs ``time_scale`` times the wall clock (``time_scale`` = the simulator's
speedup, 1 for real drones), so durations in the log are flight durations.
"""

from __future__ import annotations

import time


class FlightClock:
    """Nanoseconds since the Unix epoch, running ``time_scale`` times the wall clock
    from the moment the clock is made."""

    def __init__(self, time_scale: float = 1.0) -> None:
        self.time_scale = float(time_scale)
        self._t0_ns = time.time_ns()
        self._m0 = time.monotonic()

    def now_ns(self) -> int:
        return self._t0_ns + int((time.monotonic() - self._m0) * self.time_scale * 1e9)
