"""Camera aim (issue 13, part A): the simulator's photo records against the plan.

Shared by the end-to-end flights (``flight/test_fly_e2e.py``, ``flight/test_fly_turtle.py``).
"""

from __future__ import annotations

import math

import pymap3d

from sim import SimFleet

#: At a wall photo the true camera bearing is within this of the plan's. The ROI aims the
#: camera from where the drone is: 0.5 m off the planned point at 20 m is 1.4 deg; measured
#: 0.00-0.05 deg on this scenario and the Turtle Tower (bench/aim_heading.py).
AIM_BEARING_TOL_DEG = 5.0
#: Every photo's true gimbal pitch is within this of the plan's (a roof photo planned at
#: -90 is aimed at -89, mission.paths.settle.ROI_STEEPEST_DEG).
AIM_PITCH_TOL_DEG = 5.0
#: Every photo is taken within this (m, 3D) of its planned waypoint.
PHOTO_POS_TOL_M = 3.0
#: A photo planned within this of the horizon is a wall photo (walls are planned at 0).
WALL_PITCH_DEG = 30.0


def _wrap180(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def check_camera_aim(mj: dict, sim_photos: list) -> str:
    """Every planned photo taken, where it was planned (position), wall photos' camera
    bearing and every photo's pitch as planned (simulator ground truth). ``sim_photos``: each vehicle's ``SimVehicle.photos``
    in drone order. Returns a one-line summary."""
    worst_bearing = worst_pitch = worst_pos = 0.0
    walls = 0
    for d, photos in zip(mj["drones"], sim_photos):
        planned = [w for s in d["sorties"] for w in s["waypoints"] if w["photo"]]
        assert len(photos) == len(planned), (d["id"], len(photos), len(planned))
        for k, (ph, w) in enumerate(zip(photos, planned)):
            pitch_err = abs(ph.gimbal_pitch_deg - w["gimbal_pitch_deg"])
            assert pitch_err <= AIM_PITCH_TOL_DEG, (d["id"], k, ph.gimbal_pitch_deg, w["gimbal_pitch_deg"])
            worst_pitch = max(worst_pitch, pitch_err)
            e, n, u = pymap3d.geodetic2enu(ph.lat, ph.lon, ph.alt, w["lat_deg"], w["lon_deg"], w["alt_amsl_m"])
            pos_err = math.dist((e, n, u), (0.0, 0.0, 0.0))
            assert pos_err <= PHOTO_POS_TOL_M, (d["id"], k, pos_err)
            worst_pos = max(worst_pos, pos_err)
            if abs(w["gimbal_pitch_deg"]) <= WALL_PITCH_DEG:
                err = abs(_wrap180(ph.heading_deg + ph.gimbal_yaw_deg - w["heading_deg"] - w["gimbal_yaw_deg"]))
                assert err <= AIM_BEARING_TOL_DEG, (d["id"], k, ph.heading_deg, w["heading_deg"])
                worst_bearing = max(worst_bearing, err)
                walls += 1
    assert walls > 0
    return (f"camera aim: {sum(len(p) for p in sim_photos)} photos, {walls} on walls, camera bearing within "
            f"{worst_bearing:.2f} deg, pitch within {worst_pitch:.2f} deg, position within {worst_pos:.2f} m of the plan")


class RecordingSimFleet(SimFleet):
    """The real SimFleet, kept for its ground truth (photos) after a CLI flight."""

    made: list[RecordingSimFleet] = []

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        RecordingSimFleet.made.append(self)


