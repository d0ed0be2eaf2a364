"""One drone during a flight (mission.flight.drone_run) and its live line, from a
vehicle state set by hand (no link needed)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pymap3d
import pytest

from mission.flight.drone_run import DroneRun
from mission.flight.fleet_mission import DroneMission, Sortie, Waypoint
from mission.flight.live_view import live_line
from mission.flight.vehicles import Vehicle
from mission.formats.plan_items import Plan, PlanItem

ORIGIN = (47.397742, 8.545594, 488.0)
ALT = 10.0


def _geo(e: float, n: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *ORIGIN)
    return float(lat), float(lon)


def _run() -> DroneRun:
    """Six items (ArduPilot: home, take-off, wp, photo, wp, land); waypoints at seq 2 and 4,
    (0, 10) and (30, 10) m from the launch point at ORIGIN."""
    items = tuple(PlanItem(seq=k, frame=3, command=16) for k in range(6))
    wps = tuple(Waypoint(*_geo(e, n), ALT, seq) for (e, n), seq in (((0.0, 10.0), 2), ((30.0, 10.0), 4)))
    sortie = Sortie(1, Path("uav1.plan"), Plan(items=items), wps, items)
    drone = DroneMission(1, ORIGIN, (sortie,))
    run = DroneRun(drone, Vehicle("udpin://0.0.0.0:14540", drone_id=1), ORIGIN)
    run.set_sortie(sortie)
    st = run.vehicle.state
    st.connected, st.last_seen, st.mission_total = True, time.monotonic(), 6
    return run


@pytest.mark.parametrize("current, passed", [(-1, 0), (0, 0), (2, 0), (3, 1), (4, 1), (5, 2), (6, 2)])
def test_waypoint_index_counts_the_waypoints_behind_the_current_item(current, passed):
    run = _run()
    run.vehicle.state.mission_current = current
    assert run.waypoint_index() == passed


@pytest.mark.parametrize("current, finished", [(4, False), (5, True), (6, True)])
def test_finished_after_the_last_item(current, finished):
    run = _run()
    run.vehicle.state.mission_current = current
    assert run.finished() is finished


def test_distance_to_go_is_along_the_remaining_waypoints():
    run = _run()
    st = run.vehicle.state
    st.lat_deg, st.lon_deg, st.alt_amsl_m = *_geo(0.0, 0.0), ORIGIN[2] + ALT
    st.mission_current = 1
    assert run.distance_to_go_m() == pytest.approx(10.0 + 30.0, abs=1e-3)
    st.mission_current = 3  # past the first waypoint
    assert run.distance_to_go_m() == pytest.approx(math.hypot(30.0, 10.0), abs=1e-3)
    st.mission_current = 6
    assert run.distance_to_go_m() == 0.0
    st.lat_deg = math.nan
    assert math.isnan(run.distance_to_go_m())


def test_why_a_drone_stopped():
    run = _run()
    run.status = "flying"
    st = run.vehicle.state
    st.mission_current, st.flight_mode, st.armed, st.in_air = 3, "MISSION", True, True
    assert run.stopped_reason(3.0) == ""
    st.flight_mode = "RETURN_TO_LAUNCH"
    assert run.stopped_reason(3.0) == "failsafe (RETURN_TO_LAUNCH)"
    st.flight_mode, st.armed, st.in_air = "HOLD", False, False
    assert run.stopped_reason(3.0) == "landed or disarmed mid-mission"
    st.last_seen = time.monotonic() - 5.0
    assert run.stopped_reason(3.0) == "link lost"
    # MAVSDK's connected flag alone is not a lost link: on a lossy link it drops after
    # three lost heartbeats while positions keep coming; the telemetry's age decides
    st.last_seen, st.connected = time.monotonic(), False
    assert run.stopped_reason(3.0) == "landed or disarmed mid-mission"
    st.armed, st.in_air, st.flight_mode = True, True, "MISSION"
    assert run.stopped_reason(3.0) == ""


def test_a_drone_that_flew_its_sortie_has_not_stopped():
    run = _run()
    run.status = "flying"
    st = run.vehicle.state
    st.mission_current, st.flight_mode, st.armed, st.in_air = 6, "RETURN_TO_LAUNCH", True, True
    assert run.stopped_reason(3.0) == ""


def test_the_live_line():
    run = _run()
    run.status = "paused"
    st = run.vehicle.state
    st.mission_current, st.battery_percent, st.flight_mode, st.armed, st.in_air = 3, 87.4, "HOLD", True, True
    st.lat_deg, st.lon_deg, st.alt_amsl_m = *_geo(0.0, 10.0), ORIGIN[2] + ALT
    line = live_line(run)
    assert line.split() == ["uav1", "s1", "wp", "1/2", "to", "go", "30.0", "m", "batt", "87%", "HOLD", "armed",
                            "air", "paused"]
