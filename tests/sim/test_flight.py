"""Fly the simulator with the real MAVSDK: missions, photos, four at once, failsafes."""

from __future__ import annotations

import asyncio
import logging
import math
import time

import pytest
from mavsdk.asyncio.plugins.mission_raw import MissionRawError

from sim.config import VehicleConfig
from sim.fleet import SimFleet
from sim_testkit import connect, offset, photo_mission, wait_for

log = logging.getLogger(__name__)
AUTOPILOTS = ["ardupilot", "px4"]
VIEWPOINTS = [  # north, east, alt, heading, gimbal pitch, gimbal yaw
    (25.0, 0.0, 12.0, 90.0, -20.0, 0.0),
    (25.0, 25.0, 15.0, 180.0, -45.0, 30.0),
    (0.0, 25.0, 10.0, 270.0, 0.0, -30.0),
]


def near_deg(a: float, b: float, tol: float) -> bool:
    return abs((a - b + 180.0) % 360.0 - 180.0) <= tol


async def fly_to_completion(d, v, *, wall_timeout_s: float) -> dict:
    """Arm, take off, start the uploaded mission, wait until MAVSDK says it is finished
    and the vehicle has landed; return progress and timing figures."""
    seen = {"max_current": -1, "total": -1}

    async def watch():
        async for p in d.mission.subscribe_mission_progress():
            seen["max_current"] = max(seen["max_current"], p.current)
            seen["total"] = p.total

    watcher = asyncio.ensure_future(watch())
    try:
        await d.action.arm()
        await d.action.takeoff()
        await d.mission.start_mission()
        t0, s0 = time.monotonic(), v.sim_time_s
        loop = asyncio.get_running_loop()
        t_end = loop.time() + wall_timeout_s
        while loop.time() < t_end:
            if await d.mission.is_mission_finished() and not v.armed:
                break
            await asyncio.sleep(0.2)
        else:
            raise AssertionError(f"mission not finished: mode {v.mode_name}, "
                                 f"item {v.mission_current}, {seen}")
        seen["wall_s"] = time.monotonic() - t0
        seen["sim_s"] = v.sim_time_s - s0
        await asyncio.sleep(0.3)  # let the last progress report arrive
    finally:
        watcher.cancel()
    return seen


