"""Aim again after a resume (mission.flight.reaim): the items chosen, and a real drone
(MAVSDK against the simulator) paused mid-leg and resumed by the fleet's own
``command_all`` still takes its photo at the planned heading and pitch."""

from __future__ import annotations

import asyncio
import json
import math

import pytest
from _mission_box import box_plan, box_scenario

from mission.flight.drone_run import DroneRun, command_all
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.frames import horizontal_distance_m
from mission.flight.reaim import aim_items, command_params
from mission.flight.simulated import SimulatedFleet
from mission.flight.vehicles import Vehicle, configure_executor
from mission.formats.export import export_missions

SPEEDUP = 6.0


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("reaim") / "out"
    export_missions(box_plan(n_ring=4, levels=(10.0,), roof=False), box_scenario(), d)
    return d


def test_the_aim_items_are_those_before_the_nav_item(out):
    (s,) = load_fleet_mission(out).drones[0].sorties
    items = list(s.items)
    photo_navs = [w.plan_seq for w in s.waypoints if w.photo]
    for seq in photo_navs:
        got = aim_items(items, seq)
        assert [it.command for it in got] == [201]  # the waypoint's ROI
        p = command_params(got[0])
        assert (p[4], p[5], p[6]) == (got[0].x / 1e7, got[0].y / 1e7, got[0].z)
    transit = next(w.plan_seq for w in s.waypoints if not w.photo and items[w.plan_seq].command == 16)
    assert [it.command for it in aim_items(items, transit)][-1] == 115  # re-issued heading
    assert aim_items(items, items[photo_navs[0] + 1].seq) == []  # not a NAV item


@pytest.mark.timeout(120)
def test_a_drone_paused_mid_leg_takes_its_photo_as_planned(out, udp_base_port):
    mission = load_fleet_mission(out)
    mj = json.loads((out / "missions.json").read_text())
    drone = mission.drones[0]
    (sortie,) = drone.sorties
    photos_planned = [w for w in mj["drones"][0]["sorties"][0]["waypoints"] if w["photo"]]
    second = [w for w in sortie.waypoints if w.photo][1]  # the leg into the second photo

    async def fly(fleet) -> None:
        configure_executor(1)
        v = Vehicle(fleet.urls[0], drone_id=1, expected_sysid=1)
        run = DroneRun(drone, v, mission.origin[:3])
        run.set_sortie(sortie)
        await v.connect()
        try:
            await v.wait_for(lambda s: s.home_position_ok and math.isfinite(s.home_lat_deg), timeout_s=20,
                             what="home")
            await v.upload_mission(sortie.items)
            await v.arm()
            await v.set_takeoff_altitude(10.0)
            await v.takeoff()
            await v.wait_for(lambda s: s.rel_alt_m > 9.0, timeout_s=30, what="take-off")
            await v.start_mission()
            warnings: list[str] = []

            def mid_leg(s) -> bool:
                return s.mission_current == second.plan_seq and horizontal_distance_m(
                    s.lat_deg, s.lon_deg, second.lat_deg, second.lon_deg) > 6.0

            await v.wait_for(mid_leg, timeout_s=60, what="the middle of the leg")
            await command_all("hold", [run], warnings.append)
            await v.wait_for(lambda s: s.flight_mode != "MISSION", timeout_s=10, what="the pause")
            await asyncio.sleep(1.0)
            await command_all("resume", [run], warnings.append)
            assert not warnings, warnings
            await v.wait_for(lambda s: s.mission_current > second.plan_seq + 1, timeout_s=60, what="the photo")
        finally:
            await v.close()

    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=udp_base_port(4)) as fleet:
        asyncio.run(fly(fleet))
        photos = list(fleet.vehicles[0].photos)
    assert len(photos) >= 2
    ph, w = photos[1], photos_planned[1]
    assert abs((ph.heading_deg - w["heading_deg"] + 180) % 360 - 180) < 2.0, (ph.heading_deg, w["heading_deg"])
    assert abs(ph.gimbal_pitch_deg - w["gimbal_pitch_deg"]) < 2.0
