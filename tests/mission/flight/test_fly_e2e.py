"""End to end: the default scenario planned (plan-mission), flown on four simulated
vehicles with time warp (real MAVSDK, real simulator, UDP loopback), logged to MCAP and
replayed. Once on ArduCopter through the Python API (to compare with the simulator's
ground truth), once on PX4 through the ``fly-mission`` and ``replay-flight`` CLIs (the
real simulator fleet recorded by a subclass, for its ground truth).

Camera aim (issue 13): every planned photo is taken, and at every wall photo the camera
bearing (vehicle heading + gimbal yaw, from the simulator's photo records) is within
``_camera_aim.AIM_BEARING_TOL_DEG`` of the plan's, the gimbal pitch within
``AIM_PITCH_TOL_DEG`` at every photo (``_camera_aim.check_camera_aim``). The log's
attitude against the simulator's truth (every attitude sample, every pose, every photo:
``check_logged_attitude``; the ArduCopter photo records come from CAMERA_FEEDBACK, the
PX4 ones from CAMERA_IMAGE_CAPTURED, as the firmware sends them) and the flown coverage
of ``replay-flight`` against the plan's estimate (``check_flown_coverage``).
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from _camera_aim import RecordingSimFleet, check_camera_aim

from mission.cli.fly import main as fly_main
from mission.cli.plan import main as plan_main
from mission.cli.replay import main as replay_main
from mission.flight import simulated
from mission.flight.fleet_flight import FleetFlight
from mission.flight.fleet_mission import load_fleet_mission
from mission.flight.params import FlightParams
from mission.flight.simulated import SimulatedFleet
from mission.replay.analysis import analyse_flight
from mission.telemetry.attitude import heading_deg_from_enu, wrap180
from mission.telemetry.reader import read_flight_log, validate_flight_log

SPEEDUP = 20.0
GIMBAL_TOL_DEG = 2.0
# The simulator flies every leg along the straight 3D line between waypoints (as
# AC_WPNav and PX4 do). What remains off the planned polyline is the turn at waypoints
# passed without stopping: the next leg starts at the 2 m acceptance radius with the
# drone still moving at ~3 m/s, and it swings out by up to v^2 / 2a = 2 m before the
# cross-track correction has it back on the line. Measured on this scenario in four
# flights (two per autopilot): 0.7-1.7 m 3D in MISSION mode, the same top view over all
# in-air samples (the simulator's old independent horizontal/vertical channels flew
# climbing legs as dog-legs: 2.3-3.5 m 3D, and needed 8 m here). 3 m leaves ~1.3 m for
# a loaded host (a late tick is a late turn).
DEVIATION_3D_TOL_M = 3.0
HORIZONTAL_TOL_M = 3.0
# Separation: at least the plan's own minimum (missions.json checks.separation
# .min_separation_m; the 6 m launch spacing in this scenario) less this tolerance.
# Measured: 5.99 m in all four flights (the 0.01 m is the 1e-7 deg rounding of the logged
# positions). The plan assumes "same index, same moment"; in flight the fleet's
# waypoint sync lets drones drift up to ~3 s apart (it pauses only a drone two
# waypoints behind), and this plan has legs where one drone starts 3.5 m from where
# another's leg on the same line ends, so a few seconds more skew than measured would
# show as lost separation, not as a tracking error. 0.5 m is the margin for that skew
# on a loaded host; the required 5 m is never at risk at this tolerance.
SEPARATION_TOL_M = 0.5
# The telemetry log has gaps (a loaded host stalls the whole process for ~0.2 s wall,
# i.e. ~4 s simulated at SPEEDUP 20): the separation is measured only where both
# drones' positions were sampled (no interpolation across a gap longer than this).
SEPARATION_MAX_GAP_S = 1.0


def measured_separation(tracks: dict, *, max_gap_s: float = SEPARATION_MAX_GAP_S,
                        grid_dt_s: float = 0.1) -> tuple[float, tuple[int, int] | None]:
    """Smallest distance between two drones both in the air, on a common time grid,
    counting only grid times where each drone's bracketing position samples are at most
    ``max_gap_s`` apart (a straight chord over a gap of several simulated seconds can
    invent a close approach: 4.7 m was seen where the sampled tracks never came closer
    than 5.9 m). mission.replay.analysis applies the same rule (SEPARATION_MAX_GAP_S) on a 0.5 s
    grid; this is the 0.1 s cross-check, written independently of it."""
    best, pair = math.inf, None
    ids = sorted(tracks)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            ta, tb = tracks[a], tracks[b]
            if len(ta["t"]) < 2 or len(tb["t"]) < 2:
                continue
            lo, hi = max(ta["t"][0], tb["t"][0]), min(ta["t"][-1], tb["t"][-1])
            grid = np.arange(lo, hi, int(grid_dt_s * 1e9), dtype=np.int64)
            ok = np.ones(len(grid), dtype=bool)
            pos = []
            for tr in (ta, tb):
                j = np.clip(np.searchsorted(tr["t"], grid), 1, len(tr["t"]) - 1)
                ok &= (tr["t"][j] - tr["t"][j - 1]) <= max_gap_s * 1e9
                ok &= np.interp(grid, tr["t"], tr["in_air"].astype(float)) > 0.99
                pos.append(np.stack([np.interp(grid, tr["t"], tr["enu"][:, c]) for c in range(3)], 1))
            if ok.any():
                d = float(np.linalg.norm(pos[0] - pos[1], axis=1)[ok].min())
                if d < best:
                    best, pair = d, (a, b)
    return best, pair


def departure_skew_s(flog, planned) -> float:
    """Largest spread, over the waypoints, of the log times at which the drones left the
    same waypoint (the autopilot's mission progress moved past its seq). The plan has
    every drone leave waypoint k at the same planned time (mission.paths.sorties: "same index,
    same moment"; sync holds equalise the arrivals), so this is the fleet's skew in
    flight seconds, measured from the log independently of fleet_flight's estimate. The
    last waypoint (landing) is left out: the plan lets the drones land at their own pace."""
    left: dict[tuple[int, int], list[int]] = {}
    for p in planned:
        msgs = flog.drone(p.drone_id, "mission")
        for s in p.sorties:
            for j, seq in enumerate(s.seqs[:-1]):  # the landing is not synchronised
                t = next((m.log_time_ns for m in msgs
                          if m.data.get("sortie", 1) == s.index and m.data.get("current", -1) > seq), None)
                if t is not None:
                    left.setdefault((s.index, j), []).append(t)
    spreads = [(max(v) - min(v)) / 1e9 for v in left.values() if len(v) == len(planned)]
    return max(spreads) if spreads else math.nan


# --- issue 13 part C: the attitude in the log, the flown coverage ----------------------
#: The logged heading (attitude samples, poses, the pose at each photo) against the
#: simulator's true heading at the same instant of the autopilot's clock.
POSE_HEADING_TOL_DEG = 5.0
#: A photo record's camera attitude against the simulator's photo record, by the
#: message it came from: PX4's CAMERA_IMAGE_CAPTURED carries the camera's float32
#: quaternion (~1e-5 deg); ArduPilot's CAMERA_FEEDBACK the vehicle's yaw, the camera's
#: pitch being the gimbal status before the shot (measured: 0.018 deg at most over the
#: 56 photos of this flight; mission.flight.camera_capture).
PHOTO_ATTITUDE_TOL_DEG = {"camera_image_captured": 0.01, "camera_feedback": 0.5}
#: The photo message of each autopilot (sim.personality).
PHOTO_SOURCE = {"ardupilot": "camera_feedback", "px4": "camera_image_captured"}
#: replay-flight's flown coverage against the plan's estimate, percentage points.
FLOWN_COVERAGE_TOL_POINTS = 2.0
#: Autopilots whose flown coverage is known not to reach the plan's estimate yet, and
#: why. The check then asserts the gap is still there (so that the entry is removed,
#: and the 2-point assert applies, as soon as the fix lands): not a silent xfail.
KNOWN_COVERAGE_GAP: dict[str, str] = {}


def _truth_at(times_s: np.ndarray, samples, t_s: float):
    """The simulator's truth sample at the autopilot's time ``t_s`` (time_boot_ms is
    the simulated time truncated to ms: the nearest sample within 2 ms)."""
    j = int(np.clip(np.searchsorted(times_s, t_s), 1, len(times_s) - 1))
    j = j if abs(times_s[j] - t_s) < abs(times_s[j - 1] - t_s) else j - 1
    assert abs(times_s[j] - t_s) <= 0.002, f"no truth sample at {t_s:.3f} s (nearest {times_s[j]:.3f} s)"
    return samples[j]


def check_logged_attitude(flog, truth: list, sim_photos: list, autopilot: str) -> str:
    """The log's attitude against the simulator's truth, drone by drone (drone i is
    simulated vehicle i): every ``/uavN/attitude`` sample at its autopilot time, every
    ``/uavN/pose`` after the first sample (the latest sample's autopilot time: the pose
    carries it), the last pose before every shot against the simulator's photo record
    (the drones hold still before a shot), and each photo record's camera attitude
    against the simulator's. Returns a summary line."""
    worst = {"attitude": 0.0, "pose": 0.0, "pose_at_photo": 0.0, "photo": 0.0}
    sources: dict[str, int] = {}
    for i, d in enumerate(flog.drone_ids()):
        samples = truth[i]
        times = np.array([s.time_s for s in samples])
        att = flog.drone(d, "attitude")
        assert att, f"uav{d}: no attitude in the log"
        for m in att:
            sources[m.data["source"]] = sources.get(m.data["source"], 0) + 1
        timed = [m for m in att if m.data["vehicle_time_s"] is not None]
        assert len(timed) >= 0.95 * len(att), f"uav{d}: attitude without the autopilot's time"
        true_h = np.array([_truth_at(times, samples, m.data["vehicle_time_s"]).heading_deg for m in timed])
        err = np.abs(wrap180(np.array([m.data["heading_deg"] for m in timed]) - true_h))
        assert err.max() <= POSE_HEADING_TOL_DEG, (d, float(err.max()))
        worst["attitude"] = max(worst["attitude"], float(err.max()))
        # every pose carries the latest attitude sample: its heading is the truth then
        att_t = np.array([m.log_time_ns for m in timed])
        poses = [m for m in flog.drone(d, "pose") if m.log_time_ns >= att_t[0]]
        assert len(poses) > 0.5 * len(flog.drone(d, "pose")), f"uav{d}: most poses before any attitude"
        pose_h = heading_deg_from_enu(np.array([[m.data["pose"]["orientation"][k] for k in "wxyz"] for m in poses]))
        k = np.searchsorted(att_t, [m.log_time_ns for m in poses], side="right") - 1
        perr = np.abs(wrap180(pose_h - true_h[k]))
        assert perr.max() <= POSE_HEADING_TOL_DEG, (d, float(perr.max()))
        worst["pose"] = max(worst["pose"], float(perr.max()))
        # the photos: the last pose before each shot (of the latest attitude sample at or
        # before the shot's autopilot time), and the camera attitude recorded
        photos = flog.drone(d, "photo")
        assert len(photos) == len(sim_photos[i])
        pose_vt = np.array([timed[j].data["vehicle_time_s"] for j in k])
        for m, ph in zip(photos, sim_photos[i]):
            j = int(np.searchsorted(pose_vt, ph.time_s + 0.002, side="right")) - 1
            e = abs(float(wrap180(pose_h[j] - ph.heading_deg)))
            assert e <= POSE_HEADING_TOL_DEG, (d, m.data["index"], e)
            worst["pose_at_photo"] = max(worst["pose_at_photo"], e)
            r = m.data
            assert r["source"] == PHOTO_SOURCE[autopilot], (d, r)
            assert r["vehicle_time_s"] == pytest.approx(ph.time_s, abs=0.002)
            if r["source"] == "camera_image_captured":
                assert r["camera_q_ned"] == pytest.approx(ph.camera_q_wxyz, abs=1e-5)
            e = max(abs(float(wrap180(r["camera_heading_deg"] - ph.bearing_deg))),
                    abs(r["camera_pitch_deg"] - ph.gimbal_pitch_deg), abs(r["camera_roll_deg"]))
            assert e <= PHOTO_ATTITUDE_TOL_DEG[r["source"]], (d, r["index"], e)
            worst["photo"] = max(worst["photo"], e)
    return ("logged heading vs truth, max: attitude {attitude:.3f}, pose {pose:.3f}, pose at photo "
            "{pose_at_photo:.3f} deg; photo attitude ({src}) {photo:.4f} deg; sources ".format(
                src=PHOTO_SOURCE[autopilot], **worst)
            + ", ".join(f"{k} {v}" for k, v in sorted(sources.items())))


def check_flown_coverage(rep, autopilot: str) -> str:
    """replay-flight's flown coverage against the plan's estimate (both in the report):
    within FLOWN_COVERAGE_TOL_POINTS, or, for an autopilot of KNOWN_COVERAGE_GAP, still
    short of it (the gap is reported). Returns a summary line."""
    c = rep.coverage
    assert c is not None and c["available"], c
    assert c["photos"] == c["photos_with_attitude"] == sum(r.photos_taken for r in rep.drones)
    assert c["planned"] is not None
    flown, planned = c["flown"]["overall"], c["planned"]["overall"]
    gap = 100.0 * (flown - planned)
    line = (f"flown coverage {100 * flown:.1f} % vs planned {100 * planned:.1f} % ({gap:+.1f} points; walls "
            f"{100 * c['flown']['vertical']:.1f} vs {100 * c['planned']['vertical']:.1f} %), axis hits "
            f"{c['axis_hits']}/{c['photos_with_attitude']}, median incidence "
            f"{c['incidence_deg']['median'] if c['incidence_deg'] else '-'} deg")
    reason = KNOWN_COVERAGE_GAP.get(autopilot)
    if reason is None:
        assert abs(gap) <= FLOWN_COVERAGE_TOL_POINTS, line
        return line
    assert gap < -FLOWN_COVERAGE_TOL_POINTS, (
        f"the {autopilot} flown coverage now matches the plan ({line}): remove KNOWN_COVERAGE_GAP[{autopilot!r}]")
    return f"{line}; NOT within {FLOWN_COVERAGE_TOL_POINTS:g} points, known: {reason}"


@pytest.fixture(scope="module")
def ardupilot_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plan_ardupilot") / "out"
    assert plan_main(["-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def px4_out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plan_px4")
    scenario = d / "small_tower_px4.yaml"
    scenario.write_text("name: small_tower_px4\nmodel:\n  procedural: small_tower\nvehicle:\n  autopilot: px4\n")
    out = d / "out"
    assert plan_main([str(scenario), "-o", str(out)]) == 0
    return out


def _horizontal_deviation(extra, drone_id: int) -> float:
    """Largest horizontal distance of the in-air samples flown towards a waypoint from the
    planned legs (top view)."""
    from mission.replay.geometry import point_polyline_distance

    tr = extra["tracks"][drone_id]
    p = next(p for p in extra["planned"] if p.drone_id == drone_id)
    poly = np.vstack([p.launch_enu] + [s.enu for s in p.sorties])
    pts = tr["enu"][tr["in_air"]]
    flat = lambda a: np.column_stack([a[:, 0], a[:, 1], np.zeros(len(a))])  # noqa: E731
    return float(point_polyline_distance(flat(pts), flat(poly)).max())


def _check_report(rep, extra, mj: dict, flog) -> str:
    """Check a flight report against missions.json; return a one-line summary."""
    assert not rep.truncated
    by = {r.drone_id: r for r in rep.drones}
    assert sorted(by) == [d["id"] for d in mj["drones"]]
    for d in mj["drones"]:
        r = by[d["id"]]
        n_wp = sum(len(s["waypoints"]) for s in d["sorties"])
        n_photo = sum(1 for s in d["sorties"] for w in s["waypoints"] if w["photo"])
        assert r.waypoints_planned == n_wp and r.waypoints_reached == n_wp, (d["id"], r.missed_waypoints)
        assert r.photos_planned == n_photo and r.photos_taken == n_photo
        assert r.max_gimbal_error_deg is not None and r.max_gimbal_error_deg <= GIMBAL_TOL_DEG
        assert r.max_deviation_m is not None and r.max_deviation_m <= DEVIATION_3D_TOL_M
        assert _horizontal_deviation(extra, d["id"]) <= HORIZONTAL_TOL_M
        assert r.flight_time_s > 0.5 * d["sorties"][0]["flight_time_s"]
        assert r.battery_used_percent is not None and r.battery_used_percent > 0
    sep = mj["checks"]["separation"]
    assert sep["min_separation_m"] >= sep["required_m"]
    flown, pair = measured_separation(extra["tracks"])
    assert flown >= sep["min_separation_m"] - SEPARATION_TOL_M, (flown, pair)
    devs = [r.max_deviation_m for r in rep.drones]
    skew = departure_skew_s(flog, extra["planned"])
    gaps = [r.max_telemetry_gap_s or 0.0 for r in rep.drones]
    return (f"max deviation {max(devs):.2f} m (per drone {', '.join(f'{x:.2f}' for x in devs)}), "
            f"separation {flown:.2f} m sampled (uav{pair[0]}-uav{pair[1]}), {rep.min_separation_m:.2f} m replay "
            f"({rep.separation_excluded_s:.1f} s not measured, largest telemetry gap {max(gaps):.1f} s), "
            f"{sep['min_separation_m']:.2f} m planned; max waypoint departure skew {skew:.2f} s")


@pytest.mark.timeout(120)
def test_default_scenario_on_four_arducopters(ardupilot_out, tmp_path, capsys, udp_base_port):
    mission = load_fleet_mission(ardupilot_out)
    mj = json.loads((ardupilot_out / "missions.json").read_text())
    log_path = tmp_path / "flight.mcap"
    t0 = time.monotonic()
    # the simulated vehicles fly the plan's vehicle envelope, as with fly-mission --sim
    with SimulatedFleet(mission, speedup=SPEEDUP, base_port=udp_base_port(4), seed=0) as fleet:
        assert fleet.config.autopilot == "ardupilot"
        flight = FleetFlight(mission, fleet.urls,
                             params=FlightParams(time_scale=SPEEDUP, sortie_timeout_s=90, land_timeout_s=30),
                             log_path=log_path, expect_sysids=True, battery_swap=fleet.battery_swap)
        asyncio.run(flight.run())
        sim_photos = [list(v.photos) for v in fleet.vehicles]
        sim_truth = [v.truth.samples() for v in fleet.vehicles]
        landed = [v.landed for v in fleet.vehicles]
    wall_s = time.monotonic() - t0
    assert flight.outcome == "completed"
    assert all(landed)

    aim = check_camera_aim(mj, sim_photos)
    # the simulator's ground truth: a photo at every photo waypoint (its position checked by
    # check_camera_aim), gimbal as planned
    for d, photos in zip(mj["drones"], sim_photos):
        planned = [w for s in d["sorties"] for w in s["waypoints"] if w["photo"]]
        assert len(photos) == len(planned)
        for ph, w in zip(photos, planned):
            assert abs(ph.gimbal_pitch_deg - w["gimbal_pitch_deg"]) <= GIMBAL_TOL_DEG
            assert abs((ph.gimbal_yaw_deg - w["gimbal_yaw_deg"] + 180) % 360 - 180) <= GIMBAL_TOL_DEG

    # the log: every schema valid JSON Schema, every message valid against it
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    assert {"missions.json", "uav1.plan", "model.ply"} <= set(flog.attachments)

    rep, extra = analyse_flight(flog, plan_dir=ardupilot_out)
    summary = _check_report(rep, extra, mj, flog)
    attitude = check_logged_attitude(flog, sim_truth, sim_photos, "ardupilot")
    coverage = check_flown_coverage(rep, "ardupilot")
    assert replay_main([str(log_path), "--plan", str(ardupilot_out)]) == 0
    table = capsys.readouterr().out
    with capsys.disabled():
        print(f"\n[e2e ardupilot] fly (connect to landed, logged) wall time: {wall_s:.1f} s at speedup {SPEEDUP:g}\n"
              f"{summary}\n{aim}\n{attitude}\n{coverage}\n{table}")


@pytest.mark.timeout(120)
def test_default_scenario_on_four_px4_through_the_clis(px4_out, tmp_path, capsys, udp_base_port, monkeypatch):
    log_path = tmp_path / "px4.mcap"
    png = tmp_path / "px4.png"
    RecordingSimFleet.made.clear()
    monkeypatch.setattr(simulated, "SimFleet", RecordingSimFleet)
    t0 = time.monotonic()
    rc = fly_main([str(px4_out), "--sim", "--speedup", f"{SPEEDUP:g}", "--base-port", str(udp_base_port(4)),
                   "--log", str(log_path), "--no-live"])
    wall_s = time.monotonic() - t0
    assert rc == 0
    assert "flight completed" in capsys.readouterr().out
    assert replay_main([str(log_path), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert png.stat().st_size > 10_000
    mj = json.loads((px4_out / "missions.json").read_text())
    assert mj["autopilot"] == "px4"
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    rep, extra = analyse_flight(flog)  # the plan attached to the log
    assert rep.to_dict() == out
    summary = _check_report(rep, extra, mj, flog)
    (fleet,) = RecordingSimFleet.made
    photos = [list(v.photos) for v in fleet.vehicles]
    aim = check_camera_aim(mj, photos)
    attitude = check_logged_attitude(flog, [v.truth.samples() for v in fleet.vehicles], photos, "px4")
    coverage = check_flown_coverage(rep, "px4")
    assert out["coverage"] == rep.to_dict()["coverage"]
    with capsys.disabled():
        print(f"\n[e2e px4] fly-mission wall time: {wall_s:.1f} s at speedup {SPEEDUP:g}\n{summary}\n{aim}\n"
              f"{attitude}\n{coverage}")
