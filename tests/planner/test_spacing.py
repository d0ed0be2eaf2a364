"""``formation.spacing: auto``: tighter on a structure narrower than the formation, the
paper's on a large one; the overlaps of eqs. 1-4 stay minimums."""

from __future__ import annotations

import numpy as np
import pytest
from _launch import west_home
from _shapes import box, column

from planner.coverage import CoverageParams
from planner.errors import ParamError
from planner.footprint import triangle_normals
from planner.formation import Camera, FormationSpec, footprint, make_formation, paper_steps
from planner.pipeline import PlanSettings, plan
from planner.raycast import SegmentIndex
from planner.solve import SolverParams
from planner.spacing import SEPARATION_MARGIN_M, choose_spacing, spacing_report
from planner.viewpoints import ViewpointParams, generate_viewpoints

CAMERA = Camera()
SPEC = FormationSpec()
MIN_SEP = 5.0


def _choice(mesh):
    form = make_formation(CAMERA, SPEC)
    vps = generate_viewpoints(mesh, form, ViewpointParams(), rng=np.random.default_rng(0))
    index = SegmentIndex(mesh.triangles)
    return choose_spacing(index, triangle_normals(index), vps, CAMERA, SPEC, min_separation_m=MIN_SEP,
                          range_m=2 * CAMERA.distance_m), form


def test_a_structure_narrower_than_the_formation_gets_a_tighter_spacing_with_the_overlaps_kept():
    c, form = _choice(column(radius_m=5.0, height_m=30.0))
    # measured across the column: its 10 m diameter (the scan's rays 0.5 m apart)
    assert c.width_m == pytest.approx(10.0, abs=1.0) and c.height_m >= 30.0 - 1.0
    assert c.scale_w < 1.0 and c.scale_h == 1.0  # 30 m high: the paper's 15.6 m up fits
    assert c.axes_on_structure > c.paper_axes_on_structure + 0.5
    step_w, step_h = paper_steps(CAMERA, SPEC)
    assert c.step_w_m == pytest.approx(c.scale_w * step_w) and c.step_h_m == pytest.approx(c.scale_h * step_h)
    # never closer than the minimum separation (+ margin), and the required overlaps are minimums
    assert min(c.step_w_m, c.step_h_m) >= MIN_SEP + SEPARATION_MARGIN_M - 1e-6
    h, w = footprint(CAMERA)
    assert 1.0 - c.step_w_m / w >= SPEC.overlap_w - 1e-9 and 1.0 - c.step_h_m / h >= SPEC.overlap_h - 1e-9
    tight = make_formation(CAMERA, SPEC, scale_w=c.scale_w, scale_h=c.scale_h)
    assert tight.w_f_m == pytest.approx(c.w_f_m) and tight.w_f_m < form.w_f_m
    rep = spacing_report(c, spacing="paper", paper_w_f_m=form.w_f_m, paper_h_f_m=form.h_f_m, no_structure=3,
                         followers=20)
    assert rep["wider_than_structure"]
    assert rep["message"].startswith(
        "the formation's footprint (48 m x 34 m) is wider than the structure (10 m across)")
    assert "3 of 20 follower cameras see no structure; formation.spacing: auto would space the drones" in rep["message"]


def test_a_low_structure_gets_a_lower_formation_and_a_large_one_keeps_the_paper_spacing():
    low, _ = _choice(box((60.0, 60.0, 12.0)))  # 60 m wide, 12 m high: the paper's 15.6 m up does not fit
    assert low.scale_w == 1.0 and low.scale_h < 1.0 and low.height_m == pytest.approx(12.0, abs=1.0)
    big, form = _choice(box((120.0, 120.0, 80.0)))  # corners and ends do not make it narrow
    assert big.is_paper and big.width_m >= form.w_f_m and big.height_m >= form.h_f_m
    rep = spacing_report(big, spacing="paper", paper_w_f_m=form.w_f_m, paper_h_f_m=form.h_f_m, no_structure=0,
                         followers=10)
    assert not rep["wider_than_structure"] and rep["message"] is None


def test_make_formation_scales_the_steps():
    paper = make_formation(CAMERA, SPEC)
    half = make_formation(CAMERA, SPEC, scale_w=0.5, scale_h=0.25)
    np.testing.assert_allclose(half.offsets_m[:, 1], 0.5 * paper.offsets_m[:, 1])
    np.testing.assert_allclose(half.offsets_m[:, 2], 0.25 * paper.offsets_m[:, 2])
    assert (half.scale_w, half.scale_h) == (0.5, 0.25)
    with pytest.raises(ParamError, match="scale_w"):
        make_formation(CAMERA, SPEC, scale_w=0.0)
    with pytest.raises(ParamError, match="spacing"):
        FormationSpec(spacing="tight")


def test_plan_with_auto_spacing_flies_the_tighter_formation():
    mesh = column(radius_m=5.0, height_m=30.0, sections=32)
    settings = dict(camera=CAMERA, coverage=CoverageParams(samples=2000), solver=SolverParams(name="baf"))
    home = west_home(mesh, CAMERA.distance_m)
    paper = plan(mesh, PlanSettings(**settings), home_m=home, rng=np.random.default_rng(0), compare_modes=False)
    auto = plan(mesh, PlanSettings(formation=FormationSpec(spacing="auto"), **settings), home_m=home,
                rng=np.random.default_rng(0), compare_modes=False)
    assert paper.formation.scale_w == 1.0 and auto.formation.scale_w < 1.0
    assert auto.formation.w_f_m < paper.formation.w_f_m and len(auto.viewpoints) >= len(paper.viewpoints)
    # both say the formation is wider than the column; the auto plan's axes meet it more often
    assert paper.spacing["wider_than_structure"] and "would space" in paper.spacing["message"]
    assert "auto spaces the drones" in auto.spacing["message"]
    assert auto.aim_report["parallel"]["axis_on_structure"] > paper.aim_report["parallel"]["axis_on_structure"]
