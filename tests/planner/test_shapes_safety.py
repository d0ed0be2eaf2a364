"""Issue 10: safety and coverage on real-world shapes, end to end through ``plan-mission``.

Five shapes are made here (:mod:`_safety_shapes`), written as a user would bring them, and
planned by the CLI with fast solver settings. Each plan is judged by an independent
reader of the exported ``.plan`` files (:mod:`_plan_legs`: the items back in the planning
frame with pymap3d, straight legs between navigation items, exact distance to the *true*
geometry with trimesh), which shares no code with the router or the exporter's check:

* a 96 m clock tower at the 120 m limit: plans, no waypoint above 120 m;
* a field of solar panels tilted 45 degrees: viewpoints along the panels' normal, the
  tilted faces imaged;
* a statue scanned as a noisy point cloud with a hole and stray points, no normals,
  in the paper's mode: no leg near the true figure;
* a low block in the paper's mode: no transit waypoint under ``mission.min_alt_m``;
* an arcade with bays much narrower than the formation;

and each must keep every leg at least ``mission.safety_margin_m`` (5 m) from the
structure and reach a coverage floor on the exposed surface (report.json
``coverage.exposed``). A plan that cannot be made safe is refused with the legs listed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh
import yaml
from _plan_legs import Truth, leg_clearances, plan_polyline
from _safety_shapes import (
    arcade,
    clock_tower,
    low_block,
    panel_field,
    statue_scan,
    statue_truth,
)

from mission.cli.plan import main as plan_main

FAST = {"solver": {"runs": 1, "aco_iterations": 300, "iterations": 50}, "coverage": {"samples": 6000},
        "viewpoints": {"topup_samples": 4000}}
ORIGIN = {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_amsl_m": 488.0, "heading_deg": 0.0}
MARGIN_M = 5.0


def _plan(tmp_path: Path, name: str, model: dict, capsys, *, extra: dict | None = None, args: tuple = ()):
    """Run plan-mission on a scenario beside the model; return (rc, stderr, out folder)."""
    scen: dict = {"name": name, "model": model}
    for k, v in FAST.items():
        scen[k] = dict(v)
    for k, v in (extra or {}).items():
        scen.setdefault(k, {}).update(v)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(scen))
    out = tmp_path / f"out_{name}"
    rc = plan_main([str(path), "-o", str(out), *args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err, out


def _safe(out: Path, truth: Truth) -> list[tuple[str, int, float]]:
    """Every leg of the exported plans and its least distance to the true geometry."""
    rows = leg_clearances(out, truth, ORIGIN, margin_m=MARGIN_M)
    assert rows, "no legs exported"
    close = [r for r in rows if r[2] < MARGIN_M]
    assert not close, f"{len(close)} legs closer than {MARGIN_M} m, e.g. {close[:3]}"
    return rows


def _exposed(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())["coverage"]["exposed"]


def _rel_alts(out: Path) -> tuple[float, float]:
    """Highest altitude above home of any waypoint, lowest of any airborne one (not the
    take-off climb nor the landing descent)."""
    hi, lo = -np.inf, np.inf
    for p in sorted(out.glob("*.plan")):
        pts, kinds = plan_polyline(p, ORIGIN)
        rel = pts[:, 2] - pts[0, 2]
        hi = max(hi, float(rel.max()))
        air = [r for r, k in zip(rel, kinds) if k in ("waypoint", "photo")]
        lo = min(lo, min(air))
    return hi, lo


def test_clock_tower_at_the_120_m_limit(tmp_path, capsys):
    truth = clock_tower()
    truth.export(tmp_path / "tower.stl")
    rc, err, out = _plan(tmp_path, "clock_tower", {"path": "tower.stl"}, capsys)
    assert rc == 0, err
    _safe(out, Truth(truth))
    hi, lo = _rel_alts(out)
    assert hi <= 120.0 + 1e-3, f"a waypoint {hi:.1f} m above home"
    assert lo >= 2.0 - 1e-3
    c = _exposed(out)
    assert c["overall"] >= 0.9 and c["walls"] >= 0.95


def test_clock_tower_refusal_names_the_waypoint_kind(tmp_path, capsys):
    clock_tower().export(tmp_path / "tower.stl")
    rc, err, out = _plan(tmp_path, "clock_tower_low_limit", {"path": "tower.stl"}, capsys,
                         extra={"mission": {"max_alt_m": 100.0}})
    assert rc == 2
    line = err.strip().splitlines()[-1]
    assert "above mission.max_alt_m = 100 m" in line and "at a viewpoint" in line, line
    assert not out.exists()


def test_tilted_panel_field_gets_viewpoints_along_the_panels(tmp_path, capsys):
    truth = panel_field()
    truth.export(tmp_path / "panels.stl")
    rc, err, out = _plan(tmp_path, "panels", {"path": "panels.stl"}, capsys)
    assert rc == 0, err
    _safe(out, Truth(truth))
    rows = np.loadtxt(out / "leader_path.csv", delimiter=",", skiprows=1)
    elev = np.degrees(np.arcsin(np.clip(rows[:, 5], -1, 1)))
    # looks along the panels' normal (45 deg down, facing +y), over the field's interior
    along = (np.abs(elev + 45.0) < 10.0) & (rows[:, 4] > 0.5)
    assert along.sum() >= 3, f"looks: {np.round(elev, 1)}"
    inner = rows[along]
    assert np.all((inner[:, 1] > -25) & (inner[:, 1] < 30)), inner[:, :3]
    c = _exposed(out)
    assert c["tilted"] >= 0.9 and c["overall"] >= 0.7


def test_statue_point_cloud_in_paper_mode_keeps_the_margin_to_the_figure(tmp_path, capsys):
    truth = statue_truth()
    pts = statue_scan(truth, np.random.default_rng(3), points=20000)
    trimesh.PointCloud(pts).export(tmp_path / "statue.ply")  # x, y, z only: no normals
    rc, err, out = _plan(tmp_path, "statue", {"path": "statue.ply", "voxel_m": 0.25}, capsys,
                         extra={"viewpoints": {"mode": "paper"}})
    assert rc == 0, err
    _safe(out, Truth(truth))
    _, lo = _rel_alts(out)
    assert lo >= 2.0 - 1e-3
    assert _exposed(out)["overall"] >= 0.7


def test_low_block_in_paper_mode_flies_no_transit_under_min_alt(tmp_path, capsys):
    truth = low_block()
    truth.export(tmp_path / "block.stl")
    rc, err, out = _plan(tmp_path, "low_block", {"path": "block.stl"}, capsys, extra={"viewpoints": {"mode": "paper"}})
    assert rc == 0, err
    _safe(out, Truth(truth))
    _, lo = _rel_alts(out)
    assert lo >= 2.0 - 1e-3, f"an airborne waypoint {lo:.2f} m above home"
    assert _exposed(out)["walls"] >= 0.95


def test_arcade_with_pockets_narrower_than_the_formation(tmp_path, capsys):
    truth = arcade()
    truth.export(tmp_path / "arcade.stl")
    rc, err, out = _plan(tmp_path, "arcade", {"path": "arcade.stl"}, capsys)
    assert rc == 0, err
    _safe(out, Truth(truth))
    c = _exposed(out)
    assert c["of_reachable"] >= 0.9 and c["overall"] >= 0.6
    # the bays are reported as too narrow for the formation, not silently skipped
    assert c["unseen"]["too_narrow"] > 0.02


def test_no_safe_plan_is_refused_with_its_legs(tmp_path, capsys):
    """The launch point 2 m from the block's wall: every take-off climbs beside it, and no
    viewpoint dropped would change that."""
    truth = low_block()
    truth.export(tmp_path / "block.stl")
    near = {"mission": {"home_m": [-2.0, 10.0, 0.0], "launch_spacing_m": 1.0}}
    rc, err, out = _plan(tmp_path, "too_close", {"path": "block.stl"}, capsys, extra=near)
    assert rc == 2
    lines = err.strip().splitlines()
    assert "closer than mission.safety_margin_m = 5 m" in lines[0]
    legs = [x for x in lines[1:] if ".plan: drone " in x]
    assert legs and all("m from the structure" in x and "phase " in x and "sortie " in x for x in legs)
    assert any("phase approach" in x for x in legs)
    assert not out.exists()
    rc, err, out = _plan(tmp_path, "too_close", {"path": "block.stl"}, capsys, extra=near,
                         args=("--allow-clearance-violations",))
    assert rc == 0, err
    report = json.loads((out / "report.json").read_text())
    assert report["clearance"]["violations"] and not report["clearance"]["pass"]
