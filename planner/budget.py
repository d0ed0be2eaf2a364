"""The work a plan asks for, estimated before any of it is done, against a stated budget.

A plausible-looking value can ask the planner for more memory or time than any machine
has: the built-in 48 m model with ``units: mm`` is 4.8 cm across, and every ray the
planner casts at d = 20 m then crosses hundreds of thousands of cells of the ray caster
(4.7 GiB for one batch); ``camera.distance_m: 100000`` gives a 240 km footprint on a 48 m
model (killed at 24 GB); ``distance_m: 0.001`` slices the model every 1.4 mm (28,000
slices, hours). :func:`estimate_work` computes, from the cleaned model and the settings
alone (a few passes over the faces, nothing of the plan itself), the figures that drive
memory and time, and :func:`budget_problems` compares them with a :class:`WorkBudget`,
each excess as one sentence that names the field to change::

    camera.distance_m = 100000 m gives a 240 km x 170 km formation footprint on a 48 m
    model: every ray crosses 2,100,000 cells of the ray caster (budget 1,000); lower
    camera.distance_m (or check model.units: m)

=======================  =========================================  ===========================
estimate                 what it drives                             how it is estimated
=======================  =========================================  ===========================
``ray_steps``            memory of one batch of 20,000 rays of the  longest ray (coverage range
                         ray caster (:class:`planner.raycast.        ``max_range_factor * d``, d
                         SegmentIndex`, ~100 bytes per step)         plus the formation's reach,
                                                                    or the model) / half a cell;
                                                                    the cell as SegmentIndex
                                                                    picks it
``slices``               one section, DBSCAN and clearance pass     the slice planes of
                         each (time)                                :func:`planner.slicing.
                                                                    slice_heights`, counted
``section_points``       a cluster's n x n distance matrix in       longest cut through the
                         ``contour_order`` (24 n^2 bytes)           model (9 heights) / section
                                                                    spacing
``viewpoints``           the solvers' n x n cost matrices, the      slices x mean cut / delta_w
                         n^2 legs routed (memory and time)          + upward area / (delta_h
                                                                    delta_w) for roofs
``coverage_pairs``       camera-sample pairs of one batch of 64     64 x samples x the share
                         cameras in the coverage estimate           within 1.5 d (4 r^2 / area)
``field_voxels``         the routing distance field (~20 bytes      ``routing.max_voxels``
                         per voxel)                                 (the field never exceeds it)
=======================  =========================================  ===========================

The defaults of :class:`WorkBudget` keep one plan within about 2 GB and well below the
4 GB the tests allow; the shipped scenarios use a small part of each (the twin tower,
the largest: about 500 viewpoints, 20 slices, 65 ray steps). The estimates are of the
right order, not predictions: the slices are exact, the viewpoints within a factor of 2
of the real counts of the shipped scenarios (0.64 on the small tower, 0.75 on the twin
tower, 1.45 on the Turtle Tower), checked in the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.errors import PlannerError
from planner.slicing import section_segments
from planner.validation import check_number

#: Rays the ray caster expands at once (``SegmentIndex.segment_hits`` ``chunk``).
RAY_BATCH = 20_000
#: Cameras the coverage estimate looks from at once.
COVERAGE_CAMERA_BATCH = 64
#: Heights at which the model is cut to estimate its sections.
CUT_SAMPLES = 9


class BudgetError(PlannerError):
    """A plan would need more work than the budget allows (the message names the field)."""


@dataclass(frozen=True)
class WorkBudget:
    """The most work one plan may ask for (see the module docstring for what each bounds).

    max_ray_steps : cells one ray of the ray caster crosses (a batch of 20,000 rays takes
        about 100 bytes per step: 1,000 steps ~ 2 GB).
    max_slices : slice planes through the model.
    max_section_points : points of the longest section of one slice (a cluster's
        contour is ordered with an n x n matrix: 4,000 points ~ 400 MB).
    max_viewpoints : viewpoints of one viewpoint mode (the solvers' n x n matrices and
        the n^2 legs of the routing).
    max_coverage_pairs : camera-sample pairs of one batch of the coverage estimate
        (~100 bytes each).
    max_field_voxels : voxels of the routing distance field (~20 bytes each).
    """

    max_ray_steps: int = 1_000
    max_slices: int = 1_000
    max_section_points: int = 4_000
    max_viewpoints: int = 4_000
    max_coverage_pairs: int = 15_000_000
    max_field_voxels: int = 40_000_000

    def __post_init__(self) -> None:
        for name in ("max_ray_steps", "max_slices", "max_section_points", "max_viewpoints",
                     "max_coverage_pairs", "max_field_voxels"):
            check_number(name, getattr(self, name), lo=1, integer=True)


@dataclass(frozen=True)
class ModelSize:
    """What the estimate needs of the cleaned model (planning frame, metres).

    extents_m : (3,) float; area_m2 : total area; up_area_m2 : area of faces tilted
    less than the roof tilt from horizontal; ray_cell_m : the cell the ray caster would
    use; cut_lengths_m : (k,) float, total length of the model's section at k heights
    spread over its height.
    """

    extents_m: np.ndarray
    area_m2: float
    up_area_m2: float
    ray_cell_m: float
    cut_lengths_m: np.ndarray
    faces: int

    @property
    def span_m(self) -> float:
        return float(np.max(self.extents_m))


def ray_cell_m(triangles: np.ndarray, *, proxy_max_faces: int | None = None, area_m2: float | None = None) -> float:
    """The grid cell :class:`planner.raycast.SegmentIndex` picks for these triangles
    (before it coarsens the grid for its entry limit, which only shortens rays).

    triangles : (n, 3, 3) float. Above ``proxy_max_faces`` faces the planner casts
    against a vertex-clustered proxy (:func:`planner.raycast.ray_index`) whose triangles
    are about ``sqrt(2 area / proxy_max_faces)`` across.
    """
    tri = np.asarray(triangles, dtype=float)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    span = float((hi.max(axis=0) - lo.min(axis=0)).max()) + 2e-6
    size = float(np.median((hi - lo).max(axis=1)))
    if proxy_max_faces is not None and area_m2 is not None and len(tri) > proxy_max_faces:
        size = max(size, math.sqrt(2.0 * area_m2 / proxy_max_faces))
    return max(min(size * 2.0, span / 32.0), span / 256.0, 1e-3)


def model_size(vertices: np.ndarray, faces: np.ndarray, *, roof_max_tilt_deg: float = 25.0,
               proxy_max_faces: int | None = None) -> ModelSize:
    """The :class:`ModelSize` of a cleaned mesh. vertices : (n, 3) float; faces : (m, 3) int."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if len(v) == 0 or len(f) == 0:
        raise PlannerError("the model has no faces")
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dbl = np.linalg.norm(cross, axis=1)
    area = 0.5 * dbl
    nz = np.divide(cross[:, 2], dbl, out=np.zeros(len(f)), where=dbl > 0)
    up = nz >= math.cos(math.radians(roof_max_tilt_deg))
    z0, z1 = float(v[:, 2].min()), float(v[:, 2].max())
    heights = z0 + (np.arange(CUT_SAMPLES) + 0.5) * (z1 - z0) / CUT_SAMPLES
    cuts = []
    for z in heights:
        seg, _ = section_segments(v, f, float(z))
        cuts.append(float(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum()) if len(seg) else 0.0)
    total = float(area.sum())
    return ModelSize(extents_m=np.ptp(v, axis=0), area_m2=total, up_area_m2=float(area[up].sum()),
                     ray_cell_m=ray_cell_m(tri, proxy_max_faces=proxy_max_faces, area_m2=total),
                     cut_lengths_m=np.asarray(cuts), faces=int(len(f)))


