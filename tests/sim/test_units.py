"""The simulator's parts without MAVSDK: dynamics, battery, gimbal, settings, the
mission protocol driven by a bare pymavlink ground station, and mission semantics
stepped by hand (deterministic)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.battery import Battery
from sim.config import VehicleConfig
from sim.errors import ConfigError, SimError
from sim.fleet import SimFleet
from sim.gimbal import Gimbal
from sim.mission_item import MissionItem
from sim.personality import AUTOPILOTS, make_personality
from sim.pointmass import PointMass
from sim.vehicle import SimVehicle
from sim_testkit import next_base_port, offset

pytestmark = pytest.mark.timeout(30)


def fly(pm: PointMass, target, steps: int, dt: float = 0.05, **kw):
    args = dict(speed_m_s=5.0, climb_m_s=2.5, descent_m_s=1.5, accel_m_s2=2.5,
                max_speed_m_s=12.0)
    args.update(kw)
    peak_h = peak_up = peak_acc = 0.0
    for _ in range(steps):
        ve, vn, vu = pm.ve_m_s, pm.vn_m_s, pm.vu_m_s
        pm.step(dt, target, **args)
        peak_h = max(peak_h, pm.ground_speed_m_s())
        peak_up = max(peak_up, pm.vu_m_s)
        peak_acc = max(peak_acc, math.dist((ve, vn, vu), (pm.ve_m_s, pm.vn_m_s, pm.vu_m_s)) / dt)
    return peak_h, peak_up, peak_acc


def test_pointmass_respects_limits_and_arrives():
    pm = PointMass(u_m=10.0)
    peak_h, peak_up, peak_acc = fly(pm, (100.0, 0.0, 30.0), 1200)
    assert peak_h <= 5.0 + 1e-6 and peak_up <= 2.5 + 1e-6 and peak_acc <= 2.5 + 1e-6
    assert math.dist((pm.e_m, pm.n_m, pm.u_m), (100.0, 0.0, 30.0)) < 0.05


def test_pointmass_compensates_steady_wind():
    pm = PointMass(u_m=10.0)
    fly(pm, (0.0, 50.0, 10.0), 1200, wind_en_m_s=(3.0, 0.0))
    assert math.dist((pm.e_m, pm.n_m), (0.0, 50.0)) < 0.05


def _line_distance(p, a, b) -> float:
    """Distance of point p from the segment a-b (3D)."""
    p, a, b = (np.asarray(x, float) for x in (p, a, b))
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(a + t * ab - p))


def fly_leg(pm: PointMass, target, steps: int, dt: float = 0.05, **kw):
    """Fly ``steps`` steps toward ``target``; return the largest distance from the
    straight segment between the start and the target, and the peak horizontal speed,
    climb rate and descent rate."""
    args = dict(speed_m_s=5.0, climb_m_s=2.5, descent_m_s=1.5, accel_m_s2=2.5,
                max_speed_m_s=12.0)
    args.update(kw)
    start = (pm.e_m, pm.n_m, pm.u_m)
    dev = peak_h = peak_up = peak_dn = 0.0
    for _ in range(steps):
        pm.step(dt, target, **args)
        dev = max(dev, _line_distance((pm.e_m, pm.n_m, pm.u_m), start, target))
        peak_h = max(peak_h, pm.ground_speed_m_s())
        peak_up, peak_dn = max(peak_up, pm.vu_m_s), max(peak_dn, -pm.vu_m_s)
    return dev, peak_h, peak_up, peak_dn


@pytest.mark.parametrize(
    "start, target, wind",
    [((0.0, 0.0, 10.0), (40.0, 30.0, 40.0), (0.0, 0.0)),   # climbs 30 m over 50 m
     ((0.0, 0.0, 10.0), (8.0, 0.0, 40.0), (0.0, 0.0)),     # steep: the climb rate binds
     ((0.0, 0.0, 45.0), (-30.0, 20.0, 15.0), (0.0, 0.0)),  # descends 30 m over 36 m
     ((0.0, 0.0, 10.0), (40.0, 30.0, 40.0), (3.0, -2.0)),  # climbing in a steady wind
     ((0.0, 0.0, 10.0, 0.5, 0.0, 0.0), (0.0, 40.0, 30.0), (0.0, 0.0))],  # starts drifting across it
    ids=["climb", "steep-climb", "descent", "climb-in-wind", "moving-start"],
)
def test_pointmass_flies_the_straight_3d_line(start, target, wind):
    # AC_WPNav / PX4 fly the straight line between waypoints; a point mass whose
    # horizontal and vertical channels ran independently would fly a dog-leg, 4-14 m off
    # on these legs (the cross-track correction also brings a vehicle that starts with a
    # velocity across the line back to it)
    pm = PointMass(*start)
    dev, peak_h, peak_up, peak_dn = fly_leg(pm, target, 1600, wind_en_m_s=wind)
    assert dev <= 0.5
    assert math.dist((pm.e_m, pm.n_m, pm.u_m), target) < 0.05
    # the limits hold on the components of the 3D motion (wind compensated: ground speed)
    assert peak_h <= 5.0 + 1e-6 and peak_up <= 2.5 + 1e-6 and peak_dn <= 1.5 + 1e-6
    # and one of them binds: the leg is flown as fast as the limits allow
    assert max(peak_h / 5.0, peak_up / 2.5, peak_dn / 1.5) > 0.99


def test_pointmass_next_leg_starts_at_the_previous_waypoint():
    # a waypoint passed without stopping (within the 2 m acceptance radius): the next
    # leg is the line from that waypoint, not from where the vehicle happened to be
    pm = PointMass(u_m=10.0)
    a, b = (30.0, 0.0, 10.0), (30.0, 40.0, 30.0)
    args = dict(speed_m_s=5.0, climb_m_s=2.5, descent_m_s=1.5, accel_m_s2=2.5, max_speed_m_s=12.0)
    while math.dist((pm.e_m, pm.n_m, pm.u_m), a) > 2.0:
        pm.step(0.05, a, **args)
    assert pm.ground_speed_m_s() > 1.0  # still moving when the next leg starts
    late = []
    for _ in range(1600):
        pm.step(0.05, b, **args)
        if pm.n_m > 20.0:  # the second half of the leg: back on the line a-b
            late.append(_line_distance((pm.e_m, pm.n_m, pm.u_m), a, b))
    assert late and max(late) < 0.05
    assert math.dist((pm.e_m, pm.n_m, pm.u_m), b) < 0.05


def test_pointmass_descends_vertically_through_the_target_after_a_hold_nearby():
    # LAND after a hold 1 m from the landing point: it moves over the point and
    # descends vertically (not along a slant from the hold point to the ground)
    pm = PointMass(e_m=1.0, u_m=30.0)
    args = dict(speed_m_s=5.0, climb_m_s=2.5, descent_m_s=1.5, accel_m_s2=2.5, max_speed_m_s=12.0)
    for _ in range(20):
        pm.step(0.05, (1.0, 0.0, 30.0), **args)  # holding
    worst = 0.0
    for _ in range(800):
        pm.step(0.05, (0.0, 0.0, -10.0), **args)
        if pm.u_m < 25.0:
            worst = max(worst, math.hypot(pm.e_m, pm.n_m))
    assert pm.u_m == 0.0 and worst < 0.05


def test_pointmass_heading_turns_at_yaw_rate():
    pm = PointMass(u_m=10.0, heading_deg=0.0)
    pm.step(0.5, None, speed_m_s=5, climb_m_s=2, descent_m_s=1, accel_m_s2=2,
            max_speed_m_s=10, heading_target_deg=90.0, yaw_rate_deg_s=40.0)
    assert pm.heading_deg == pytest.approx(20.0)


def test_battery_drains_faster_when_fast_and_voltage_drops():
    slow, fast = Battery(), Battery()
    for _ in range(600):
        slow.step(1.0, airborne=True, armed=True, airspeed_m_s=0.0)
        fast.step(1.0, airborne=True, armed=True, airspeed_m_s=10.0)
    assert 100 > slow.percent > fast.percent > 0
    assert Battery().voltage_v > fast.voltage_v
    hover_s = Battery().capacity_mah * 3.6 / Battery().hover_current_a
    assert 1000 < hover_s < 1500  # about 20 minutes, like a 3DR Solo with a gimbal


def test_gimbal_slews_and_clamps():
    g = Gimbal(pitch_min_deg=-90, pitch_max_deg=30, rate_deg_s=60)
    g.command(-120.0, 45.0)
    assert g.target_pitch_deg == -90.0
    g.step(0.5, 0.0)
    assert g.pitch_deg == pytest.approx(-30.0) and g.yaw_deg == pytest.approx(30.0)
    for _ in range(10):
        g.step(0.5, 0.0)
    assert g.settled and g.pitch_deg == -90.0
    g.command(0.0, 90.0, yaw_lock=True)  # earth frame: follows the vehicle's heading
    for _ in range(10):
        g.step(0.5, 30.0)
    assert g.yaw_deg == pytest.approx(60.0)


@pytest.mark.parametrize("field, value", [
    ("autopilot", "inav"), ("speedup", 0.0), ("cruise_speed_m_s", 50.0),
    ("battery_start_percent", 120.0), ("gimbal_pitch_max_deg", -100.0),
    ("link_loss_action", "explode"), ("cells", 2.5), ("sim_dt_s", 0.0),
    ("speedup", 1001.0), ("tick_wall_s", 0.6), ("max_speed_m_s", -1.0),
    ("rtl_alt_m", -1.0), ("auto_disarm_wall_s", 0.0), ("wind_n_m_s", 31.0),
    ("gps_noise_m", float("nan")), ("cells", float("nan")), ("cells", True),
    ("gimbal_yaw_max_deg", -200.0), ("mission_max_retries", 0), ("speedup", "fast"),
])
def test_config_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field) as ei:
        VehicleConfig(**{field: value})
    assert ei.value.field == field and str(ei.value).startswith(f"{field} must be")


def test_config_error_names_the_field_the_range_and_the_value():
    with pytest.raises(ConfigError) as ei:
        VehicleConfig(speedup=0)
    assert str(ei.value) == "speedup must be in (0, 1000], got 0"
    assert (ei.value.field, ei.value.reason) == ("speedup", "must be in (0, 1000], got 0")
    # a simulator error, and a ValueError as before (fly-mission --sim catches ValueError)
    assert isinstance(ei.value, SimError) and isinstance(ei.value, ValueError)
    with pytest.raises(ConfigError) as ei:
        VehicleConfig(autopilot="inav")
    assert str(ei.value) == "autopilot must be one of 'ardupilot', 'px4', got 'inav'"


@pytest.mark.parametrize("kw, field", [
    ({"n": 0}, "n"), ({"n": 2.5}, "n"), ({"autopilot": "apm"}, "autopilot"),
    ({"drop": 1.5}, "drop"), ({"spacing_m": -1.0}, "spacing_m"),
    ({"base_port": 80}, "base_port"),
    ({"homes": [(0.0, 0.0, 0.0)], "n": 2}, "homes"),
    ({"homes": [(95.0, 0.0, 0.0)], "n": 1}, "homes[0].lat"),
    ({"homes": [(0.0, 0.0, 0.0), (0.0, 181.0, 0.0)], "n": 2}, "homes[1].lon"),
    ({"homes": [(0.0, 0.0, 9500.0)], "n": 1}, "homes[0].alt"),
    ({"speedup": 0.0}, "speedup"),
])
def test_fleet_rejects_bad_arguments(kw, field):
    kw.setdefault("base_port", next_base_port())
    with pytest.raises(ConfigError) as ei:
        SimFleet(**kw)
    assert ei.value.field == field and str(ei.value).startswith(f"{field} must")


def test_vehicle_rejects_a_bad_drop_probability():
    v = SimVehicle(1, home=(47.0, 8.0, 400.0), gcs_port=next_base_port(1))
    try:
        with pytest.raises(ConfigError, match=r"^drop down must be in \[0, 1\], got 1.5$"):
            v.set_drop(up=0.1, down=1.5)
        assert v._link.drop_up == 0.0  # nothing applied
        v.set_drop(up=0.25)
        assert (v._link.drop_up, v._link.drop_down) == (0.25, 0.0)
    finally:
        v.stop()


def test_autopilots_are_the_personalities():
    assert AUTOPILOTS == ("ardupilot", "px4")
    for name in AUTOPILOTS:
        assert make_personality(name).name == name
        assert VehicleConfig(autopilot=name).autopilot == name
    with pytest.raises(ConfigError, match="autopilot must be one of 'ardupilot', 'px4'"):
        make_personality("inav")


@pytest.mark.parametrize("field, value", [
    ("seq", -1), ("seq", 65536), ("frame", 256), ("command", 1.5), ("current", -1),
    ("autocontinue", 256), ("x", 2**31), ("y", -2**31 - 1), ("mission_type", 256),
])
def test_mission_item_rejects_what_mission_item_int_cannot_carry(field, value):
    kw = {"seq": 0, "frame": 3, "command": 16, field: value}
    with pytest.raises(ConfigError, match=f"^mission item {field} must be"):
        MissionItem(**kw)


def test_mission_item_from_a_mission_item_int_message():
    mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    msg = mav.mission_item_int_encode(1, 1, 7, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0,
                                      1, 2.0, 0.5, 0.0, float("nan"), 470000000, -80000000,
                                      12.5, mavlink.MAV_MISSION_TYPE_MISSION)
    parsed = mavlink.MAVLink(None).parse_buffer(msg.pack(mav))[0]
    it = MissionItem.from_msg(parsed)
    assert (it.seq, it.frame, it.command, it.current, it.autocontinue) == (7, 6, 16, 0, 1)
    assert (it.param1, it.param2, it.param3) == (2.0, 0.5, 0.0) and math.isnan(it.param4)
    assert (it.x, it.y, it.z, it.mission_type) == (470000000, -80000000, 12.5, 0)


# --- the mission protocol, vehicle side, against a bare pymavlink ground station ----
class BareGcs:
    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.peer = None

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256

    def collect(self, seconds: float, types: set[str]) -> list:
        out, t_end = [], time.monotonic() + seconds
        while time.monotonic() < t_end:
            try:
                data, self.peer = self.sock.recvfrom(4096)
            except socket.timeout:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() in types:
                    out.append(m)
        return out

    def close(self) -> None:
        self.sock.close()


def test_vehicle_drives_upload_retries_and_repeats_its_ack():
    port = next_base_port(1)
    gcs = BareGcs(port)
    v = SimVehicle(1, home=(47.0, 8.0, 400.0), gcs_port=port,
                   config=VehicleConfig(autopilot="px4")).start()
    try:
        gcs.collect(0.3, set())  # learn the vehicle's address from its heartbeats
        gcs.send(gcs.mav.mission_count_encode(1, 1, 3, 0))
        reqs = gcs.collect(0.8, {"MISSION_REQUEST_INT"})
        assert len(reqs) >= 3 and {r.seq for r in reqs} == {0}  # re-requested on silence
        for seq in range(3):
            gcs.send(gcs.mav.mission_item_int_encode(1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0,
                                                     470000000 + seq, 80000000, 10.0, 0))
            time.sleep(0.02)
        acks = gcs.collect(0.6, {"MISSION_ACK"})
        assert len(acks) == 3 and all(a.type == 0 for a in acks)  # ACK + 2 repeats
        gcs.send(gcs.mav.mission_item_int_encode(1, 1, 2, 3, 16, 0, 1, 0, 0, 0, 0,
                                                 470000002, 80000000, 10.0, 0))
        assert len(gcs.collect(0.3, {"MISSION_ACK"})) == 1  # last item again: ACK again
        assert [it.x for it in v.mission_items] == [470000000, 470000001, 470000002]
        assert all(type(it) is MissionItem for it in v.mission_items)  # sim's own items
    finally:
        v.stop()
        gcs.close()


def test_vehicle_gives_up_a_silent_upload_and_keeps_its_mission():
    port = next_base_port(1)
    gcs = BareGcs(port)
    cfg = VehicleConfig(mission_retry_wall_s=0.05, mission_max_retries=4)
    v = SimVehicle(1, home=(47.0, 8.0, 400.0), gcs_port=port, config=cfg).start()
    try:
        gcs.collect(0.2, set())
        gcs.send(gcs.mav.mission_count_encode(1, 1, 5, 0))
        acks = gcs.collect(0.8, {"MISSION_ACK"})  # 5 x 0.05 s of silence
        assert [a.type for a in acks] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
        assert v.mission_items == []
    finally:
        v.stop()
        gcs.close()


# --- mission semantics, stepped by hand ----------------------------------------------
def stepped_vehicle(autopilot: str, items, **cfg) -> SimVehicle:
    v = SimVehicle(1, home=(47.0, 8.0, 400.0), gcs_port=next_base_port(1),
                   config=VehicleConfig(autopilot=autopilot, **cfg),
                   rng=np.random.default_rng(3))
    v.store.lists[0] = list(items)
    v._on_list_changed(0)
    return v


def run_mission(v: SimVehicle, max_sim_s: float = 600.0) -> None:
    assert v.arm() == mavlink.MAV_RESULT_ACCEPTED
    assert v.set_mode("AUTO") == mavlink.MAV_RESULT_ACCEPTED
    t = 0.0
    while t < max_sim_s and not (v.executor.complete and not v.armed):
        v._step(0.05)
        v.sim_time_s += 0.05
        t += 0.05
    v.stop()


def apm_items(home, *, photo_after: bool):
    """ArduPilot: home, takeoff, then [yaw, mount] WP1 [photo] ... RTL."""
    items = [MissionItem(0, 0, 16, x=int(home[0] * 1e7), y=int(home[1] * 1e7), z=home[2]),
             MissionItem(1, 3, 22, z=10.0)]
    for k, (north, heading, pitch) in enumerate([(30.0, 90.0, -30.0), (60.0, 200.0, -60.0)]):
        lat, lon = offset(home, north, 0.0)
        seq = len(items)
        pre = [MissionItem(seq, 2, 115, param1=heading, param3=1),
               MissionItem(seq + 1, 2, 205, param1=pitch)]
        wp = MissionItem(seq + 2, 3, 16, param1=1.0, x=int(lat * 1e7), y=int(lon * 1e7), z=12.0)
        if photo_after:
            items += pre + [wp]
            items.append(MissionItem(len(items), 2, 203, param1=0.0, x=1))  # p5 (x) = shoot
        else:  # the photo before the waypoint: taken when the previous leg ends
            items.append(MissionItem(len(items), 2, 203, x=1))
            items += [MissionItem(len(items), 2, 115, param1=heading, param3=1),
                      MissionItem(len(items) + 1, 2, 205, param1=pitch)]
            items.append(MissionItem(len(items), 3, 16, param1=1.0, x=int(lat * 1e7),
                                  y=int(lon * 1e7), z=12.0))
    items.append(MissionItem(len(items), 3, 20))
    return [MissionItem(i, it.frame, it.command, param1=it.param1, param2=it.param2,
                     param3=it.param3, param4=it.param4, x=it.x, y=it.y, z=it.z)
            for i, it in enumerate(items)]


def test_ardupilot_photo_after_waypoint_is_taken_on_it_turned_and_aimed():
    home = (47.0, 8.0, 400.0)
    v = stepped_vehicle("ardupilot", apm_items(home, photo_after=True))
    run_mission(v)
    photos = v.photos
    assert len(photos) == 2
    for ph, (north, heading, pitch) in zip(photos, [(30.0, 90.0, -30.0), (60.0, 200.0, -60.0)]):
        assert (ph.lat - home[0]) * 111_320 == pytest.approx(north, abs=0.5)
        assert ph.heading_deg == pytest.approx(heading, abs=2.0)
        assert ph.gimbal_pitch_deg == pytest.approx(pitch, abs=0.5)
        assert ph.rel_alt == pytest.approx(12.0, abs=0.3)
    assert v.landed and not v.armed


def test_ardupilot_do_items_run_when_the_previous_nav_item_completes():
    """A DO_DIGICAM_CONTROL placed *before* waypoint N fires when N-1 completes (AP_Mission)."""
    home = (47.0, 8.0, 400.0)
    v = stepped_vehicle("ardupilot", apm_items(home, photo_after=False))
    run_mission(v)
    photos = v.photos
    assert len(photos) == 2
    assert photos[0].rel_alt == pytest.approx(10.0, abs=0.4)  # right after the takeoff
    assert (photos[1].lat - home[0]) * 111_320 == pytest.approx(30.0, abs=0.5)


def test_same_seed_same_flight():
    home = (47.0, 8.0, 400.0)
    runs = []
    for _ in range(2):
        v = stepped_vehicle("ardupilot", apm_items(home, photo_after=True), wind_e_m_s=2.0)
        run_mission(v)
        runs.append([(p.time_s, p.lat, p.lon, p.heading_deg) for p in v.photos])
    assert runs[0] == runs[1] and len(runs[0]) == 2


def test_crash_silences_the_vehicle():
    with SimFleet(n=1, base_port=next_base_port(1), speedup=5.0) as fleet:
        v = fleet.vehicles[0]
        time.sleep(0.3)
        v.crash()
        time.sleep(0.1)
        sent = v.link_stats["sent"]
        time.sleep(0.5)
        assert v.link_stats["sent"] == sent and sent > 0
