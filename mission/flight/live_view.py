"""The terminal's live view of a fleet flight: one line per drone (:func:`live_lines`)
drawn by :class:`LiveView`, with the latest warnings under them."""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Sequence

from mission.flight.drone_run import DroneRun


def live_line(run: DroneRun) -> str:
    """One drone: sortie, waypoint, distance to go, battery, mode, armed, air, status."""
    st = run.vehicle.state
    n = len(run.sortie.waypoints) if run.sortie else 0
    togo = run.distance_to_go_m()
    batt = f"{st.battery_percent:3.0f}%" if math.isfinite(st.battery_percent) else "  ?%"
    sortie = f"s{run.sortie.index}" if run.sortie else "--"
    return (
        f"{run.name:5s} {sortie:3s} wp {run.waypoint_index():3d}/{n:<3d} "
        f"to go {togo:7.1f} m  batt {batt}  {st.flight_mode:16s} "
        f"{'armed' if st.armed else 'disarmed':8s} {'air' if st.in_air else 'ground':6s} {run.status}"
    )


def live_lines(runs: Sequence[DroneRun]) -> list[str]:
    """The live view's lines, one per drone in drone order."""
    return [live_line(r) for r in runs]


class LiveView:
    """One line per drone, redrawn in place on a terminal, printed every few seconds
    otherwise. Writes to ``stream`` (stderr by default, so stdout keeps the summary)."""

    def __init__(self, stream: Any = None, *, interval_s: float = 0.5) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval_s = interval_s if self.tty else max(interval_s, 5.0)
        self._last = 0.0
        self._lines = 0
        self.notices: list[str] = []

    def tell(self, message: str) -> None:
        """A warning for the user: kept under the drone lines on a terminal (the last
        three), printed at once otherwise."""
        self.notices = (self.notices + [message])[-3:]
        if not self.tty:
            try:
                self.stream.write(f"! {message}\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
        else:
            self._last = 0.0  # redraw at the next refresh

    def render(self, lines: Sequence[str], *, force: bool = False) -> None:
        """Draw ``lines`` (at most every ``interval_s`` unless ``force``)."""
        now = time.monotonic()
        if not force and now - self._last < self.interval_s:
            return
        self._last = now
        text = list(lines) + ([f"! {n}" for n in self.notices] if self.tty else [])
        try:
            if self.tty and self._lines:
                self.stream.write(f"\x1b[{self._lines}F\x1b[J")
            self.stream.write("\n".join(text) + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            return
        self._lines = len(text) if self.tty else 0
