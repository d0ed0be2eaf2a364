"""Faults on the flight side: lossy uploads, a link lost mid-mission, a vehicle failing
pre-flight; plus the checks and mistakes that need no vehicle.

The simulator tests use real MAVSDK against the real simulator (sim.fleet) over UDP
loopback, on free ports found at run time (several test runs may share a machine), not the
default 14540.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import time
from dataclasses import asdict, replace
from pathlib import Path

import pytest

from mission.cli.fly import main as fly_main
from mission.config.vehicle_profile import VehicleProfile
from mission.errors import CheckError, FlightError, PlanFileError
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.frames import horizontal_distance_m
from mission.flight.mission_diff import compare_missions
from mission.flight.params import FlightParamError, FlightParams
from mission.flight.vehicles import from_mavsdk_item, normalize_url, to_mavsdk_item
from mission.formats.manifest import seal_plan_set
from mission.formats.plan_items import PlanItem
from mission.telemetry.reader import read_flight_log, validate_flight_log

from _synthetic_flight import write_synthetic_flight


# ---------------------------------------------------------------------------------
# No vehicle needed
# ---------------------------------------------------------------------------------
def _items(n=5):
    return [PlanItem(seq=k, frame=3, command=16, param2=2.0, param4=math.nan, x=473977420 + k, y=85455940, z=10.5)
            for k in range(n)]


def test_compare_missions_identical_after_mavsdk_round_trip():
    items = _items()
    back = [from_mavsdk_item(to_mavsdk_item(i)) for i in items]
    assert compare_missions(items, back) == []


@pytest.mark.parametrize(
    "change, expect",
    [
        (lambda its: its[:-1], "4 items on the vehicle, 5 planned"),
        (lambda its: [replace(its[0], x=its[0].x + 1)] + its[1:], "item 0: x"),
        (lambda its: its[:2] + [replace(its[2], z=11.0)] + its[3:], "item 2: z"),
        (lambda its: its[:3] + [replace(its[3], command=21)] + its[4:], "item 3: command"),
        (lambda its: its[:1] + [replace(its[1], param4=0.0)] + its[2:], "item 1: param4"),
    ],
    ids=["missing-item", "moved", "altitude", "command", "nan-vs-zero"],
)
def test_compare_missions_names_the_difference(change, expect):
    items = _items()
    diffs = compare_missions(items, change(list(items)))
    assert diffs and expect in diffs[0]


def test_compare_missions_ignores_ardupilot_home_position_and_current_flag():
    items = _items()
    got = [replace(items[0], x=1, y=2, z=3.0)] + [replace(i, current=1) for i in items[1:]]
    assert compare_missions(items, got, ignore_home=True) == []
    assert compare_missions(items, got) != []


@pytest.mark.parametrize(
    "url, want",
    [("udpin://:14540", "udpin://0.0.0.0:14540"), ("14541", "udpin://0.0.0.0:14541"),
     ("udp://:14542", "udpin://0.0.0.0:14542"), ("udpin://127.0.0.1:14543", "udpin://127.0.0.1:14543"),
     ("serial:///dev/ttyUSB0:57600", "serial:///dev/ttyUSB0:57600")],
)
def test_normalize_url(url, want):
    assert normalize_url(url) == want


@pytest.mark.parametrize(
    "field, value",
    [("min_battery_percent", 120), ("max_home_offset_m", 0), ("upload_attempts", 0),
     ("lag_waypoints", 0), ("time_scale", -1), ("on_stop", "panic")],
)
def test_flight_params_reject_bad_values(field, value):
    with pytest.raises(FlightParamError, match=field):
        FlightParams(**{field: value})


def test_load_fleet_mission_reads_synthetic_out(tmp_path):
    write_synthetic_flight(tmp_path)
    m = load_fleet_mission(tmp_path)
    assert [d.drone_id for d in m.drones] == [1, 2]
    s = m.drones[0].sorties[0]
    assert s.items[0].seq == 0 and s.items[0].frame == 0  # ArduPilot home at seq 0
    assert [it.seq for it in s.items] == list(range(len(s.items)))
    assert len(s.waypoints) == 3


@pytest.mark.parametrize("what", ["no-folder", "empty-folder", "bad-json", "missing-plan"])
def test_load_fleet_mission_errors_name_the_file(tmp_path, what):
    write_synthetic_flight(tmp_path / "out")
    out = tmp_path / "out"
    if what == "no-folder":
        out = tmp_path / "nope"
        named, why = out, "no such folder"
    elif what == "empty-folder":
        out = tmp_path / "empty"
        out.mkdir()
        named, why = out, "no missions.json and no uavN.plan files"
    elif what == "bad-json":
        (out / "missions.json").write_text("{not json")
        named, why = out / "missions.json", "not a readable missions.json"
    elif what == "missing-plan":
        (out / "uav2.plan").unlink()
        named, why = out / "uav2.plan", ""
    with pytest.raises(PlanFileError) as ei:
        load_fleet_mission(out)
    msg = str(ei.value)
    # the message starts with the file it is about (not only somewhere a path that
    # happens to contain the folder's name), then says what is wrong with it
    assert msg.startswith(f"{named}: "), msg
    assert why in msg, msg


@pytest.mark.parametrize(
    "argv, expect",
    [(["{missing}"], "{missing}: no such folder (the OUT folder of plan-mission)"),
     (["{out}", "--connect", "udpin://0.0.0.0:1"], "--connect: 2 drones planned in {out}, 1 URLs given"),
     (["{out}", "--min-battery", "150"], "min_battery_percent must be in [0, 100], got 150.0"),
     (["{out}", "--sim", "--autopilot", "px4"],
      "--autopilot px4: {out}/missions.json was exported for ardupilot (plan again with vehicle.autopilot: px4)"),
     (["{out}", "--sim", "--connect", "1", "--connect", "2"], "--connect and --sim exclude each other"),
     (["{out}", "--sim", "--speedup", "0"], "--speedup must be > 0, got 0.0"),
     (["{out}", "--sim", "--drop", "1.5"], "--sim: drop must be in [0, 1], got 1.5")],
    ids=["missing-out", "wrong-url-count", "bad-battery", "autopilot-mismatch", "sim-and-connect", "bad-speedup",
         "bad-drop"],
)
def test_fly_cli_user_mistakes_exit_2(tmp_path, capsys, argv, expect):
    write_synthetic_flight(tmp_path / "out")
    seal_plan_set(tmp_path / "out")  # a plan set as plan-mission seals it
    names = {"out": tmp_path / "out", "missing": tmp_path / "missing"}
    args = [a.format(**names) for a in argv]
    assert fly_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"fly-mission: {expect.format(**names)}", err


def test_fly_cli_bad_vehicle_profile_names_the_file_and_field(tmp_path, capsys):
    out = tmp_path / "out"
    write_synthetic_flight(out)
    doc = json.loads((out / "missions.json").read_text())
    doc["vehicle"] = {**asdict(VehicleProfile()), "max_speed_m_s": 50.0}
    (out / "missions.json").write_text(json.dumps(doc))
    seal_plan_set(out)
    assert fly_main([str(out), "--sim"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"fly-mission: {out / 'missions.json'}: vehicle.max_speed_m_s must be in (0, 40], got 50.0", err


# ---------------------------------------------------------------------------------
# Against the simulator
# ---------------------------------------------------------------------------------
SPEEDUP = 20.0
N_LOSSY_ITEMS = 40


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory) -> Path:
    from mission.cli.plan import main as plan_main

    out = tmp_path_factory.mktemp("faults") / "out"
    assert plan_main(["-o", str(out)]) == 0
    return out


@pytest.fixture
def sim_fleet(udp_base_port):
    """``sim_fleet(mission, **kw)``: a SimFleet (not started) for ``mission``'s drones on
    free UDP ports (tests/conftest.py's ``udp_base_port``)."""
    from sim.fleet import SimFleet

    def make(mission, **kw):
        homes = kw.pop("homes", [d.launch for d in mission.drones])
        return SimFleet(n=len(mission.drones), autopilot=mission.autopilot, speedup=SPEEDUP, homes=homes,
                        base_port=udp_base_port(len(mission.drones)), seed=0, **kw)

    return make


@pytest.mark.timeout(150)
def test_upload_under_20_percent_packet_loss_is_verified(out_dir, capsys, sim_fleet):
    full = load_fleet_mission(out_dir)
    # Two vehicles, the first 40 items of the real sortie: on a lossy link the verifying
    # download (MAVSDK-driven, ~0.5 s per lost exchange) of the whole 80-item sortie takes
    # 30-110 s, too long for the suite; the simulator's own tests upload 100+ items.
    drones = tuple(replace(d, sorties=(replace(d.sorties[0], items=d.sorties[0].items[:N_LOSSY_ITEMS]),))
                   for d in full.drones[:2])
    mission = replace(full, drones=drones)
    with sim_fleet(mission, drop=0.2) as fleet:
        flight = FleetFlight(mission, [fleet.connection_url(i) for i in range(len(fleet))],
                             params=FlightParams(time_scale=SPEEDUP), expect_sysids=True)

        async def go():
            await flight.connect_all()
            try:
                t0 = time.monotonic()
                attempts = await asyncio.gather(*(flight.upload_verified(r, r.mission.sorties[0]) for r in flight.runs))
                dt = time.monotonic() - t0
                for v in fleet.vehicles:  # check on a clean link what each vehicle holds
                    v.set_drop(up=0.0, down=0.0)
                held = [await r.vehicle.download_mission() for r in flight.runs]
                return attempts, dt, held
            finally:
                for r in flight.runs:
                    await r.vehicle.close()

        attempts, dt, held = asyncio.run(go())
        stats = [v.link_stats for v in fleet.vehicles]
    for r, got in zip(flight.runs, held):
        items = list(r.mission.sorties[0].items)
        assert len(items) == N_LOSSY_ITEMS
        assert compare_missions(items, got, ignore_home=True) == []
    # the loss was real on both links, both ways
    assert all(s["dropped_up"] > 0 and s["dropped_down"] > 0 for s in stats), stats
    with capsys.disabled():
        print(f"\n[faults] {len(flight.runs)} x {len(flight.runs[0].mission.sorties[0].items)}-item uploads at 20% loss both ways: "
              f"{dt:.1f} s wall, attempts {attempts}")


@pytest.mark.timeout(120)
def test_link_lost_mid_mission_pauses_the_fleet_and_tells_the_user(out_dir, tmp_path, caplog, sim_fleet):
    import io as _io

    from mission.flight.live_view import LiveView

    mission = load_fleet_mission(out_dir)
    log_path = tmp_path / "linkloss.mcap"
    screen = _io.StringIO()
    killed = {}
    with sim_fleet(mission) as fleet:
        flight = FleetFlight(mission, [fleet.connection_url(i) for i in range(len(fleet))],
                             params=FlightParams(time_scale=SPEEDUP, on_stop="return", sortie_timeout_s=60,
                                                 land_timeout_s=30), log_path=log_path,
                             expect_sysids=True, live=LiveView(screen))
        target = flight.runs[1]  # uav2
        kill_at = target.mission.sorties[0].waypoints[3].plan_seq

        def on_progress(v, kind, payload):
            if kind == "progress" and payload[0] >= kill_at and not killed:
                killed["t"] = time.monotonic()
                fleet.vehicles[1].kill_link(8.0)

        target.vehicle.add_listener(on_progress)
        with caplog.at_level("WARNING", logger="mission.flight.fleet_flight"):
            with pytest.raises(FlightError, match="uav2"):
                asyncio.run(flight.run())
        deadline = time.monotonic() + 30
        while not all(v.landed for v in fleet.vehicles) and time.monotonic() < deadline:
            time.sleep(0.2)
        landed = [v.landed for v in fleet.vehicles]
    assert killed, "the link was never cut"
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("uav2 (link lost) stopped; pausing uav1, uav3, uav4" in w for w in warnings), warnings
    assert "uav2 (link lost) stopped" in screen.getvalue()  # the live view shows it
    assert all(landed)  # the others returned home, uav2 by its own failsafe
    flog = read_flight_log(log_path)
    assert not flog.truncated and validate_flight_log(flog) == []
    events = [m.data for m in flog.messages["/events"]]
    stop = next(e for e in events if "uav2 (link lost) stopped" in e["message"])
    assert stop["level"] == 3  # foxglove.Log WARNING
    # the first warning about uav2 (it falls behind when its telemetry freezes, or is
    # found lost, whichever the fleet notices first)
    t_warn = next(m.log_time_ns for m in flog.messages["/events"]
                  if m.data["level"] == 3 and m.data["message"].startswith("uav2"))
    for d in (1, 3, 4):  # the others paused (HOLD) after it, then returned home; a drone
        # the fleet clock already held (its clock follows uav2, whose telemetry froze) is
        # in HOLD from before the warning
        logged = flog.drone(d, "flight_mode")
        before = [m.data["mode"] for m in logged if m.log_time_ns < t_warn][-1:]
        modes = before + [m.data["mode"] for m in logged if m.log_time_ns >= t_warn]
        assert "HOLD" in modes and "RETURN_TO_LAUNCH" in modes[modes.index("HOLD"):], (d, modes)


@pytest.mark.timeout(60)
def test_a_vehicle_failing_preflight_stops_the_take_off(out_dir, sim_fleet):
    mission = load_fleet_mission(out_dir)
    homes = [d.launch for d in mission.drones]
    lat, lon, alt = homes[2]
    homes[2] = (lat + 60 / 111_320.0, lon, alt)  # uav3 stands 60 m north of its launch point
    with sim_fleet(mission, homes=homes) as fleet:
        fleet.vehicles[1].set_battery_percent(30.0)  # uav2's battery is low
        flight = FleetFlight(mission, [fleet.connection_url(i) for i in range(len(fleet))],
                             params=FlightParams(time_scale=SPEEDUP, check_timeout_s=2.0), expect_sysids=True)
        with pytest.raises(CheckError) as ei:
            asyncio.run(flight.run())
        time.sleep(0.5)
        armed = [v.armed for v in fleet.vehicles]
        ups = [v.position[2] for v in fleet.vehicles]
        items = [v.mission_items for v in fleet.vehicles]
    msg = str(ei.value)
    assert re.search(r"uav2: battery (29|30)% below 60%", msg), msg
    assert re.search(r"uav3: home is (59\.9|60\.0) m from the planned launch point", msg), msg
    assert "uav1" not in msg and "uav4" not in msg
    assert not any(armed)
    assert all(it == [] for it in items)  # nothing was even uploaded
    assert max(ups) - min(ups) < 1.0


@pytest.mark.timeout(120)
def test_ctrl_c_pauses_and_asks_then_a_second_ctrl_c_returns_all_home(out_dir, tmp_path, sim_fleet):
    mission = load_fleet_mission(out_dir)
    log_path = tmp_path / "ctrlc.mcap"
    questions = []

    async def ask(question, choices):
        questions.append(question)
        if len(questions) == 1:
            await asyncio.sleep(0.3)
            return "resume"
        await asyncio.Event().wait()  # the operator does not answer the second time

    with sim_fleet(mission) as fleet:
        flight = FleetFlight(mission, [fleet.connection_url(i) for i in range(len(fleet))],
                             params=FlightParams(time_scale=SPEEDUP, sortie_timeout_s=60, land_timeout_s=30,
                                                 decision_timeout_s=60),
                             log_path=log_path, expect_sysids=True, ask=ask)
        wps = mission.drones[0].sorties[0].waypoints
        first, second = wps[3].plan_seq, wps[6].plan_seq
        state = {"n": 0}

        def on_progress(v, kind, payload):
            if kind != "progress":
                return
            if state["n"] == 0 and payload[0] >= first:
                state["n"] = 1
                flight.interrupt()  # Ctrl-C
            elif state["n"] == 1 and payload[0] >= second:
                state["n"] = 2
                flight.interrupt()  # Ctrl-C: pause and ask (unanswered) ...
                asyncio.get_running_loop().call_later(0.5, flight.interrupt)  # ... and again

        flight.runs[0].vehicle.add_listener(on_progress)
        with pytest.raises(FlightError, match="second Ctrl-C"):
            asyncio.run(flight.run())
        deadline = time.monotonic() + 20
        while not all(v.landed for v in fleet.vehicles) and time.monotonic() < deadline:
            time.sleep(0.2)
        landed = [v.landed for v in fleet.vehicles]
        home_offsets_m = [horizontal_distance_m(d.launch[0], d.launch[1], *v.position[:2])
                          for v, d in zip(fleet.vehicles, mission.drones)]
    assert len(questions) == 2 and all("hold, return, land or resume" in q for q in questions)
    assert all(landed) and max(home_offsets_m) < 3.0  # all came home
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    msgs = [m.data["message"] for m in flog.messages["/events"]]
    assert msgs.count("Ctrl-C: pausing the fleet") == 2
    assert any(m.startswith("resuming the mission") for m in msgs)
    assert any("returning all home (second Ctrl-C)" in m for m in msgs)
    t_pause = next(m.log_time_ns for m in flog.messages["/events"] if m.data["message"] == "Ctrl-C: pausing the fleet")
    for d in (1, 2, 3, 4):
        log_modes = flog.drone(d, "flight_mode")
        before = [m.data["mode"] for m in log_modes if m.log_time_ns < t_pause][-1:]
        modes = [m.data["mode"] for m in log_modes if m.log_time_ns >= t_pause]
        # paused, then resumed: HOLD in force at the Ctrl-C or reported after it, then MISSION
        # (a drone the fleet clock holds is already in HOLD; one it was resuming at that
        # moment reports that MISSION first, then the pause's HOLD)
        seq = before + modes
        held = seq.index("HOLD") if "HOLD" in seq else len(seq)
        assert held <= 1 and "MISSION" in seq[held + 1:], (d, before, modes)
        assert "RETURN_TO_LAUNCH" in modes


@pytest.mark.timeout(90)
def test_two_sorties_with_a_battery_swap_between(tmp_path, sim_fleet):
    import json

    import numpy as np
    from _synthetic_flight import SHIFT, WPS, _missions_doc, _plan_doc

    from mission.replay.analysis import analyse_flight

    out = tmp_path / "out"
    out.mkdir()
    launches = {1: np.zeros(3), 2: SHIFT}
    wps = {1: WPS, 2: WPS + SHIFT}
    doc = _missions_doc([(d, launches[d], wps[d], {0, 2}) for d in (1, 2)])
    for d, drone in zip((1, 2), doc["drones"]):
        s2 = json.loads(json.dumps(drone["sorties"][0]))
        s2.update(index=2, plan_file=f"uav{d}_s2.plan")
        drone["sorties"].append(s2)
        for name in (f"uav{d}.plan", f"uav{d}_s2.plan"):
            (out / name).write_text(json.dumps(_plan_doc(launches[d], wps[d], {0, 2})))
    (out / "missions.json").write_text(json.dumps(doc))
    mission = load_fleet_mission(out)
    log_path = tmp_path / "sorties.mcap"
    swaps = []
    with sim_fleet(mission) as fleet:
        def swap(drone_id):
            swaps.append((drone_id, fleet.vehicles[drone_id - 1].battery_percent))
            fleet.vehicles[drone_id - 1].reset_battery()

        flight = FleetFlight(mission, [fleet.connection_url(i) for i in range(len(fleet))],
                             params=FlightParams(time_scale=SPEEDUP, sortie_timeout_s=60, land_timeout_s=30),
                             log_path=log_path, expect_sysids=True, battery_swap=swap)
        asyncio.run(flight.run())
        photos = [len(v.photos) for v in fleet.vehicles]
    assert flight.outcome == "completed"
    assert [d for d, _ in swaps] == [1, 2] and all(b < 100.0 for _, b in swaps)
    assert photos == [4, 4]  # 2 photos per sortie
    rep, _ = analyse_flight(log_path)
    for r in rep.drones:
        assert (r.waypoints_reached, r.waypoints_planned, r.photos_taken, r.photos_planned) == (6, 6, 4, 4)
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    assert {m.data["sortie"] for m in flog.drone(1, "mission")} == {1, 2}
    for d in (1, 2):  # the logged battery jumps back up between the sorties
        pct = [m.data["remaining_percent"] for m in flog.drone(d, "battery")]
        assert max(b - a for a, b in zip(pct[:-1], pct[1:])) > 2.0
    assert {"uav1.plan", "uav1_s2.plan", "uav2_s2.plan"} <= set(flog.attachments)