@dataclass(frozen=True)
class WorkEstimate:
    """The estimated work of one plan (see the module docstring) and the figures behind it.

    footprint_w_m, footprint_h_m : the formation footprint w_f, h_f (paper eqs. 1-3).
    delta_w_m, delta_h_m : the viewpoint spacing along a contour and between slices (eq. 4).
    ray_m : the longest ray the planner casts.
    """

    footprint_w_m: float
    footprint_h_m: float
    delta_w_m: float
    delta_h_m: float
    ray_m: float
    ray_steps: float
    slices: float
    section_points: float
    viewpoints: float
    coverage_pairs: float
    field_voxels: float

    def to_dict(self) -> dict[str, float]:
        return {k: (round(v, 3) if math.isfinite(v) else None) for k, v in self.__dict__.items()}


def _formation_figures(camera: Any, formation: Any) -> tuple[float, float, float]:
    """w_f, h_f and the largest follower offset |Delta_i| (paper eqs. 1-3), in floats that
    may be inf (no array is built: d may be absurd)."""
    d = float(camera.distance_m)
    h = 2.0 * d * math.tan(math.radians(camera.alpha_deg) / 2.0)
    w = 2.0 * d * math.tan(math.radians(camera.beta_deg) / 2.0)
    w_f = formation.cols * w - (formation.cols - 1) * formation.overlap_w * w
    h_f = formation.rows * h - (formation.rows - 1) * formation.overlap_h * h
    step_w, step_h = w * (1 - formation.overlap_w), h * (1 - formation.overlap_h)
    reach = math.hypot(0.5 * (formation.cols - 1) * step_w, 0.5 * (formation.rows - 1) * step_h)
    return w_f, h_f, reach


