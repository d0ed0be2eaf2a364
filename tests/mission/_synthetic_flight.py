"""A synthetic flight for the replay tests: OUT-like files (missions.json, uavN.plan,
model.ply) and an MCAP log written with the real writer, with a known ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pymap3d
import trimesh

from mission.telemetry.writer import FlightLogWriter

ORIGIN = (47.397742, 8.545594, 488.0)
T0 = 1_700_000_000 * 10**9
ALT = 10.0
# planned waypoints (ENU) of drone 1; drone 2 flies the same shape 10 m further east
WPS = np.array([[0.0, 10.0, ALT], [30.0, 10.0, ALT], [30.0, 30.0, ALT]])
SHIFT = np.array([10.0, 0.0, 0.0])
DEVIATION_M = 1.5  # drone 1 flies its second leg this far north of the plan


def _geo(p):
    lat, lon, alt = pymap3d.enu2geodetic(p[0], p[1], p[2], *ORIGIN)
    return float(lat), float(lon), float(alt)


def _plan_doc(launch, wps, photos_at):
    items = [{"type": "SimpleItem", "command": 22, "frame": 3, "autoContinue": True,
              "params": [0, 0, 0, None, *_geo(launch)[:2], ALT]}]
    for k, w in enumerate(wps):
        lat, lon, _ = _geo(w)
        items.append({"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
                      "params": [0, 2, 0, None, lat, lon, ALT]})
        if k in photos_at:
            items.append({"type": "SimpleItem", "command": 203, "frame": 2, "autoContinue": True,
                          "params": [0, 0, 0, 0, 1, 0, 0]})
    items.append({"type": "SimpleItem", "command": 20, "frame": 2, "autoContinue": True, "params": [0] * 7})
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl", "geoFence": {"version": 2, "polygons": [], "circles": []}, "rallyPoints": {"version": 2, "points": []},
            "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 5, "hoverSpeed": 5,
                        "plannedHomePosition": list(_geo(launch)), "items": items}}


def _missions_doc(drones):
    out = {"version": 1, "scenario": "synthetic", "autopilot": "ardupilot",
           "origin": {"lat_deg": ORIGIN[0], "lon_deg": ORIGIN[1], "alt_amsl_m": ORIGIN[2], "heading_deg": 0.0},
           "drones": [], "checks": {}}
    for did, launch, wps, photos_at in drones:
        lat, lon, alt = _geo(launch)
        wl = []
        for k, w in enumerate(wps):
            wlat, wlon, _ = _geo(w)
            wl.append({"x": w[0], "y": w[1], "z": w[2], "lat_deg": wlat, "lon_deg": wlon, "rel_alt_m": ALT,
                       "heading_deg": 0.0, "gimbal_pitch_deg": -30.0, "gimbal_yaw_deg": 0.0, "speed_m_s": 2.0,
                       "photo": k in photos_at, "viewpoint": k, "kind": "viewpoint",
                       "plan_seq": 1 + k + sum(1 for j in photos_at if j < k)})
        out["drones"].append({"id": did, "launch": {"x": launch[0], "y": launch[1], "z": 0.0, "lat_deg": lat,
                                                    "lon_deg": lon, "alt_amsl_m": alt},
                              "sorties": [{"index": 1, "plan_file": f"uav{did}.plan", "waypoints_file": f"uav{did}.waypoints",
                                           "flight_time_s": 60.0, "waypoints": wl}]})
    return out


def _track(launch, wps, *, deviate: bool):
    """Dense flown polyline: take-off, waypoints (leg 2 shifted north if deviate), back, land."""
    pts = [launch, launch + [0, 0, ALT]]
    for k, w in enumerate(wps):
        if deviate and k == 1:  # the middle of leg 1 is DEVIATION_M north of the plan
            pts.append((wps[0] + w) / 2 + [0, DEVIATION_M, 0])
        pts.append(w)
    pts += [launch + [0, 0, ALT], launch]
    out = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.linalg.norm(b - a) / 0.5))
        out += [a + (b - a) * (i / n) for i in range(1, n + 1)]
    return np.array(out)


def write_synthetic_flight(folder: Path, *, with_model: bool = True) -> dict:
    """Write OUT-like files (missions.json, uavN.plan, model.ply) and a flight log.
    Returns the ground truth."""
    folder.mkdir(parents=True, exist_ok=True)
    launches = {1: np.array([0.0, 0.0, 0.0]), 2: SHIFT.copy()}
    wps = {1: WPS, 2: WPS + SHIFT}
    photos_at = {0, 2}
    drones = [(d, launches[d], wps[d], photos_at) for d in (1, 2)]
    (folder / "missions.json").write_text(json.dumps(_missions_doc(drones)))
    for d in (1, 2):
        (folder / f"uav{d}.plan").write_text(json.dumps(_plan_doc(launches[d], wps[d], photos_at)))
    if with_model:
        box = trimesh.creation.box(extents=(4.0, 4.0, 8.0))
        box.apply_translation((15.0, 22.0, 4.0))
        box.export(folder / "model.ply")
    truth = {"tracks": {}, "flight_time_s": {}, "dist": {}}
    log_path = folder / "flight.mcap"
    with FlightLogWriter(log_path) as w:
        for name in ("missions.json", "uav1.plan", "uav2.plan"):
            w.attach_file(folder / name)
        if with_model:
            w.attach_file(folder / "model.ply")
        dt_ns = 250_000_000  # 2 m/s at 0.5 m per sample
        for d in (1, 2):
            tr = _track(launches[d], wps[d], deviate=(d == 1))
            truth["tracks"][d] = tr
            w.armed(d, T0, False, False)
            w.flight_mode(d, T0, "HOLD")
            t_air0 = t_air1 = None
            mission_on = False
            photographed = set()
            for i, p in enumerate(tr):
                t = T0 + (i + 4) * dt_ns
                up = p[2] > 0.05
                if up and t_air0 is None:
                    t_air0 = t
                    w.armed(d, t, True, True)
                if not up and t_air0 is not None and t_air1 is None and i > 5:
                    t_air1 = t
                    w.armed(d, t, True, False)
                if not mission_on and np.allclose(p, launches[d] + [0, 0, ALT]):
                    w.flight_mode(d, t, "MISSION")
                    mission_on = True
                lat, lon, alt = _geo(p)
                w.location(d, t, lat, lon, alt)
                w.battery(d, t, 16.0, 100.0 - i * 0.05)
                for k in sorted(photos_at - photographed):
                    if np.allclose(p, wps[d][k]):
                        w.gimbal(d, t, -30.5, 0.2)
                        w.photo(d, t, index=len(photographed), lat_deg=lat, lon_deg=lon, alt_amsl_m=alt,
                                relative_alt_m=ALT, gimbal_pitch_deg=-30.5, gimbal_yaw_deg=0.2)
                        photographed.add(k)
                if mission_on and np.allclose(p, wps[d][-1]):
                    w.flight_mode(d, t, "RETURN_TO_LAUNCH")
            truth["flight_time_s"][d] = (t_air1 - t_air0) / 1e9
            seg = np.linalg.norm(np.diff(tr, axis=0), axis=1)
            truth["dist"][d] = float(seg[(tr[1:, 2] > 0.05) & (tr[:-1, 2] > 0.05)].sum())
            truth.setdefault("battery", {})[d] = (len(tr) - 1) * 0.05
        w.event(T0, "INFO", "synthetic flight")
    truth["log"] = log_path
    return truth

