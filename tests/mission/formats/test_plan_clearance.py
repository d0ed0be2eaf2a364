"""The export's own clearance check reads the .plan items as the autopilots fly them."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mission.config.origin import GeoOrigin
from mission.formats.plan_clearance import check_plan_files, plan_legs, violation_lines
from mission.formats.plan_file import dumps_plan
from mission.formats.plan_items import (
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    Plan,
    PlanItem,
)
from mission.paths.checks import SurfaceIndex
from mission.paths.geodetic import model_to_geodetic

ORIGIN = GeoOrigin(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0, heading_deg=30.0)
TAKEOFF, WAYPOINT, LAND, PHOTO = 22, 16, 21, 2000


def _plan(points_m: np.ndarray, commands: list[int], *, firmware: int = 3, photo_after: tuple[int, ...] = ()) -> Plan:
    """A plan whose home is ``points_m[0]`` and whose i-th navigation item goes to ``points_m[i + 1]``."""
    lat, lon, alt = model_to_geodetic(points_m, ORIGIN)
    items = []
    for k, cmd in enumerate(commands):
        w = k + 1
        items.append(PlanItem(seq=len(items), frame=FRAME_GLOBAL_RELATIVE_ALT, command=cmd,
                              x=int(round(lat[w] * 1e7)), y=int(round(lon[w] * 1e7)), z=float(alt[w] - alt[0])))
        if k in photo_after:
            items.append(PlanItem(seq=len(items), frame=FRAME_MISSION, command=PHOTO, param3=1.0))
    return Plan(items=tuple(items), home=(float(lat[0]), float(lon[0]), float(alt[0])), firmware_type=firmware)


def test_legs_as_the_autopilots_fly_them():
    pts = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 10.0], [40.0, 0.0, 30.0], [40.0, 30.0, 30.0], [5.0, 5.0, 0.0]])
    plan = _plan(pts, [TAKEOFF, WAYPOINT, WAYPOINT, LAND], photo_after=(1, 2))
    legs = plan_legs(plan, ORIGIN, name="uav2_s3.plan")
    assert (legs.drone, legs.sortie) == (2, 3)
    # ArduCopter's take-off climbs above the current position (its lat/lon ignored), a
    # NAV_LAND flies to its position at the current altitude, then descends
    want = np.array([[0, 0, 0], [0, 0, 10], [40, 0, 30], [40, 30, 30], [5, 5, 30], [5, 5, 0]], float)
    np.testing.assert_allclose(legs.points_m, want, atol=0.02)
    assert legs.kinds == ("launch", "takeoff", "photo", "photo", "to-land", "land")
    assert legs.phases() == ["approach", "approach", "inspection", "return", "return"]
    assert legs.nav.tolist() == [0, 1, 2, 3, 4, 4]
    # PX4 climbs at the launch point, then flies to the take-off item's position
    px4 = plan_legs(_plan(pts, [TAKEOFF, WAYPOINT, WAYPOINT, LAND], firmware=12), ORIGIN)
    np.testing.assert_allclose(px4.points_m[1:3], [[0, 0, 10], [3, 0, 10]], atol=0.02)


def test_a_leg_through_the_structure_is_a_violation_with_its_phase():
    box = trimesh.creation.box(extents=(10.0, 10.0, 20.0)).apply_translation([20.0, 0.0, 10.0])
    surface = SurfaceIndex(box, 0.5, rng=np.random.default_rng(0))
    # take-off, a photo at (5, 0), a photo at (35, 0) behind the box, back round it
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 12.0], [5.0, 0.0, 12.0], [35.0, 0.0, 12.0],
                    [35.0, -20.0, 12.0], [0.0, 0.0, 0.0]])
    files = {"uav1.plan": dumps_plan(_plan(pts, [TAKEOFF, WAYPOINT, WAYPOINT, WAYPOINT, LAND], photo_after=(1, 2)))}
    v = check_plan_files(files, surface, origin=ORIGIN, margin_m=5.0, step_m=0.5, min_alt_m=2.0)
    assert not v["pass"] and v["min_clearance_m"] == pytest.approx(0.0, abs=1e-6)
    through = [x for x in v["violations"] if x["cuts_structure"]]
    assert [(x["leg"], x["phase"]) for x in through] == [(3, "inspection")]
    lines = violation_lines(v)
    assert len(lines) == len(v["violations"])
    assert lines[0].startswith("uav1.plan: drone 1, sortie 1, leg ") and "phase" in lines[0]


def test_a_clear_plan_passes():
    box = trimesh.creation.box(extents=(10.0, 10.0, 20.0)).apply_translation([20.0, 0.0, 10.0])
    surface = SurfaceIndex(box, 0.5, rng=np.random.default_rng(0))
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 12.0], [0.0, -20.0, 12.0], [0.0, 0.0, 0.0]])
    v = check_plan_files({"uav1.plan": dumps_plan(_plan(pts, [TAKEOFF, WAYPOINT, LAND]))}, surface, origin=ORIGIN,
                         margin_m=5.0, step_m=0.5, min_alt_m=2.0)
    assert v["pass"] and v["min_clearance_m"] == pytest.approx(15.0, abs=0.05)

