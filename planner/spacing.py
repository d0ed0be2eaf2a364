"""``formation.spacing: auto``: a formation no wider than the structure it inspects.

The paper spaces the cameras so that neighbouring footprints just overlap (eqs. 1-3:
24 m across and 15.6 m up for its 2 x 2 at d = 20 m, a 48 m x 34 m formation
footprint). Next to a structure narrower or lower than that, the outer cameras look past
it. A tighter spacing keeps their footprints on the structure; the overlaps of eqs. 1-4
are minimums, so a smaller spacing only adds overlap (and viewpoints: the viewpoint
spacing follows the formation footprint, eq. 4).

The rule (:func:`choose_spacing`), deterministic:

1. Candidates: the paper's spacing scaled by ``k_w`` across and ``k_h`` up the
   formation, each on :data:`GRID` steps from 1 down to the least spacing that keeps
   neighbours ``min_separation_m + SEPARATION_MARGIN_M`` apart (a formation with one
   column or row keeps 1 on that axis).
2. Each candidate is scored on the paper spacing's viewpoints (lowered where the paper's
   formation had to be lifted over the floor and the candidate's need not be): the
   fraction of its cameras whose optical axis, along the leader's look as in the paper,
   meets the structure within ``range_m`` (the footprint centre is on the structure).
3. The chosen one is the widest (largest formation footprint ``w_f x h_f``; ties: the
   larger ``k_w``, then ``k_h``) whose score is within :data:`SCORE_SLACK` of the best
   score. On a structure wider and taller than the formation the paper's spacing
   scores best and is kept.

:func:`spacing_report` says whether the formation is wider than the structure (the
rule's spacing puts at least :data:`WIDER_GAIN` more of the follower axes on it than the
paper's) and what ``auto`` does or would do, for report.json and ``plan-mission``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.footprint import axis_hits
from planner.formation import (
    Camera,
    FormationSpec,
    formation_frames,
    make_formation,
    paper_steps,
)
from planner.raycast import SegmentIndex
from planner.viewpoints import Viewpoints

#: Scale steps tried per axis, from 1 down to the separation bound.
GRID = 7
#: Neighbours are kept at least this much more than the minimum separation apart.
SEPARATION_MARGIN_M = 2.0
#: A candidate within this of the best score counts as good as the best.
SCORE_SLACK = 0.05
#: The formation counts as wider than the structure when the rule's spacing puts at least
#: this many more of the follower axes on it than the paper's.
WIDER_GAIN = 0.10


@dataclass(frozen=True)
class SpacingChoice:
    """The spacing :func:`choose_spacing` picked, and the paper's for comparison.

    scale_w, scale_h : fractions of the paper's neighbour steps (1: the paper's).
    step_w_m, step_h_m : the neighbour distances across and up the formation.
    w_f_m, h_f_m : the formation footprint at that spacing.
    score, paper_score : the fraction of follower axes on the structure (step 2 of the
        module docstring) at the chosen and at the paper's spacing.
    candidates : the number of spacings scored.
    """

    scale_w: float
    scale_h: float
    step_w_m: float
    step_h_m: float
    w_f_m: float
    h_f_m: float
    score: float
    paper_score: float
    candidates: int

    @property
    def is_paper(self) -> bool:
        return self.scale_w == 1.0 and self.scale_h == 1.0


def _scales(step_m: float, n: int, min_m: float) -> np.ndarray:
    """The GRID scales of one axis of ``n`` cameras ``step_m`` apart (1 if n == 1)."""
    if n <= 1 or step_m <= 0:
        return np.ones(1)
    lo = min(1.0, min_m / step_m)
    return np.unique(np.round(np.linspace(1.0, lo, GRID), 6))[::-1]


def _slice_z(vps: Viewpoints) -> np.ndarray:
    """(n,) float, the height each viewpoint had before it was lifted over the floor: its
    slice's height (a roof viewpoint keeps its own)."""
    z = np.asarray(vps.positions_m, dtype=np.float64)[:, 2].copy()
    heights = np.asarray(vps.heights_m if vps.heights_m is not None else [], dtype=np.float64)
    roof = np.zeros(len(z), bool) if vps.roof is None else np.asarray(vps.roof, bool)
    layer = np.asarray(vps.layer, dtype=np.int64)
    sl = ~roof & (layer >= 0) & (layer < len(heights))
    z[sl] = np.minimum(z[sl], heights[layer[sl]])
    return z


