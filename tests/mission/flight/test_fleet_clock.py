"""The fleet clock's control law (mission.flight.fleet_clock), pure: no vehicles, no
time. A drone behind speeds up within the limits, one ahead slows down, the clock
follows the slowest drone and never a drone that cannot wait; saturation leaves no
memory; the deadband and the interval keep the commands rare; and the clock's view of a
drone's progress (mission.flight.formation_keeper.DroneProgress) on a planned leg."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mission.config.vehicle_profile import VehicleProfile
from mission.errors import FieldError
from mission.flight.fleet_clock import ClockParams, DroneInput, FleetClock
from mission.flight.formation_keeper import DroneProgress, LegPlan

P = ClockParams(lead_s=0.3, gain_1_s=0.5, rate_tau_s=1.0, ratio_min=0.2, ratio_max=2.0, deadband=0.04,
                min_interval_s=1.0)


def run(clock: FleetClock, t0: float, t1: float, progress, *, dt: float = 0.5, moving=True, committed=()):
    """Update every ``dt`` from t0 to t1 with ``progress(name, t) -> planned s``; the
    commands due at each step, in order."""
    out = []
    names = ("a", "b", "c")
    for t in np.arange(t0, t1 + 1e-9, dt):
        due = clock.update(float(t), {n: DroneInput(progress(n, t), moving, 1, n in committed) for n in names})
        for n, r in due.items():
            clock.sent(n, r, float(t))
        out.append(due)
    return out


def test_on_time_drones_fly_the_plan_and_get_no_command():
    c = FleetClock(P)
    due = run(c, 0.0, 20.0, lambda n, t: t)
    assert all(d == {} for d in due)
    assert c.tau_s == pytest.approx(20.0, abs=1e-9) and c.rate == pytest.approx(1.0)
    assert c.ratio("a") == pytest.approx(1.0)


def test_behind_speeds_up_ahead_slows_within_the_limits():
    c = FleetClock(P)
    run(c, 0.0, 5.0, lambda n, t: t)
    # a is 0.3 s behind the others (just inside the clock's lead), c 1 s ahead of them
    offsets = {"a": -0.3, "b": 0.0, "c": 1.0}
    run(c, 5.5, 8.0, lambda n, t: t + offsets[n])
    # the clock runs with b (it may not get more than lead_s ahead of a, the slowest)
    assert c.tau_s == pytest.approx(8.0, abs=1e-6)
    ra, rb, rc = c.ratio("a"), c.ratio("b"), c.ratio("c")
    assert ra > 1.0 > rc and ra > rb
    assert ra == pytest.approx(1.0 + 0.5 * 0.3, abs=1e-6) and rc == pytest.approx(1.0 - 0.5 * 1.0, abs=1e-6)
    # far ahead or far behind: at the limits
    offsets = {"a": -0.3, "b": 0.0, "c": 10.0}
    run(c, 8.5, 9.0, lambda n, t: t + offsets[n])
    assert c.ratio("c") == P.ratio_min


def test_the_clock_follows_the_slowest_drone_and_never_goes_back():
    c = FleetClock(P)
    run(c, 0.0, 5.0, lambda n, t: t)
    # a stops at 5 s of progress (stuck in a head wind): the clock stops lead_s after it
    run(c, 5.5, 15.0, lambda n, t: 5.0 if n == "a" else t)
    assert c.tau_s == pytest.approx(5.0 + P.lead_s, abs=1e-9)
    assert c.rate == pytest.approx(0.0, abs=1e-3)
    # the others, ahead of the clock, are slowed to the limit; a is asked the clock's
    # rate and its lag's share, here below the limit too
    assert c.ratio("b") == P.ratio_min
    assert c.ratio("a") == pytest.approx(max(P.ratio_min, c.rate + P.gain_1_s * P.lead_s))
    # a's progress estimate jumps back: the clock does not
    run(c, 15.5, 16.0, lambda n, t: 2.0 if n == "a" else t)
    assert c.tau_s == pytest.approx(5.0 + P.lead_s, abs=1e-9)


def test_a_slowed_clock_is_followed_without_a_standing_lag():
    # a can fly only 0.6 of the plan's pace: the clock runs at 0.6 and b and c, at the
    # clock, are asked for 0.6 (feed-forward of the clock's rate), not left ahead
    c = FleetClock(P)
    prog = {"a": lambda t: 0.6 * t, "b": lambda t: 0.6 * t + 0.3, "c": lambda t: 0.6 * t + 0.3}
    run(c, 0.0, 30.0, lambda n, t: prog[n](t), dt=0.25)
    assert c.rate == pytest.approx(0.6, abs=0.02)
    assert c.ratio("b") == pytest.approx(0.6, abs=0.03) and c.ratio("c") == pytest.approx(0.6, abs=0.03)
    assert c.ratio("a") == pytest.approx(0.6 + 0.5 * 0.3, abs=0.03)


def test_a_drone_that_cannot_wait_pulls_the_clock():
    c = FleetClock(P)
    run(c, 0.0, 5.0, lambda n, t: t)
    # c is on a climb (committed) 2 s ahead: the clock goes with it, a and b speed up
    offsets = {"a": 0.0, "b": 0.0, "c": 2.0}
    run(c, 5.5, 6.0, lambda n, t: t + offsets[n], committed=("c",))
    assert c.tau_s == pytest.approx(8.0, abs=1e-9)
    assert c.ratio("a") > 1.5 and c.ratio("b") > 1.5


def test_saturation_leaves_no_memory():
    c = FleetClock(P)
    run(c, 0.0, 2.0, lambda n, t: t)
    # a 30 s behind for a minute (it cannot catch up: the ratio stays at its limit) ...
    c2 = FleetClock(P)
    run(c2, 0.0, 2.0, lambda n, t: t)
    run(c2, 2.5, 60.0, lambda n, t: t - 30.0 if n == "a" else t, committed=("b", "c"))
    assert c2.ratio("a") == P.ratio_max
    # ... and the moment it is back on the clock, it is asked the plan's speed again
    run(c2, 60.5, 61.0, lambda n, t: t)
    assert c2.ratio("a") == pytest.approx(c2.rate, abs=1e-9)
    assert abs(c2.ratio("a") - 1.0) < 0.3


def test_deadband_interval_and_new_leg_keep_commands_rare():
    c = FleetClock(P)
    drones = lambda pa, leg=1: {"a": DroneInput(pa, True, leg), "b": DroneInput(0.0, False, leg)}  # noqa: E731
    # b holds the clock at 0: a, at 0.02 ahead, is inside the deadband: nothing sent
    assert c.update(0.0, drones(0.02)) == {}
    # a well ahead: one command, then nothing until the interval is over
    due = c.update(0.1, drones(1.0))
    assert set(due) == {"a"} and due["a"] < 1.0
    c.sent("a", due["a"], 0.1)
    assert c.update(0.5, drones(2.0)) == {}  # further ahead, but within min_interval_s
    due = c.update(1.2, drones(2.0))
    assert set(due) == {"a"}
    c.sent("a", due["a"], 1.2)
    # a new leg: the mission's DO_CHANGE_SPEED set the plan's speed, the ratio is re-sent
    # at once (no interval), and not at all when it is within the deadband of 1
    due = c.update(1.3, drones(2.0, leg=2))
    assert set(due) == {"a"}
    # a drone not moving on a leg its speed controls is never commanded
    assert c.update(1.5, {"a": DroneInput(5.0, False, 3), "b": DroneInput(0.3, False, 3)}) == {}
    # on time on a new leg: the plan's speed is right, nothing is sent
    on_time = FleetClock(P)
    run(on_time, 0.0, 5.0, lambda n, t: t)
    assert on_time.update(5.5, {n: DroneInput(5.5, True, 2) for n in "abc"}) == {}


@pytest.mark.parametrize("field, value, msg", [
    ("gain_1_s", -1.0, "gain_1_s must be in [0, 10], got -1.0"),
    ("ratio_min", 0.0, "ratio_min must be in (0, 1], got 0.0"),
    ("ratio_max", 0.5, "ratio_max must be in [1, 10], got 0.5"),
    ("lead_s", float("nan"), "lead_s must be a finite number in [0, 60], got nan"),
])
def test_bad_parameters_name_the_field_and_range(field, value, msg):
    with pytest.raises(FieldError) as ei:
        ClockParams(**{field: value})
    assert str(ei.value) == msg


# --------------------------------------------------------------- progress on a leg
def _plan() -> LegPlan:
    """A take-off point, then a 50 m level leg at 5 m/s planned from 0 to 12 s, a 2 s hold."""
    enu = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 10.0], [50.0, 40.0, 10.0]])
    n = len(enu)
    return LegPlan(enu=enu, speed_m_s=np.array([5.0, 5.0, 5.0]), arrive_s=np.array([0.0, 12.0, 25.0]),
                   depart_s=np.array([0.0, 14.0, 27.0]), horiz_m=np.array([0.0, 50.0, 40.0]),
                   dz_m=np.zeros(n), controllable=np.array([False, True, True]), landing=np.zeros(n, bool),
                   hold_safe=np.ones(n, bool), hold_s=np.array([0.0, 2.0, 2.0]), line_cap_m_s=np.full(n, np.inf))


def test_progress_follows_the_planned_speed_profile_and_the_hold():
    prog = DroneProgress(_plan(), VehicleProfile())
    # 12 s for 50 m at 5 m/s from rest to rest: the cruise starts at 5 m (2 s), so the
    # middle of the leg is the middle of the time, and 1.25 m in is 1 s in
    prog.pos_enu, prog.last_pos_s = np.array([25.0, 1.0, 10.0]), 6.0
    p, moving, part, holding = prog.update(1, 6.0)
    assert p == pytest.approx(6.0, abs=1e-6) and moving and part and not holding
    prog.pos_enu = np.array([1.25, 0.0, 10.0])
    assert prog.update(1, 6.0)[0] == pytest.approx(1.0, abs=1e-6)
    # an old position is carried forward at the drone's ratio
    prog.pos_enu, prog.last_pos_s = np.array([25.0, 0.0, 10.0]), 5.5
    assert prog.update(1, 6.0, rate=0.8)[0] == pytest.approx(6.0 + 0.5 * 0.8, abs=1e-6)
    # on the waypoint: the planned arrival plus the time there, at most the departure
    prog.pos_enu, prog.last_pos_s = np.array([50.0, 0.3, 10.0]), 13.0
    p, moving, part, holding = prog.update(1, 13.0)
    assert (p, moving, holding) == (12.0, False, True)
    assert prog.update(1, 13.5)[0] == pytest.approx(12.5)
    assert prog.update(1, 30.0)[0] == pytest.approx(14.0)


# ------------------------------------------------------------ arrival control (ETA)
def test_remaining_time_is_the_trapezoid_of_the_plan():
    from mission.flight.fleet_clock import remaining_time_s
    from mission.paths.sync import trapezoid_time_s
    # from rest: the plan's rest-to-rest time
    assert remaining_time_s(50.0, 0.0, 5.0, 2.5) == pytest.approx(float(trapezoid_time_s(50.0, 5.0, 2.5)))
    # cruising at 5 m/s, 20 m left: 18 m at 5 m/s then 2 s of braking over 5 m... 15 m + 5 m
    assert remaining_time_s(20.0, 5.0, 5.0, 2.5) == pytest.approx(15.0 / 5.0 + 2.0)
    # inside the braking distance: a uniform braking onto the point
    assert remaining_time_s(2.0, 4.0, 4.0, 2.5) == pytest.approx(1.0)
    # slowing from 5 to 2 m/s first: longer than at 5, shorter than at 2 from the start
    t = remaining_time_s(30.0, 5.0, 2.0, 2.5)
    assert remaining_time_s(30.0, 5.0, 5.0, 2.5) < t < remaining_time_s(30.0, 2.0, 2.0, 2.5)
    assert remaining_time_s(0.0, 3.0, 3.0, 2.5) == 0.0


def test_cruise_for_time_inverts_remaining_time():
    from mission.flight.fleet_clock import cruise_for_time, remaining_time_s
    for d, u, t in [(30.0, 2.0, 12.0), (30.0, 5.0, 20.0), (8.0, 0.0, 6.0), (50.0, 4.0, 9.0)]:
        v = cruise_for_time(d, u, t, 2.5, hi_m_s=10.0)
        assert remaining_time_s(d, u, v, 2.5) == pytest.approx(t, abs=1e-3)
    # too little time: the top speed
    assert cruise_for_time(30.0, 2.0, 1.0, 2.5, hi_m_s=10.0) == 10.0


def test_arrival_control_asks_the_speed_that_arrives_with_the_clock():
    from mission.flight.fleet_clock import Eta, remaining_time_s
    c = FleetClock(dataclasses.replace(P, arrival_window_s=60.0))
    # the clock at 10 s and rate 1; the waypoint is planned at 20 s: each drone is asked
    # the speed that flies its rest of the leg in 10 s, whatever it flies now
    c.tau_s, c.rate, c._last_s = 10.0, 1.0, 10.0
    drones = {"near": DroneInput(12.0, True, 1, False, Eta(20.0, 5.0, 1.0, 5.0, np.inf, 20.0, 2.5)),
              "far": DroneInput(9.8, True, 1, False, Eta(55.0, 5.0, 1.0, 5.0, np.inf, 20.0, 2.5))}
    c.update(10.0, drones)
    for name, d in drones.items():
        v = c.ratio(name) * 5.0
        assert remaining_time_s(d.eta.remaining_m, 5.0, v, 2.5) == pytest.approx(10.0, abs=0.01), name
    assert c.ratio("near") < 1.0 < c.ratio("far")
    # at half the clock's rate the same planned 10 s are 20 s of flight: slower still
    c2 = FleetClock(ClockParams(ratio_min=0.05, arrival_window_s=60.0))
    c2.tau_s, c2.rate, c2._last_s = 10.0, 0.5, 10.0
    c2.update(10.0, {"near": drones["near"]})
    assert remaining_time_s(20.0, 5.0, c2.ratio("near") * 5.0, 2.5) == pytest.approx(20.0, abs=0.01)


def test_arrival_control_only_near_the_arrival():
    from mission.flight.fleet_clock import Eta
    # 10 s of flight before the clock reaches the arrival, the window 4 s: the
    # proportional law (rate + gain x lag) keeps the drone where the plan has it
    c = FleetClock(P)
    c.tau_s, c.rate, c._last_s = 10.0, 1.0, 10.0
    c.update(10.0, {"a": DroneInput(9.0, True, 1, False, Eta(40.0, 5.0, 1.0, 5.0, np.inf, 20.0, 2.5))})
    assert c.ratio("a") == pytest.approx(1.0 + P.gain_1_s * 1.0)
    # 3 s before: the speed that arrives with the clock
    c.update(17.0, {"a": DroneInput(16.9, True, 1, False, Eta(5.0, 5.0, 1.0, 5.0, np.inf, 20.0, 2.5))})
    assert c.ratio("a") != pytest.approx(c.rate + P.gain_1_s * (c.tau_s - 16.9))


def test_arrival_control_on_a_climb_capped_leg_asks_the_top_ratio_not_a_cliff():
    from mission.flight.fleet_clock import Eta
    # a descending leg: 30 % horizontal, the descent rate caps the line at 1.5 m/s; the
    # plan's horizontal speed 5 m/s would be 16.7 m/s along the line: any ratio above
    # 0.09 flies the cap. Late: it is asked the top ratio, not the 0.09 that just reaches
    # the cap on paper
    c = FleetClock(ClockParams(ratio_min=0.01, arrival_window_s=60.0))
    c.tau_s, c.rate, c._last_s = 10.0, 1.0, 10.0
    e = Eta(20.0, 1.5, 0.3, 5.0, 1.5, 20.0, 2.5)
    assert e.line_speed_m_s(1.0) == 1.5 and e.line_speed_m_s(0.05) == pytest.approx(0.05 * 5.0 / 0.3)
    c.update(10.0, {"late": DroneInput(9.0, True, 1, False, e)})
    assert c.ratio("late") == c.params.ratio_max
    # early (plenty of time): the horizontal speed of the slower line speed it needs
    c.update(10.0, {"early": DroneInput(9.0, True, 1, False, Eta(5.0, 1.5, 0.3, 5.0, 1.5, 20.0, 2.5))})
    v_line = c.ratio("early") * 5.0 / 0.3
    assert 0.2 < v_line < 1.0


def test_progress_with_the_velocity_is_the_lesser_of_profile_and_eta():
    # with the velocity known, on a level leg: the lesser of the plan's profile (the
    # share of the leg flown) and the planned arrival less the clock's rate times the
    # ETA at the clock's pace (rate x the plan's speed)
    from mission.flight.fleet_clock import remaining_time_s
    prog = DroneProgress(_plan(), VehicleProfile())
    prog.pos_enu, prog.last_pos_s, prog.vel_enu = np.array([30.0, 0.0, 10.0]), 6.0, np.array([5.0, 0.0, 0.0])
    p, moving, part, holding = prog.update(1, 6.0)
    # on the plan both say the same: 20 m left is 3 s of cruise and 2 s of braking
    assert p == pytest.approx(12.0 - remaining_time_s(20.0, 5.0, 5.0, 2.5), abs=1e-6) and p == pytest.approx(7.0)
    assert moving and prog.eta is not None and prog.eta.remaining_m == pytest.approx(20.0)
    # flying 1 m/s at the same place: later than the profile says (it must speed up again)
    prog.vel_enu = np.array([1.0, 0.0, 0.0])
    slow = prog.update(1, 6.0)[0]
    assert slow == pytest.approx(12.0 - remaining_time_s(20.0, 1.0, 5.0, 2.5), abs=1e-6) and slow < 7.0
    # at rate 0.5 flying 2.5 m/s: the ETA is fewer planned seconds than the profile's
    # (the braking is not stretched), the share of the leg flown rules
    prog.vel_enu = np.array([2.5, 0.0, 0.0])
    assert prog.update(1, 6.0, clock_rate=0.5)[0] == pytest.approx(7.0, abs=1e-6)
    # near the end, slow: the ETA rules (the profile's braking is a second at full speed)
    prog.pos_enu, prog.vel_enu = np.array([47.0, 0.0, 10.0]), np.array([0.5, 0.0, 0.0])
    assert prog.update(1, 6.0)[0] == pytest.approx(12.0 - remaining_time_s(3.0, 0.5, 5.0, 2.5), abs=1e-6)
