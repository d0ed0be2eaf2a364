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

A drone on a leg its horizontal speed controls, whose kinematics are known
(:class:`Eta`: the distance left to its waypoint, its speed along the leg now), is, in
the last ``arrival_window_s`` of flight before the clock reaches the waypoint, told the
speed that brings it there when the clock does (*arrival control*; before that it
follows the proportional law below, which keeps it where the plan has it at that
time: the plan's separation is checked on those positions): the clock
reaches the waypoint's planned arrival ``a_w`` in ``T* = (a_w - tau) / rho`` seconds of
flight at its current rate, and the ratio is the one whose speed ``v`` flies the rest of
the leg in ``T*`` (:func:`remaining_time_s`: speed up or slow down to ``v`` at the
vehicle's acceleration, cruise, brake to the point)::

    r_i = clip(v(T*) / v_plan, ratio_min, ratio_max)

This is dead-beat where a proportional law on the lag is not: how far a drone is
behind in *planned* seconds says little about when it arrives once the drones fly at
other speeds than the plan's (the braking at the end of a leg takes the same seconds at
any speed, so at half the speed a drone 3 m short of the point is a second behind one
1.4 m short, though the plan's profile puts them 0.2 s apart), and the skew that
matters is in seconds of flight. The clock's progress of such a drone is
``a_w - rho ETA_i``, its ETA at the speed it flies (:mod:`mission.flight.formation_keeper`).

Any other drone (a leg whose speed is not known yet) follows a proportional law on its
lag ``e_i = tau - p_i`` (positive: behind)::

    r_i = clip(rho + gain_1_s e_i, ratio_min, ratio_max)

Either ratio is applied on top of the plan's speed for the current leg (the mission's
own DO_CHANGE_SPEED items set that speed at every waypoint, so the ratio is re-sent
after each one).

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


#: Smallest clock rate taken to turn planned seconds into seconds of flight.
MIN_RATE = 0.1

#: A line speed this close to the climb-rate cap is asked with the largest ratio.
CAP_SHARE = 0.9

#: Largest clock rate taken into the feed-forward (a clock that jumps to a committed
#: drone would otherwise ask every drone for its top speed at once).
MAX_RATE = 1.5


@dataclass(frozen=True)
class ClockParams:
    """Gains and limits of the fleet clock (module docstring).

    lead_s : how far the clock may run ahead of the slowest drone (s).
    gain_1_s : ratio per second of lag.
    rate_tau_s : time constant of the clock-rate estimate (flight s).
    arrival_window_s : the arrival control takes over this many seconds of flight
        before the clock reaches the waypoint's arrival (module docstring); before that,
        the proportional law keeps the drone on the plan's positions in time.
    map_rate_tau_s : time constant of the slower rate estimate :attr:`FleetClock.map_rate`
        with which the drones' kinematics become progress (flight s; slower, so that the
        progress does not chase the rate it sets).
    ratio_min, ratio_max : limits of the ratio over the plan's leg speed (the vehicle's
        own speed limits are the sender's, :mod:`mission.flight.formation_keeper`).
    deadband : smallest change of ratio worth a command.
    min_interval_s : flight seconds between two commands to one drone.
    """

    lead_s: float = 0.3
    gain_1_s: float = 0.5
    rate_tau_s: float = 1.0
    map_rate_tau_s: float = 4.0
    arrival_window_s: float = 4.0
    ratio_min: float = 0.05
    ratio_max: float = 2.0
    deadband: float = 0.04
    min_interval_s: float = 1.0

    def __post_init__(self) -> None:
        check_number("lead_s", self.lead_s, lo=0, hi=60)
        check_number("gain_1_s", self.gain_1_s, lo=0, hi=10)
        check_number("rate_tau_s", self.rate_tau_s, lo=0, hi=600)
        check_number("map_rate_tau_s", self.map_rate_tau_s, lo=0, hi=600)
        check_number("arrival_window_s", self.arrival_window_s, lo=0, hi=3600)
        check_number("ratio_min", self.ratio_min, lo=0, hi=1, lo_open=True)
        check_number("ratio_max", self.ratio_max, lo=1, hi=10)
        check_number("deadband", self.deadband, lo=0, hi=1)
        check_number("min_interval_s", self.min_interval_s, lo=0, hi=600)


def remaining_time_s(dist_m: float, speed_m_s: float, cruise_m_s: float, accel_m_s2: float) -> float:
    """Seconds to fly ``dist_m`` to a stop, starting at ``speed_m_s`` along the line,
    changing to ``cruise_m_s`` and braking to rest at ``accel_m_s2`` (a trapezoid, or a
    triangle when the distance is too short to reach the cruise; closer than the
    braking distance of the present speed, the time of a uniform braking onto the
    point)."""
    d = max(0.0, float(dist_m))
    u = max(0.0, float(speed_m_s))
    v = max(1e-3, float(cruise_m_s))
    a = max(1e-3, float(accel_m_s2))
    if d <= 1e-9:
        return 0.0
    if d <= u * u / (2 * a):
        return 2 * d / u
    if u <= v:
        d_acc, d_dec = (v * v - u * u) / (2 * a), v * v / (2 * a)
        if d_acc + d_dec <= d:
            return (v - u) / a + (d - d_acc - d_dec) / v + v / a
        vp = math.sqrt((2 * a * d + u * u) / 2)
        return (vp - u) / a + vp / a
    d_slow, d_dec = (u * u - v * v) / (2 * a), v * v / (2 * a)
    if d_slow + d_dec <= d:
        return (u - v) / a + (d - d_slow - d_dec) / v + v / a
    return (d - u * u / (2 * a)) / u + u / a


def cruise_for_time(dist_m: float, speed_m_s: float, time_s: float, accel_m_s2: float, *,
                    hi_m_s: float) -> float:
    """The cruise speed (at most ``hi_m_s``) with which :func:`remaining_time_s` takes
    ``time_s``: bisection, the time falls as the cruise rises; ``hi_m_s`` when even that
    is too slow."""
    lo, hi = 1e-3, max(1e-3, float(hi_m_s))
    if remaining_time_s(dist_m, speed_m_s, hi, accel_m_s2) >= time_s:
        return hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if remaining_time_s(dist_m, speed_m_s, mid, accel_m_s2) > time_s:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Eta:
    """A drone on a leg its horizontal speed controls, as kinematics along the leg's
    line: the distance to its waypoint, its speed along the line now, the line's share
    that is horizontal, the plan's horizontal speed on the leg (ratio 1), the line speed
    the climb or descent rate allows (inf on a level leg), the waypoint's planned arrival
    (planned s) and the acceleration. A ratio scales the horizontal speed; the line
    speed is the horizontal one over the share, at most the climb-rate cap."""

    remaining_m: float
    speed_m_s: float
    horiz_share: float
    plan_horiz_m_s: float
    line_cap_m_s: float
    arrive_s: float
    accel_m_s2: float

    def line_speed_m_s(self, ratio: float) -> float:
        """The line speed at ``ratio`` times the plan's horizontal speed."""
        return min(ratio * self.plan_horiz_m_s / max(self.horiz_share, 1e-9), self.line_cap_m_s)


@dataclass(frozen=True)
class DroneInput:
    """One drone at one update: its progress (planned s), whether it is moving on a leg
    its speed controls, the leg it is on (waypoint index it flies to), whether it
    cannot wait for the clock, and its kinematics on the leg when known (module
    docstring)."""

    progress_s: float
    moving: bool
    leg: int
    committed: bool = False
    eta: Eta | None = None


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
    map_rate: float = 1.0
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
                k2 = 1.0 if p.map_rate_tau_s <= 0 else min(1.0, dt / p.map_rate_tau_s)
                self.map_rate += (self.rate - self.map_rate) * k2
            self.tau_s = tau
        due: dict[str, float] = {}
        for name, d in drones.items():
            st = self._drones.setdefault(name, _DroneState())
            r = min(p.ratio_max, max(p.ratio_min, self._ratio(d)))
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

    def _ratio(self, d: DroneInput) -> float:
        """The ratio the law asks of one drone, before the limits (module docstring)."""
        e = d.eta
        proportional = self.rate + self.params.gain_1_s * (self.tau_s - d.progress_s)
        if e is None or not d.moving or e.plan_horiz_m_s <= 0 or e.horiz_share <= 0:
            return proportional
        t_star = (e.arrive_s - self.tau_s) / max(self.rate, MIN_RATE)
        if t_star > self.params.arrival_window_s:
            # along the leg: keep to the plan's positions in time (the plan's separation
            # is checked on them)
            return proportional
        if t_star <= 0:
            return self.params.ratio_max
        hi = e.line_speed_m_s(self.params.ratio_max)
        v = cruise_for_time(e.remaining_m, e.speed_m_s, t_star, e.accel_m_s2, hi_m_s=hi)
        if v >= CAP_SHARE * e.line_cap_m_s:
            # as fast as the climb or descent rate allows: the horizontal speed must not
            # be what limits it (where the cap binds, the ratio that just reaches it is
            # a cliff no estimate of the leg's shape can stand on)
            return self.params.ratio_max
        # the horizontal speed of that line speed (below the climb-rate cap it is its share)
        return v * e.horiz_share / e.plan_horiz_m_s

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


__all__ = ["ClockParams", "DroneInput", "Eta", "FleetClock", "cruise_for_time", "remaining_time_s"]