def check_photos(v, viewpoints, autopilot):
    photos = v.photos
    assert len(photos) == len(viewpoints), [p.seq for p in photos]
    for ph, (north, east, alt, heading, pitch, gyaw) in zip(photos, viewpoints):
        lat, lon = offset(v.home, north, east)
        err_n = (ph.lat - lat) * 111_320.0
        err_e = (ph.lon - lon) * 111_320.0 * math.cos(math.radians(lat))
        assert math.hypot(err_n, err_e) < 0.6, (ph, err_n, err_e)
        assert ph.rel_alt == pytest.approx(alt, abs=0.3)
        assert ph.gimbal_pitch_deg == pytest.approx(pitch, abs=0.5)
        assert ph.gimbal_yaw_deg == pytest.approx(gyaw, abs=0.5)
        assert near_deg(ph.heading_deg, heading, 2.0), (ph.heading_deg, heading)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_fly_photo_mission_to_completion(autopilot, base_port, record_property):
    with SimFleet(n=1, autopilot=autopilot, speedup=40.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        items = photo_mission(v.home, autopilot, VIEWPOINTS, hold_s=1.0)
        async with connect(fleet.connection_url(0)) as d:
            await d.mission.upload_mission(items)
            fig = await fly_to_completion(d, v, wall_timeout_s=30)
            record_property("flight_wall_s", round(fig["wall_s"], 2))
            record_property("flight_sim_s", round(fig["sim_s"], 1))
            print(f"\n{autopilot}: mission flown in {fig['sim_s']:.0f} s simulated, "
                  f"{fig['wall_s']:.1f} s wall (speedup 40)")
            assert fig["total"] == len(items)
            assert fig["max_current"] == len(items)  # progress reached the end
            check_photos(v, VIEWPOINTS, autopilot)
            lat, lon, rel = v.position
            assert (lat - v.home[0]) * 111_320 == pytest.approx(0, abs=0.6)
            assert rel == pytest.approx(0.0, abs=0.05) and v.landed and not v.armed
            # Pitfall: Action.arm() in MISSION/RTL mode first switches to Hold; a refused
            # Hold aborted the whole process in mavsdk 4.1. The safe sequence: hold() first,
            # check it, then arm(). The simulator accepts Hold like a real autopilot.
            assert v.mode_name in ("AUTO", "AUTO.MISSION")
            await d.action.hold()
            assert v.mode_name in ("LOITER", "AUTO.LOITER")
            await d.action.arm()
            assert v.armed
            await d.action.disarm()


@pytest.mark.timeout(90)
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_four_vehicles_at_once(autopilot, base_port, big_executor):
    vps = VIEWPOINTS[:2]
    with SimFleet(n=4, autopilot=autopilot, speedup=30.0, base_port=base_port) as fleet:
        async def one(i):
            v = fleet.vehicles[i]
            async with connect(fleet.connection_url(i)) as d:
                assert await d.system.get_system_id() == i + 1
                await d.mission.upload_mission(photo_mission(v.home, autopilot, vps))
                return await fly_to_completion(d, v, wall_timeout_s=60)

        figs = await asyncio.gather(*(one(i) for i in range(4)))
        for v, fig in zip(fleet.vehicles, figs):
            assert fig["max_current"] == fig["total"]
            check_photos(v, vps, autopilot)
        log.info("four %s vehicles: wall %s s", autopilot, [round(f["wall_s"], 1) for f in figs])


async def _airborne_at(d, v, north_m: float, alt_m: float, *, timeout_s: float = 20.0):
    await d.action.arm()
    await d.action.set_takeoff_altitude(alt_m)
    await d.action.takeoff()
    await wait_for(lambda: v.position[2] > alt_m - 0.5, timeout_s, "takeoff")
    lat, lon = offset(v.home, north_m, 0.0)
    await d.action.goto_location(lat, lon, v.home[2] + alt_m, 0.0)
    await wait_for(lambda: abs((v.position[0] - lat) * 111_320) < 1.0, timeout_s, "goto")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_link_loss_returns_home_and_lands(autopilot, base_port):
    cfg = VehicleConfig(link_loss_timeout_wall_s=1.0, rtl_alt_m=20.0)
    with SimFleet(n=1, autopilot=autopilot, speedup=20.0, base_port=base_port,
                  config=cfg) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            await _airborne_at(d, v, 40.0, 10.0)
            # the failsafe, like ArduPilot's FS_GCS, arms only once a GCS heartbeat was seen
            await wait_for(lambda: v.gcs_heartbeat_seen, 3.0, "a MAVSDK heartbeat")
            v.kill_link(4.0)
            await wait_for(lambda: v.mode_name in ("RTL", "AUTO.RTL"), 3.0,
                           lambda: f"link-loss RTL ({v.mode_name}, {v.statustexts})")
            await wait_for(lambda: v.landed and not v.armed, 20.0, "landing at home")
            lat, lon, _ = v.position
            assert (lat - v.home[0]) * 111_320 == pytest.approx(0.0, abs=0.6)
            assert any("link lost" in t for t in v.statustexts)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_low_battery_returns_home_and_lands(autopilot, base_port):
    with SimFleet(n=1, autopilot=autopilot, speedup=20.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            await d.mission.upload_mission(photo_mission(v.home, autopilot, VIEWPOINTS * 3))
            await d.action.arm()
            await d.action.takeoff()
            await d.mission.start_mission()
            await wait_for(lambda: len(v.photos) >= 1, 20.0, "first photo")
            v.reset_battery(18.0)  # below the 20 % failsafe level
            await wait_for(lambda: v.mode_name in ("RTL", "AUTO.RTL"), 3.0, "battery RTL")
            await wait_for(lambda: v.landed and not v.armed, 20.0, "landing at home")
            lat, lon, _ = v.position
            assert (lat - v.home[0]) * 111_320 == pytest.approx(0.0, abs=0.6)
            assert len(v.photos) < 9  # the mission was cut short
            assert not await d.mission.is_mission_finished()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_geofence_refuses_mission_and_stops_breach(autopilot, base_port):
    cfg = VehicleConfig(fence_alt_max_m=30.0, fence_radius_m=60.0)
    with SimFleet(n=1, autopilot=autopilot, speedup=20.0, base_port=base_port,
                  config=cfg) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            too_high = [(20.0, 0.0, 45.0, 0.0, 0.0, 0.0)]
            await d.mission.upload_mission(photo_mission(v.home, autopilot, too_high))
            await d.action.arm()
            await d.action.takeoff()
            if autopilot == "px4":
                # PX4's mission feasibility check refuses it (FeasibilityChecker::checkGeofence)
                with pytest.raises(MissionRawError):
                    await d.mission.start_mission()
                assert v.mode_name != "AUTO.MISSION"
                assert "Geofence violation for waypoint 1" in v.statustexts  # the take-off to 45 m
            else:
                # ArduPilot does not check missions: it flies until the breach, then RTL
                await d.mission.start_mission()
                await wait_for(lambda: v.mode_name == "RTL", 30.0, "fence RTL in the mission")
                assert "Max Alt fence breached" in v.statustexts
                assert v.position[2] < 30.0 + 2.5 ** 2 / (2 * 2.5) + 0.5  # ceiling + braking
                await wait_for(lambda: v.landed and not v.armed, 30.0, "landing at home")
                await d.action.arm()
                await d.action.takeoff()
            # a breach in flight (guided flight beyond the radius) triggers RTL
            await wait_for(lambda: v.position[2] > 1.5, 10.0, "takeoff")
            lat, lon = offset(v.home, 90.0, 0.0)
            await d.action.goto_location(lat, lon, v.home[2] + 10.0, 0.0)
            await wait_for(lambda: v.mode_name in ("RTL", "AUTO.RTL"), 10.0, "fence RTL")
            north = (v.position[0] - v.home[0]) * 111_320
            assert north < 60.0 + 5.0 ** 2 / (2 * 2.5) + 0.5  # radius + braking distance
            await wait_for(lambda: v.landed and not v.armed, 20.0, "landing at home")
