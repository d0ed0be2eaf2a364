"""The fleet clock: one planned time for the whole formation, and the speed each drone
is told to fly to keep it (:class:`FleetClock`, a pure control law: no I/O, no clock of
its own; :mod:`mission.flight.formation_keeper` feeds it and sends its commands).

Inputs, every update, per drone: its *progress* ``p_i``, the planned time (seconds
after the mission start, :mod:`mission.paths.timeline`) at which the plan has the drone
where it is now (its position projected onto its own leg, or the time spent in a hold),
and whether it is *moving* on a leg its horizontal speed controls (not holding at a
waypoint, not on a vertical leg, not landing).

The clock ``tau`` advances with the flight time but never more than ``lead_s`` ahead of
the slowest drone (it slows to the slowest instead of letting the others run ahead),
never backwards, and never behind a drone that cannot wait (*committed*: on a leg no
speed command changes, a climb; or standing in its hold where it may not be held, so
it leaves when its hold runs out): the others must catch up with that one::

    tau <- max(tau, min(tau + dt, min_i p_i + lead_s), max_committed p_c)

Each drone's lag ``e_i = tau - p_i`` (positive: behind) sets a speed *ratio*, applied on
top of the plan's speed for the current leg (the mission's own DO_CHANGE_SPEED items
set that speed at every waypoint, so the ratio is re-sent after each one)::

    r_i = clip(rho + gain_1_s e_i, ratio_min, ratio_max)

``rho`` is the clock's own rate (planned seconds per flight second, smoothed over
``rate_tau_s``): 1 while no drone holds the clock back, less while the slowest one
does, so every drone follows a slowed clock without a standing lag (a feed-forward,
where an integral term would wind up: the clock, held at the slowest drone, keeps the
others' lags at or below zero). A drone behind speeds up, one ahead slows down, within
the limits; the slowest drone, ``lead_s`` behind the clock, is always asked a little
more than the clock's rate, so a clock held back by a drone that can catch up does
catch up. Saturation leaves no memory (there is no integrator to wind up): the ratio
comes back with the lag. A deadband keeps the commands rare: a ratio is sent only when
it differs from the last one sent on this leg by more than ``deadband`` (on a new leg:
from 1, the plan's speed), and at most one command per ``min_interval_s`` of flight
time per drone (one in flight at a time is the sender's rule,
:mod:`mission.flight.formation_keeper`).

The gains are chosen for rest-to-rest legs of ~10 s flown at 5 m/s with 2.5 m/s^2
(the 3DR Solo's defaults): ratio 1.2 for a second of lag gains ~1.2 s over such a leg,
so one leg removes most of a one-second lag; the loop samples every 20 ms of wall time
(0.6 s of flight at a 30x time warp), well inside that.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from mission.config.validation import check_number


#: Largest clock rate taken into the feed-forward (a clock that jumps to a committed
#: drone would otherwise ask every drone for its top speed at once).
MAX_RATE = 1.5


@dataclass(frozen=True)
class ClockParams:
    """Gains and limits of the fleet clock (module docstring).

    lead_s : how far the clock may run ahead of the slowest drone (s).
    gain_1_s : ratio per second of lag.
    rate_tau_s : time constant of the clock-rate estimate (flight s).
    ratio_min, ratio_max : limits of the ratio over the plan's leg speed (the vehicle's
        own speed limits are the sender's, :mod:`mission.flight.formation_keeper`).
    deadband : smallest change of ratio worth a command.
    min_interval_s : flight seconds between two commands to one drone.
    """

    lead_s: float = 0.3
    gain_1_s: float = 0.5
    rate_tau_s: float = 1.0
    ratio_min: float = 0.2
    ratio_max: float = 2.0
    deadband: float = 0.04
    min_interval_s: float = 1.0

    def __post_init__(self) -> None:
        check_number("lead_s", self.lead_s, lo=0, hi=60)
        check_number("gain_1_s", self.gain_1_s, lo=0, hi=10)
        check_number("rate_tau_s", self.rate_tau_s, lo=0, hi=600)
        check_number("ratio_min", self.ratio_min, lo=0, hi=1, lo_open=True)
        check_number("ratio_max", self.ratio_max, lo=1, hi=10)
        check_number("deadband", self.deadband, lo=0, hi=1)
        check_number("min_interval_s", self.min_interval_s, lo=0, hi=600)


@dataclass(frozen=True)
class DroneInput:
    """One drone at one update: its progress (planned s), whether it is moving on a leg
    its speed controls, the leg it is on (waypoint index it flies to), and whether it
    cannot wait for the clock (module docstring)."""

    progress_s: float
    moving: bool
    leg: int
    committed: bool = False


@dataclass
class _DroneState:
    sent_ratio: float = 1.0
    sent_leg: int = -1
    sent_at_s: float = -math.inf
    ratio: float = 1.0


@dataclass
class FleetClock:
    """The fleet clock of one sortie (module docstring). Times are flight seconds.

    ``tau_s`` is the clock, ``rate`` its smoothed rate; :meth:`update` advances it and returns the ratio commands
    due now; :meth:`sent` records that one went out.
    """

    params: ClockParams = field(default_factory=ClockParams)
    tau_s: float = 0.0
    rate: float = 1.0
    _last_s: float | None = None
    _drones: dict[str, _DroneState] = field(default_factory=dict)

    def lag_s(self, progress_s: float) -> float:
        """How far behind the clock a drone at ``progress_s`` is (negative: ahead)."""
        return self.tau_s - progress_s

    def ratio(self, name: str) -> float:
        """The ratio the law asks of drone ``name`` now (1 before its first update)."""
        st = self._drones.get(name)
        return 1.0 if st is None else st.ratio

    def sent_ratio(self, name: str) -> float:
        """The ratio drone ``name`` flies now: the last one it accepted on this leg (1:
        the plan's speed)."""
        st = self._drones.get(name)
        return 1.0 if st is None else st.sent_ratio

    def update(self, now_s: float, drones: Mapping[str, DroneInput]) -> dict[str, float]:
        """Advance to ``now_s`` with the drones that take part (others are left out of
        the slowest, e.g. landing or paused ones); return ``{name: ratio}`` of the
        commands due (deadband, interval and new-leg rules of the module docstring)."""
        p = self.params
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        if drones:
            slowest = min(d.progress_s for d in drones.values())
            tau = max(self.tau_s, min(self.tau_s + dt, slowest + p.lead_s))
            committed = [d.progress_s for d in drones.values() if d.committed]
            if committed:
                tau = max(tau, max(committed))
            if dt > 0:
                k = 1.0 if p.rate_tau_s <= 0 else min(1.0, dt / p.rate_tau_s)
                inst = min((tau - self.tau_s) / dt, MAX_RATE)
                self.rate += (inst - self.rate) * k
            self.tau_s = tau
        due: dict[str, float] = {}
        for name, d in drones.items():
            st = self._drones.setdefault(name, _DroneState())
            r = min(p.ratio_max, max(p.ratio_min, self.rate + p.gain_1_s * (self.tau_s - d.progress_s)))
            st.ratio = r
            if not d.moving:
                continue
            if d.leg != st.sent_leg:
                # the mission's DO_CHANGE_SPEED set the plan's speed for this leg
                st.sent_leg, st.sent_ratio = d.leg, 1.0
                if abs(r - 1.0) > p.deadband:
                    due[name] = r
                continue
            if abs(r - st.sent_ratio) > p.deadband and now_s - st.sent_at_s >= p.min_interval_s:
                due[name] = r
        return due

    def sent(self, name: str, ratio: float, now_s: float) -> None:
        """Drone ``name`` was told ``ratio`` at ``now_s`` (the vehicle accepted it)."""
        st = self._drones.setdefault(name, _DroneState())
        st.sent_ratio = ratio
        st.sent_at_s = now_s

    def spread_s(self, drones: Mapping[str, DroneInput]) -> float:
        """Progress spread of the drones (most advanced less slowest), in planned s."""
        if len(drones) < 2:
            return 0.0
        ps = [d.progress_s for d in drones.values()]
        return max(ps) - min(ps)


__all__ = ["ClockParams", "DroneInput", "FleetClock"]
