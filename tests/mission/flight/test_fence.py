"""Pre-flight: the vehicles can fly the plan (mission.flight.fence). The fence parameters
read from the real simulator over MAVSDK's Param plugin, the one-line refusals naming
drone, parameter, value and what the plan needs, ``--set-fence``, the geofence upload,
and a vehicle's STATUSTEXT shown when it refuses."""

from __future__ import annotations

import asyncio
import math

import pytest
from _mission_box import box_plan, box_scenario

from mission.cli.fly import build_parser
from mission.errors import CheckError, FlightError
from mission.flight.fence import (
    FENCE_MARGIN_M,
    FenceNeeds,
    fence_items,
    fence_needs,
    fence_problems,
    fence_settings,
    yaw_rate_warning,
)
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.frames import horizontal_distance_m
from mission.flight.params import FlightParams
from mission.flight.simulated import SimulatedFleet, plan_fence_fields
from mission.formats.export import export_missions
from mission.telemetry.reader import read_flight_log

SPEEDUP = 20.0
NEEDS = FenceNeeds(alt_m=251.2, radius_m=180.4)
APM_OK = {"FENCE_ENABLE": 1, "FENCE_TYPE": 7, "FENCE_ALT_MAX": 400.0, "FENCE_RADIUS": 500.0, "ATC_SLEW_YAW": 6000.0}
PX4_OK = {"GF_ACTION": 3, "GF_MAX_HOR_DIST": 500.0, "GF_MAX_VER_DIST": 400.0, "MPC_YAWRAUTO_MAX": 45.0}


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def out(request, tmp_path_factory):
    d = tmp_path_factory.mktemp(f"fence_{request.param}")
    sc = box_scenario(vehicle={"autopilot": request.param})
    export_missions(box_plan(n_ring=4, levels=(8.0,), roof=False), sc, d)
    return d


# ------------------------------------------------------------------ what the plan needs
def test_the_needs_are_the_highest_and_farthest_waypoints(out):
    mission = load_fleet_mission(out)
    for d in mission.drones:
        n = fence_needs(d)
        wps = [w for s in d.sorties for w in s.waypoints]
        assert n.alt_m == max(w.rel_alt_m for w in wps) > 0
        lat, lon, _ = d.launch
        assert n.radius_m == pytest.approx(max(horizontal_distance_m(lat, lon, w.lat_deg, w.lon_deg) for w in wps))


# ------------------------------------------------------------------ the refusal lines
@pytest.mark.parametrize(
    "autopilot, change, param, need",
    [("ardupilot", {"FENCE_ALT_MAX": 120.0}, "FENCE_ALT_MAX", "climbs to 251 m above home"),
     ("ardupilot", {"FENCE_RADIUS": 150.0}, "FENCE_RADIUS", "flies 180 m from home"),
     ("ardupilot", {"FENCE_ALT_MAX": 250.0}, "FENCE_ALT_MAX", "climbs to 251 m above home"),
     ("px4", {"GF_MAX_VER_DIST": 120.0}, "GF_MAX_VER_DIST", "climbs to 251 m above home"),
     ("px4", {"GF_MAX_HOR_DIST": 100.0}, "GF_MAX_HOR_DIST", "flies 180 m from home")],
)
def test_a_fence_that_stops_the_plan_is_one_line(autopilot, change, param, need):
    values = {**(APM_OK if autopilot == "ardupilot" else PX4_OK), **change}
    (line,) = fence_problems("uav2", values, NEEDS, autopilot)
    value = change[param]
    at_least = math.ceil((NEEDS.alt_m if "climbs" in need else NEEDS.radius_m) + FENCE_MARGIN_M)
    assert line == f"uav2: {param} = {value:g} m but the plan {need} (set it to at least {at_least}, or pass --set-fence)"
    settings = fence_settings(values, NEEDS, autopilot)
    assert settings == {param: float(at_least)}
    assert fence_problems("uav2", {**values, **settings}, NEEDS, autopilot) == []


@pytest.mark.parametrize(
    "autopilot, values",
    [("ardupilot", {**APM_OK, "FENCE_ENABLE": 0, "FENCE_ALT_MAX": 10.0, "FENCE_RADIUS": 10.0}),
     ("ardupilot", {**APM_OK, "FENCE_TYPE": 4, "FENCE_ALT_MAX": 10.0, "FENCE_RADIUS": 10.0}),
     ("ardupilot", APM_OK),
     ("px4", {**PX4_OK, "GF_MAX_VER_DIST": 0.0, "GF_MAX_HOR_DIST": 0.0}),
     ("px4", PX4_OK)],
    ids=["apm-disabled", "apm-polygon-only", "apm-fits", "px4-disabled", "px4-fits"],
)
def test_a_fence_that_is_off_or_fits_is_no_problem(autopilot, values):
    assert fence_problems("uav1", values, NEEDS, autopilot) == []
    assert fence_settings(values, NEEDS, autopilot) == {}


@pytest.mark.parametrize("autopilot, values, slow", [
    ("ardupilot", {**APM_OK, "ATC_SLEW_YAW": 1000.0}, True), ("ardupilot", APM_OK, False),
    ("px4", {**PX4_OK, "MPC_YAWRAUTO_MAX": 20.0}, True), ("px4", PX4_OK, False)])
def test_a_vehicle_yawing_slower_than_the_plan_is_a_warning(autopilot, values, slow):
    w = yaw_rate_warning("uav3", values, 30.0, autopilot)
    assert (w is not None) == slow
    if slow:
        assert w.startswith("uav3: ") and "slower than the 30 deg/s" in w


