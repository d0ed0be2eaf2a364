"""MAVSDK (mavsdk 4.1, asyncio API) against the simulator: link, mission protocol, params."""

from __future__ import annotations

import asyncio
import logging
import time

import pytest
from mavsdk.asyncio.plugins.action import ActionError
from mavsdk.asyncio.plugins.mission_raw import MissionRawError

from sim.fleet import SimFleet

from sim_testkit import connect, long_mission, same_item, wait_connected

log = logging.getLogger(__name__)
AUTOPILOTS = ["ardupilot", "px4"]
pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_connect_identity_and_telemetry(autopilot, base_port):
    with SimFleet(n=1, autopilot=autopilot, speedup=10.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            assert await d.system.get_system_id() == 1
            kind = await d.system.autopilot_type()
            assert kind.name.lower().replace("_", "") == {"ardupilot": "ardupilot",
                                                          "px4": "px4"}[autopilot]
            await asyncio.wait_for(wait_connected(d), 10)
            home = await d.telemetry.home()
            assert home.latitude_deg == pytest.approx(v.home[0], abs=1e-7)
            assert home.absolute_altitude_m == pytest.approx(v.home[2], abs=0.01)
            assert await d.telemetry.armed() is False
            batt = await d.telemetry.battery()
            assert batt.remaining_percent == pytest.approx(v.battery_percent, abs=2)
            mode = await d.telemetry.flight_mode()
            assert mode.name in ("STABILIZED", "POSCTL", "MANUAL")


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_upload_download_120_items_identical_then_fly_them(autopilot, base_port,
                                                                  record_property):
    with SimFleet(n=1, autopilot=autopilot, speedup=150.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        items = long_mission(v.home, autopilot, 120)
        async with connect(fleet.connection_url(0)) as d:
            t0 = time.monotonic()
            await d.mission.upload_mission(items)
            log.info("%s: 120 items uploaded in %.2f s", autopilot, time.monotonic() - t0)
            assert len(v.mission_items) == 120
            back = await d.mission.download_mission()
            assert len(back) == len(items)
            bad = [a.seq for a, b in zip(items, back) if not same_item(a, b)]
            assert bad == []
            # fly all of it: progress must reach the end and MAVSDK must call it finished
            await d.action.arm()
            await d.action.takeoff()
            await d.mission.start_mission()
            t0, s0 = time.monotonic(), v.sim_time_s
            while time.monotonic() - t0 < 40:
                if await d.mission.is_mission_finished() and not v.armed:
                    break
                await asyncio.sleep(0.2)
            else:
                pytest.fail(f"120-item mission not finished: item {v.mission_current}")
            wall, sim = time.monotonic() - t0, v.sim_time_s - s0
            record_property("flight_120_items", f"{sim:.0f} s sim in {wall:.1f} s wall")
            log.info("%s: 120-item mission flown: %.0f s sim in %.1f s wall", autopilot, sim, wall)
            progress = await d.mission.mission_progress()
            assert progress.current == progress.total == 120
            await d.mission.clear_mission()
            back = await d.mission.download_mission()
            assert len(back) == (1 if autopilot == "ardupilot" else 0)  # ArduPilot keeps home


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_upload_100_items_under_20_percent_loss(autopilot, base_port, record_property):
    with SimFleet(n=1, autopilot=autopilot, speedup=10.0, base_port=base_port, drop=0.2,
                  seed=7) as fleet:
        v = fleet.vehicles[0]
        items = long_mission(v.home, autopilot, 100)
        async with connect(fleet.connection_url(0), timeout_s=15) as d:
            # MAVSDK 4.1 gives up on its own when it has seen 5 requests or 0.5-s silences
            # for one item (so, roughly, when one item is lost 4 times in a row): measured,
            # 16 of 20 uploads of 100 items succeed at 20 % loss. The flight code retries.
            t0 = time.monotonic()
            for attempt in range(1, 5):
                ta = time.monotonic()
                try:
                    await d.mission.upload_mission(items)
                    break
                except MissionRawError as e:
                    log.warning("upload attempt %d failed after %.1f s: %s", attempt,
                                time.monotonic() - ta, e._result if hasattr(e, "_result") else "")
            else:
                pytest.fail("upload failed 4 times under 20% loss")
            dt = time.monotonic() - t0
            record_property("last_attempt_s", round(time.monotonic() - ta, 2))
            record_property("upload_100_items_20pct_loss_s", round(dt, 2))
            log.info("%s: 100 items under 20%% loss both ways uploaded in %.2f s (%d attempt(s),"
                     " link %s)", autopilot, dt, attempt, v.link_stats)
            print(f"\n{autopilot}: 100-item upload at 20% loss both ways: {dt:.2f} s in "
                  f"{attempt} attempt(s) (last {time.monotonic() - ta:.2f} s), {v.link_stats}")
            held = v.mission_items
            assert len(held) == 100
            assert all(same_item(a, b) for a, b in zip(items, held))
            assert v.link_stats["dropped_up"] > 0 and v.link_stats["dropped_down"] > 0


@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_unknown_command_is_answered_not_timed_out(autopilot, base_port):
    with SimFleet(n=1, autopilot=autopilot, speedup=10.0, base_port=base_port) as fleet:
        async with connect(fleet.connection_url(0)) as d:
            t0 = time.monotonic()
            with pytest.raises(ActionError) as exc:
                await d.action.set_actuator(1, 0.5)
            assert "UNSUPPORTED" in str(exc.value).upper()
            assert time.monotonic() - t0 < 1.5  # an ACK, not MAVSDK's 2-s timeout x retries


async def test_params_px4_takeoff_altitude_roundtrip(base_port):
    with SimFleet(n=1, autopilot="px4", speedup=10.0, base_port=base_port) as fleet:
        v = fleet.vehicles[0]
        async with connect(fleet.connection_url(0)) as d:
            await d.action.set_takeoff_altitude(7.5)
            assert v.settings.takeoff_alt_m == pytest.approx(7.5)
            assert await d.action.get_takeoff_altitude() == pytest.approx(7.5)
            await d.action.set_return_to_launch_altitude(33.0)
            assert v.settings.rtl_alt_m == pytest.approx(33.0)


async def test_mission_start_without_mission_is_denied(base_port):
    with SimFleet(n=1, autopilot="ardupilot", speedup=10.0, base_port=base_port) as fleet:
        async with connect(fleet.connection_url(0)) as d:
            with pytest.raises(MissionRawError):
                await d.mission.start_mission()
            assert fleet.vehicles[0].mode_name == "STABILIZE"