def estimate_work(size: ModelSize, *, camera: Any, formation: Any, viewpoints: Any, coverage: Any,
                  routing: Any) -> WorkEstimate:
    """Estimate the work of planning a model of ``size`` with these settings (the
    scenario's sections: :class:`planner.formation.Camera`, ``FormationSpec``,
    ``ViewpointParams``, ``CoverageParams``, ``RoutingParams``). Pure and cheap: no
    array larger than the model's own is built, whatever the values."""
    with np.errstate(over="ignore", invalid="ignore"):
        d = float(camera.distance_m)
        w_f, h_f, reach = _formation_figures(camera, formation)
        delta_w = w_f * (1.0 - viewpoints.overlap_w)
        delta_h = h_f * (1.0 - viewpoints.overlap_h)
        span = size.span_m
        ray = max(coverage.max_range_factor * d, d + reach, span)
        ray_steps = math.ceil(ray / (0.5 * size.ray_cell_m)) + 1 if math.isfinite(ray) else math.inf
        height = float(size.extents_m[2])
        lo, hi = h_f / 2.0, height - h_f / 2.0
        if not (math.isfinite(h_f) and math.isfinite(delta_h)) or delta_h <= 0:
            slices = math.inf
        elif hi <= lo + 1e-9:
            slices = 1.0
        else:
            slices = float(math.ceil((hi - lo) / delta_h - 1e-9) + 1)
        cuts = size.cut_lengths_m
        section_points = float(cuts.max()) / viewpoints.section_spacing_m if len(cuts) else 0.0
        mean_cut = float(cuts.mean()) if len(cuts) else 0.0
        if not math.isfinite(slices) or delta_w <= 0 or not math.isfinite(delta_w):
            vps = math.inf
        else:
            per_slice = mean_cut / delta_w
            vps = slices * (max(1.0, math.ceil(per_slice)) if math.isfinite(per_slice) else math.inf)
            tile = delta_w * delta_h
            if viewpoints.mode == "full" and size.up_area_m2 > 0:
                vps += max(1.0, size.up_area_m2 / tile) if tile > 0 else math.inf
        r = coverage.max_range_factor * d
        share = min(1.0, 4.0 * r * r / max(size.area_m2, 1e-12)) if math.isfinite(r) else 1.0
        pairs = COVERAGE_CAMERA_BATCH * coverage.samples * share
    return WorkEstimate(footprint_w_m=w_f, footprint_h_m=h_f, delta_w_m=delta_w, delta_h_m=delta_h, ray_m=ray,
                        ray_steps=float(ray_steps), slices=slices, section_points=section_points,
                        viewpoints=float(vps), coverage_pairs=float(pairs), field_voxels=float(routing.max_voxels))


def _len(m: float) -> str:
    """A length for a message: km, m or mm, three significant digits."""
    if not math.isfinite(m):
        return "an overflowing"
    if m >= 1000:
        return f"{m / 1000:.3g} km"
    if m >= 1:
        return f"{m:.3g} m"
    return f"{m * 1000:.3g} mm"


def _n(x: float) -> str:
    return "more than 10^300" if not math.isfinite(x) else f"{x:,.0f}"