def test_fence_items_are_qgroundcontrols():
    fence = {"polygons": [{"inclusion": True, "polygon": [[47.0, 8.0], [47.001, 8.0], [47.001, 8.001]]}],
             "circles": [{"inclusion": False, "center": [47.0005, 8.0005], "radius": 12.5}]}
    items = fence_items(fence)
    assert [i.command for i in items] == [5001, 5001, 5001, 5004]
    assert all(i.mission_type == 1 and i.frame == 0 for i in items)
    assert [i.param1 for i in items] == [3, 3, 3, 12.5]
    assert (items[1].x, items[1].y) == (470010000, 80000000)


def test_set_fence_is_an_option():
    args = build_parser().parse_args(["out", "--sim", "--set-fence"])
    assert args.set_fence
    assert not build_parser().parse_args(["out"]).set_fence


# ------------------------------------------------------------------ against the simulator
async def _preflight(flight: FleetFlight) -> None:
    try:
        await flight.connect_all()
        await flight.preflight()
    finally:
        for r in flight.runs:
            await r.vehicle.close()


def _low_fence(autopilot: str) -> dict:
    return {"fence_alt_max_m": 10.0, "fence_radius_m": 30.0}


@pytest.mark.timeout(120)
def test_the_simulated_fleet_is_set_up_for_the_plan(out, udp_base_port):
    mission = load_fleet_mission(out)
    fields = plan_fence_fields(mission)
    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=udp_base_port(4)) as fleet:
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=SPEEDUP), expect_sysids=True)
        asyncio.run(_preflight(flight))
        for v in fleet.vehicles:
            assert (v.settings.fence_alt_max_m, v.settings.fence_radius_m) == (fields["fence_alt_max_m"],
                                                                               fields["fence_radius_m"])
            # the plan's geofence arrived (MAV_MISSION_TYPE_FENCE): one polygon's vertices
            fence = v.store.lists[1]
            assert fence and {it.command for it in fence} == {5001}
    assert not [m for lvl, m in flight.events if lvl == "ERROR"]


@pytest.mark.timeout(120)
def test_a_low_fence_is_named_before_take_off_and_set_fence_raises_it(out, udp_base_port):
    mission = load_fleet_mission(out)
    needs = {d.drone_id: fence_needs(d) for d in mission.drones}
    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=udp_base_port(4),
                        overrides=_low_fence(mission.autopilot)) as fleet:
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=SPEEDUP), expect_sysids=True)
        with pytest.raises(CheckError) as ei:
            asyncio.run(_preflight(flight))
        alt_param = "FENCE_ALT_MAX" if mission.autopilot == "ardupilot" else "GF_MAX_VER_DIST"
        rad_param = "FENCE_RADIUS" if mission.autopilot == "ardupilot" else "GF_MAX_HOR_DIST"
        lines = str(ei.value).splitlines()
        for d in mission.drones:
            n = needs[d.drone_id]
            assert (f"uav{d.drone_id}: {alt_param} = 10 m but the plan climbs to {n.alt_m:.0f} m above home "
                    f"(set it to at least {math.ceil(n.alt_m + FENCE_MARGIN_M)}, or pass --set-fence)") in lines
            assert any(ln.startswith(f"uav{d.drone_id}: {rad_param} = 30 m but the plan flies") for ln in lines)
        assert all(not v.armed and v.landed for v in fleet.vehicles)  # nothing took off
        # --set-fence: raised to what each plan needs, read back from the vehicle
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=SPEEDUP, set_fence=True),
                             expect_sysids=True)
        asyncio.run(_preflight(flight))
        for d, v in zip(mission.drones, fleet.vehicles):
            n = needs[d.drone_id]
            assert v.settings.fence_alt_max_m == math.ceil(n.alt_m + FENCE_MARGIN_M)
            assert v.settings.fence_radius_m == math.ceil(n.radius_m + FENCE_MARGIN_M)
        assert any("(--set-fence)" in m for _, m in flight.events)


@pytest.mark.timeout(120)
def test_a_refusal_explained_by_the_vehicle_is_shown(tmp_path, udp_base_port):
    """PX4 refuses a mission outside its fence with a STATUSTEXT: --force flies past the
    pre-flight check, the start is refused, and the vehicle's reason is an event (log
    /events, live view, terminal)."""
    d = tmp_path / "out"
    export_missions(box_plan(n_ring=4, levels=(8.0,), roof=False), box_scenario(vehicle={"autopilot": "px4"}), d)
    mission = load_fleet_mission(d)
    log_path = tmp_path / "flight.mcap"
    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=udp_base_port(4), overrides=_low_fence("px4")) as fleet:
        flight = FleetFlight(mission, fleet.urls, params=FlightParams(time_scale=SPEEDUP, force=True,
                                                                      land_timeout_s=30),
                             log_path=log_path, expect_sysids=True)
        with pytest.raises(FlightError, match="mission start failed"):
            asyncio.run(flight.run())
    reasons = [m for lvl, m in flight.events if lvl == "ERROR" and "Geofence violation for waypoint" in m]
    assert {m.split(":")[0] for m in reasons} == {f"uav{d.drone_id}" for d in mission.drones}
    logged = [m.data["message"] for m in read_flight_log(log_path).messages.get("/events", [])]
    assert any("Geofence violation for waypoint" in m for m in logged)
