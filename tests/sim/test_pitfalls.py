"""mavsdk 4.1 pitfalls seen in a trial run, reproduced against the simulator, and the
ways around them that the flight code relies on."""

from __future__ import annotations

import asyncio

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError

from sim.fleet import SimFleet
from sim.vehicle import SimVehicle
from sim_testkit import connect, long_mission, next_base_port, photo_mission

pytestmark = pytest.mark.timeout(40)


def gcs_config():
    return Configuration.create_with_component_type(ComponentType.GROUND_STATION)


async def test_udpin_without_host_is_rejected():
    port = next_base_port(1)
    async with Mavsdk(gcs_config()) as m:
        with pytest.raises(MavsdkConnectionError):
            await m.add_any_connection(f"udpin://:{port}")
        await m.add_any_connection(f"udpin://0.0.0.0:{port}")  # the form that works


async def test_two_vehicles_with_one_sysid_merge_into_one_system():
    base = next_base_port(2)
    a = SimVehicle(1, home=(47.0, 8.0, 400.0), gcs_port=base).start()
    b = SimVehicle(1, home=(47.0, 8.001, 400.0), gcs_port=base + 1).start()
    try:
        async with Mavsdk(gcs_config()) as m:
            await m.add_any_connection(f"udpin://0.0.0.0:{base}")
            await m.add_any_connection(f"udpin://0.0.0.0:{base + 1}")
            await asyncio.sleep(2.5)
            assert len(await m.get_systems()) == 1  # silently one: SimFleet numbers 1..n
    finally:
        a.stop()
        b.stop()


async def test_fresh_mavsdk_reports_no_progress_until_it_downloads(base_port):
    with SimFleet(n=1, autopilot="px4", speedup=10.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        items = long_mission(v.home, "px4", 12)
        async with connect(fleet.connection_url(0)) as d:
            await d.mission.upload_mission(items)
            assert (await d.mission.mission_progress()).total == 12
        async with connect(fleet.connection_url(0)) as d:  # a new MAVSDK instance
            assert (await d.mission.mission_progress()).total in (-1, 0)
            await d.mission.download_mission()
            assert (await d.mission.mission_progress()).total == 12


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
async def test_arm_in_mission_mode_switches_to_hold_first_and_survives(autopilot, base_port):
    """Action.arm() in MISSION/RTL first switches to Hold; if that switch is refused,
    mavsdk 4.1 calls its result callback twice and the process aborts
    (std::future_error). The simulator, like the autopilots, accepts Hold on the ground,
    so arm() succeeds; the flight code still calls hold() first and checks it."""
    with SimFleet(n=1, autopilot=autopilot, speedup=20.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            await d.mission.upload_mission(
                photo_mission(v.home, autopilot, [(10.0, 0.0, 5.0, 0.0, 0.0, 0.0)]))
            await d.mission.start_mission()  # accepted on the ground, disarmed
            assert v.mode_name in ("AUTO", "AUTO.MISSION")
            await asyncio.sleep(1.2)  # let MAVSDK see the mode in a heartbeat
            await d.action.arm()
            assert v.armed and v.mode_name in ("LOITER", "AUTO.LOITER")
            await d.action.disarm()


async def test_identical_commands_in_flight_get_answered(base_port):
    """Two identical commands in flight to one vehicle share MAVSDK's command slot and
    their timeouts cross (with a 0.6 s round trip MAVSDK retransmits and logs "Timeout
    for not-existing command: 400"); both still resolve because the simulator answers
    each retransmission from its ACK cache. The flight code sends one command at a
    time per vehicle anyway."""
    with SimFleet(n=1, speedup=10.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            v.set_latency(0.3)
            results = await asyncio.wait_for(
                asyncio.gather(d.action.arm(), d.action.arm(), return_exceptions=True), 10)
            assert [type(r).__name__ for r in results] == ["ActionResult"] * 2, results
            assert v.armed
            assert v.received_commands.count(400) > 2  # MAVSDK retransmitted


async def test_latency_is_tolerated(base_port):
    with SimFleet(n=1, autopilot="px4", speedup=10.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        v.set_latency(0.1)  # 0.2 s round trip
        async with connect(fleet.connection_url(0)) as d:
            items = long_mission(v.home, "px4", 10)
            await d.mission.upload_mission(items)
            assert len(v.mission_items) == 10
            await d.action.arm()
            assert v.armed