def budget_problems(est: WorkEstimate, size: ModelSize, budget: WorkBudget, *, camera: Any, formation: Any,
                    viewpoints: Any, coverage: Any, routing: Any, units: str = "m") -> list[str]:
    """Every estimate over its budget, as a sentence naming the field to change ([] when
    the plan fits). ``units`` is the model's ``model.units`` (named in the hints)."""
    d = float(camera.distance_m)
    model = f"{_len(size.span_m)} model"
    dims = " x ".join(_len(x) for x in size.extents_m)
    fp = f"{_len(est.footprint_w_m)} x {_len(est.footprint_h_m)} formation footprint"
    out = []
    if not (math.isfinite(est.footprint_w_m) and math.isfinite(est.footprint_h_m)):
        out.append(f"camera.distance_m = {d:g} m gives a formation footprint that overflows: "
                   f"lower camera.distance_m (a working distance is metres to tens of metres)")
        return out
    if est.ray_steps > budget.max_ray_steps:
        out.append(f"camera.distance_m = {d:g} m gives a {fp} on a {model}: every ray crosses "
                   f"{_n(est.ray_steps)} cells of the ray caster (budget {budget.max_ray_steps:,}); "
                   f"lower camera.distance_m (or check model.units: {units})")
    if est.slices > budget.max_slices:
        why = (f"viewpoints.overlap_h = {viewpoints.overlap_h:g} leaves slices {_len(est.delta_h_m)} apart"
               if viewpoints.overlap_h >= 0.5 else
               f"camera.distance_m = {d:g} m gives a {fp}, slices {_len(est.delta_h_m)} apart")
        fix = "lower viewpoints.overlap_h" if viewpoints.overlap_h >= 0.5 else "raise camera.distance_m"
        out.append(f"{why}: {_n(est.slices)} slices of the {_len(size.extents_m[2])} high model "
                   f"(budget {budget.max_slices:,}); {fix}")
    if est.section_points > budget.max_section_points:
        out.append(f"the model is {dims} (model.units: {units}): its longest section is "
                   f"{_len(float(size.cut_lengths_m.max()))}, {_n(est.section_points)} section points at "
                   f"viewpoints.section_spacing_m = {viewpoints.section_spacing_m:g} m (budget "
                   f"{budget.max_section_points:,}); check model.units and model.scale, or raise "
                   "viewpoints.section_spacing_m")
    if est.viewpoints > budget.max_viewpoints and est.slices <= budget.max_slices:
        overlaps = max(viewpoints.overlap_w, viewpoints.overlap_h)
        fix = ("lower viewpoints.overlap_w / overlap_h" if overlaps >= 0.5 else
               "raise camera.distance_m (or check model.units and model.scale)")
        out.append(f"about {_n(est.viewpoints)} viewpoints on the {dims} model at camera.distance_m = {d:g} m "
                   f"({fp}, viewpoints {_len(est.delta_w_m)} apart; budget {budget.max_viewpoints:,}); {fix}")
    if est.coverage_pairs > budget.max_coverage_pairs:
        out.append(f"coverage.samples = {coverage.samples:,} with cameras that see "
                   f"{_len(coverage.max_range_factor * d)} far: {_n(est.coverage_pairs)} camera-sample pairs "
                   f"per batch (budget {budget.max_coverage_pairs:,}); lower coverage.samples")
    if est.field_voxels > budget.max_field_voxels:
        out.append(f"routing.max_voxels = {routing.max_voxels:,}: a distance field of about "
                   f"{est.field_voxels * 20 / 1e9:.1f} GB (budget {budget.max_field_voxels:,} voxels); "
                   "lower routing.max_voxels")
    return out


def check_budget(size: ModelSize, *, camera: Any, formation: Any, viewpoints: Any, coverage: Any, routing: Any,
                 budget: WorkBudget = WorkBudget(), units: str = "m") -> WorkEstimate:
    """Estimate the work and raise :class:`BudgetError` (the first excess, and how many
    more) if it exceeds ``budget``; returns the estimate otherwise."""
    est = estimate_work(size, camera=camera, formation=formation, viewpoints=viewpoints, coverage=coverage,
                        routing=routing)
    problems = budget_problems(est, size, budget, camera=camera, formation=formation, viewpoints=viewpoints,
                               coverage=coverage, routing=routing, units=units)
    if problems:
        more = f" (and {len(problems) - 1} more over budget)" if len(problems) > 1 else ""
        raise BudgetError(problems[0] + more)
    return est


__all__ = ["BudgetError", "ModelSize", "WorkBudget", "WorkEstimate", "budget_problems", "check_budget",
           "estimate_work", "model_size", "ray_cell_m"]