def choose_spacing(
    index: SegmentIndex,
    face_normals: np.ndarray,
    viewpoints: Viewpoints,
    camera: Camera,
    spec: FormationSpec,
    *,
    min_separation_m: float,
    range_m: float,
) -> SpacingChoice:
    """The spacing of the module docstring's rule.

    index, face_normals : the ray caster and its triangles' normals; viewpoints : those
    made at the paper's spacing (a candidate's leader is lowered where the paper's
    formation had to be lifted over the floor, down to its slice height or to where the
    candidate's own lowest drone is on the floor, as the viewpoints would place it);
    camera, spec : the formation's; min_separation_m : the drones' minimum separation;
    range_m : how far an axis may meet the structure.
    """
    lead = np.asarray(viewpoints.positions_m, dtype=np.float64).reshape(-1, 3)
    lk = np.asarray(viewpoints.look, dtype=np.float64).reshape(-1, 3)
    floor = (viewpoints.height_report or {}).get("floor_z_m")
    z0 = _slice_z(viewpoints)
    step_w, step_h = paper_steps(camera, spec)
    need = min_separation_m + SEPARATION_MARGIN_M
    kw_all = _scales(step_w, spec.cols, need)
    kh_all = _scales(step_h, spec.rows, need)
    frames = formation_frames(lk, tilt=True).frames
    axes = np.repeat(frames[:, :, 0], spec.rows * spec.cols, axis=0)
    base = make_formation(camera, spec).offsets_m
    rows = []
    for kw in kw_all:
        for kh in kh_all:
            off = base * np.array([1.0, kw, kh])
            rel = np.einsum("nij,kj->nki", frames, off)
            p = lead.copy()
            if floor is not None and len(p):
                p[:, 2] = np.minimum(p[:, 2], np.maximum(z0, float(floor) - rel[:, :, 2].min(axis=1)))
            cams = (p[:, None, :] + rel).reshape(-1, 3)
            hit, _, _ = axis_hits(index, face_normals, cams, axes, range_m=range_m)
            f = make_formation(camera, spec, scale_w=float(kw), scale_h=float(kh))
            rows.append((float(hit.mean()) if len(hit) else 0.0, f.w_f_m * f.h_f_m, float(kw), float(kh), f))
    best = max(r[0] for r in rows)
    ok = [r for r in rows if r[0] >= best - SCORE_SLACK - 1e-12]
    score, _, kw, kh, f = max(ok, key=lambda r: (round(r[1], 6), r[2], r[3]))
    paper = next(r for r in rows if r[2] == 1.0 and r[3] == 1.0)
    return SpacingChoice(scale_w=kw, scale_h=kh, step_w_m=step_w * kw, step_h_m=step_h * kh, w_f_m=f.w_f_m,
                         h_f_m=f.h_f_m, score=score, paper_score=paper[0], candidates=len(rows))


def spacing_report(choice: SpacingChoice, *, spacing: str, paper_w_f_m: float, paper_h_f_m: float,
                   structure_m: tuple[float, float, float], no_structure: int | None,
                   followers: int | None) -> dict[str, Any]:
    """JSON-able figures and the one-line message of the spacing (report.json ``spacing``).

    spacing : the scenario's ``formation.spacing``; paper_w_f_m, paper_h_f_m : the paper's
    formation footprint; structure_m : the model's extents (x, y, z); no_structure,
    followers : follower cameras without structure in their footprint, of how many (None
    if not known).
    """
    width = float(min(structure_m[0], structure_m[1]))
    wider = not choice.is_paper and choice.score - choice.paper_score >= WIDER_GAIN - 1e-12
    r = lambda x: round(float(x), 3)  # noqa: E731
    out: dict[str, Any] = {
        "spacing": spacing,
        "wider_than_structure": wider,
        "structure_width_m": r(width),
        "structure_height_m": r(structure_m[2]),
        "paper": {"w_f_m": r(paper_w_f_m), "h_f_m": r(paper_h_f_m), "axes_on_structure": r(choice.paper_score)},
        "auto": {"scale_w": r(choice.scale_w), "scale_h": r(choice.scale_h), "step_w_m": r(choice.step_w_m),
                 "step_h_m": r(choice.step_h_m), "w_f_m": r(choice.w_f_m), "h_f_m": r(choice.h_f_m),
                 "axes_on_structure": r(choice.score)},
        "candidates": choice.candidates,
        "message": None,
    }
    if not wider:
        return out
    seen = "" if no_structure is None else f"{no_structure} of {followers} follower cameras see no structure; "
    verb = "spaces" if spacing == "auto" else "would space"
    now = "paper spacing" if spacing == "auto" else "now"
    out["message"] = (
        f"the formation's footprint ({paper_w_f_m:.0f} m x {paper_h_f_m:.0f} m) is wider than the structure "
        f"({width:.0f} m across, {structure_m[2]:.0f} m high): {seen}formation.spacing: auto {verb} the drones "
        f"{choice.step_w_m:.1f} m x {choice.step_h_m:.1f} m apart (formation footprint {choice.w_f_m:.0f} m x "
        f"{choice.h_f_m:.0f} m), putting {100 * choice.score:.0f} % of the follower axes on the structure "
        f"({now}: {100 * choice.paper_score:.0f} %)"
    )
    return out


__all__ = ["GRID", "SCORE_SLACK", "SEPARATION_MARGIN_M", "WIDER_GAIN", "SpacingChoice", "choose_spacing",
           "spacing_report"]
