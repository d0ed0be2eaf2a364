"""No bad, edited or mixed plan set is flown: fly-mission's checks before any vehicle.

A real plan of the built-in scenario, then one edit per case: the manifest refuses it
(naming the file), and with ``--accept-edited`` the item checks still refuse what is
outside the plan's own limits while a harmless edit flies as it is, unsynchronised.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mission.cli.fly import main as fly_main
from mission.cli.plan import main as plan_main
from mission.errors import PlanRejected
from mission.flight.plan_guard import guarded_mission


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("guard") / "out"
    assert plan_main(["-o", str(out), "--solver", "baf", "--runs", "1"]) == 0
    return out


def _items(out: Path, name: str) -> tuple[dict, list]:
    doc = json.loads((out / name).read_text())
    return doc, doc["mission"]["items"]


def _edit(out: Path, name: str, fn) -> None:
    doc, items = _items(out, name)
    fn(items)
    (out / name).write_text(json.dumps(doc, indent=1))


def _wps(items):
    return [it for it in items if it.get("command") == 16]


def _into_structure(out: Path):
    """Move uav1's 5th waypoint onto the model's centre (same altitude)."""
    import trimesh

    from mission.config.origin import GeoOrigin
    from mission.paths.geodetic import model_to_geodetic

    mj = json.loads((out / "missions.json").read_text())
    o = mj["origin"]
    centre = trimesh.load(out / "model.ply").bounds.mean(axis=0)
    lat, lon, _ = model_to_geodetic(centre[None, :], GeoOrigin(**o))

    def fn(items):
        wp = _wps(items)[4]
        wp["params"][4], wp["params"][5] = float(lat[0]), float(lon[0])
    return fn


EDITS = {
    # case: (edit(out), refused with --accept-edited?, message of the item check)
    "altitude 5000 m": (lambda o: _edit(o, "uav2.plan", lambda its: _wps(its)[3]["params"].__setitem__(6, 5000)),
                        "uav2.plan: item", "altitude 5000 m above home outside [0, 120]"),
    "no items": (lambda o: _edit(o, "uav3.plan", lambda its: its.clear()), "uav3.plan", "no waypoints"),
    "speed 50 m/s": (lambda o: _edit(o, "uav1.plan", lambda its: next(i for i in its if i["command"] == 178)
                                     ["params"].__setitem__(1, 50)), "uav1.plan: item", "speed 50 m/s outside (0, 10]"),
    "outside the fence": (lambda o: _edit(o, "uav4.plan", lambda its: _wps(its)[2]["params"].__setitem__(
        4, _wps(its)[2]["params"][4] + 0.01)), "uav4.plan: item", "outside the plan's geofence"),
    "into the structure": (lambda o: _edit(o, "uav1.plan", _into_structure(o)), "uav1.plan: item", "structure"),
    # the leg that joins the neighbours of the removed waypoints cuts through the building
    "two waypoints removed": (lambda o: _edit(o, "uav1.plan", lambda its: [its.remove(w) for w in _wps(its)[2:4]]),
                              "uav1.plan: the leg to item", "from the structure"),
    "a hold time changed": (lambda o: _edit(o, "uav2.plan", lambda its: _wps(its)[1]["params"].__setitem__(0, 3)),
                            None, None),
}


@pytest.mark.parametrize("case", list(EDITS))
def test_an_edited_plan_is_refused_and_checked_with_accept_edited(planned, tmp_path, case):
    out = tmp_path / "out"
    shutil.copytree(planned, out)
    edit, where, why = EDITS[case]
    edit(out)
    with pytest.raises(PlanRejected) as ei:
        guarded_mission(out)
    msg = str(ei.value)
    assert "differs from the manifest" in msg and "--accept-edited" in msg, msg
    if why is None:  # harmless: flown as it is, unsynchronised, and said so
        mission, notes = guarded_mission(out, accept_edited=True)
        assert not mission.synchronised and "without fleet sync" in notes[0]
        return
    with pytest.raises(PlanRejected) as ei:
        guarded_mission(out, accept_edited=True)
    msg = str(ei.value)
    assert msg.startswith(str(out)) and where in msg and why in msg, msg
    assert msg.endswith("nothing was sent to any vehicle"), msg


@pytest.mark.parametrize("case", ["mixed", "stale sortie", "missions.json edited", "model.ply missing"])
def test_a_mixed_or_incomplete_set_is_refused_naming_the_file(planned, tmp_path, case):
    out = tmp_path / "out"
    shutil.copytree(planned, out)
    if case == "mixed":  # a plan file of another plan set (another scenario)
        other = tmp_path / "other"
        sc = tmp_path / "o.yaml"
        sc.write_text("name: o\nmodel: {procedural: small_tower}\ncamera: {distance_m: 25}\n")
        assert plan_main([str(sc), "-o", str(other), "--solver", "baf", "--runs", "1"]) == 0
        shutil.copy(other / "uav2.plan", out / "uav2.plan")
        named = "uav2.plan: differs from the manifest"
    elif case == "stale sortie":
        shutil.copy(out / "uav1.plan", out / "uav1_s2.plan")
        named = "uav1_s2.plan: not part of this plan set"
    elif case == "missions.json edited":
        doc = json.loads((out / "missions.json").read_text())
        del doc["drones"][0]["sorties"][0]["waypoints"][3]
        (out / "missions.json").write_text(json.dumps(doc))
        named = "missions.json: edited after plan-mission"
    else:
        (out / "model.ply").unlink()
        named = "model.ply: missing"
    with pytest.raises(PlanRejected) as ei:
        guarded_mission(out)
    assert str(ei.value).startswith(f"{out / named.split(':')[0]}:{named.split(':', 1)[1]}"), str(ei.value)


def test_fly_mission_refuses_before_starting_anything(planned, tmp_path, capsys):
    out = tmp_path / "out"
    shutil.copytree(planned, out)
    _edit(out, "uav2.plan", lambda its: _wps(its)[3]["params"].__setitem__(6, 5000))
    assert fly_main([str(out), "--sim", "--no-live"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"fly-mission: {out / 'uav2.plan'}: differs from the manifest"), err
    assert fly_main([str(out), "--sim", "--no-live", "--accept-edited"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "altitude 5000 m above home" in err[0], err
    assert not list(out.glob("flight-*.mcap"))  # no flight began: not even a log


def test_an_unedited_plan_passes(planned):
    mission, notes = guarded_mission(planned)
    assert mission.synchronised and notes == [] and len(mission.drones) == 4
