"""QGC WPL 110 (.waypoints): item 0 is home; MAVSDK's importer accepts our files."""

from __future__ import annotations

import io

import pytest
from _mavsdk_import import MavsdkImporter
from _mission_box import box_plan, box_scenario

from mission.errors import PlanFileError
from mission.formats.plan_file import loads_plan
from mission.formats.waypoints_file import HEADER, dumps_waypoints, loads_waypoints, read_waypoints, write_waypoints


@pytest.fixture(scope="module")
def importers():
    imps = {ap: MavsdkImporter(ap) for ap in ("ardupilot", "px4")}
    yield imps
    for imp in imps.values():
        imp.close()


@pytest.fixture(scope="module")
def box_files():
    from mission.formats.export import build_missions

    return build_missions(box_plan(), box_scenario(), with_plot=False).files


def test_reads_qgc_fixture(shared_dir):
    plan = read_waypoints(shared_dir / "fixtures" / "plans" / "QGC__test_MissionManager_MissionPlanner.waypoints")
    assert plan.home == pytest.approx((47.660459, -122.103167, 5.21))
    assert len(plan.items) == 5 and {i.command for i in plan.items} == {16}
    assert plan.items[0].z == 100.0 and plan.items[0].frame == 3 and plan.items[0].seq == 0


def test_same_items_as_the_plan(box_files):
    from_plan = loads_plan(box_files["uav1.plan"])
    from_wpl = loads_waypoints(box_files["uav1.waypoints"])
    assert len(from_wpl.items) == len(from_plan.items)
    for a, b in zip(from_plan.items, from_wpl.items):
        assert (a.command, a.frame, a.x, a.y) == (b.command, b.frame, b.x, b.y)
        assert b.z == pytest.approx(a.z, abs=1e-6)
    assert from_wpl.home == pytest.approx(from_plan.home, abs=1e-6)


def test_round_trip(box_files):
    plan = loads_waypoints(box_files["uav2.waypoints"])
    buf = io.StringIO()
    write_waypoints(buf, plan)
    assert buf.getvalue() == box_files["uav2.waypoints"]
    assert dumps_waypoints(plan).splitlines()[0] == HEADER


@pytest.mark.parametrize("autopilot, extra", [("ardupilot", 1), ("px4", 0)])
def test_mavsdk_accepts_our_waypoints(tmp_path, importers, box_files, autopilot, extra):
    path = tmp_path / "uav1.waypoints"
    path.write_text(box_files["uav1.waypoints"])
    lines = box_files["uav1.waypoints"].strip().splitlines()
    items = importers[autopilot].import_waypoints(path)
    # every line (home + items) is an item; MAVSDK adds one more home for ArduPilot
    assert len(items) == len(lines) - 1 + extra
    plan = loads_waypoints(box_files["uav1.waypoints"])
    assert [i.command for i in items[1 + extra:]] == [i.command for i in plan.items]


BAD = {
    "header": ("QGC WPL 100\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "QGC WPL 110"),
    "fields": (f"{HEADER}\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "12 tab-separated"),
    "nan": (f"{HEADER}\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t16\tnan\t0\t0\t0\t1\t2\t3\t1\n", "NaN"),
    "command": (f"{HEADER}\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t3\t9999\t0\t0\t0\t0\t1\t2\t3\t1\n", "9999"),
    "latitude": (f"{HEADER}\n0\t1\t0\t16\t0\t0\t0\t0\t91\t2\t3\t1\n", "latitude"),
    "empty": (f"{HEADER}\n", "no items"),
    "text": (f"{HEADER}\n0\t1\t0\t16\t0\t0\t0\t0\tnorth\t2\t3\t1\n", "line 2"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_rejects_bad_waypoints(case):
    text, msg = BAD[case]
    with pytest.raises(PlanFileError, match=msg):
        loads_waypoints(text, source="bad.waypoints")
