"""``formation.spacing: auto``: a formation no wider than the structure it inspects.

The paper spaces the cameras so that neighbouring footprints just overlap (eqs. 1-3:
23.5 m across and 15.6 m up for its 2 x 2 at d = 20 m, a 48 m x 34 m formation
footprint). Next to a structure narrower or lower than that, the outer cameras look past
it. A tighter spacing keeps their footprints on the structure; the overlaps of eqs. 1-4
are minimums, so a smaller spacing only adds overlap (and viewpoints: the viewpoint
spacing follows the formation footprint, eq. 4).

The rule (:func:`choose_spacing`), deterministic: **the outer cameras' axes stay
:data:`EDGE_M` inside the structure's section at three quarters of the viewpoints.**

1. At every viewpoint (made at the paper's spacing) the structure's width across the
   formation and its height up it are measured: rays parallel to the leader's look,
   from points :data:`SCAN_STEP_M` apart along the formation's left (and up) axis
   through the leader, up to the viewpoints' range; the height is the longest run of
   rays that meet the structure, the width the longest run across at the middle of that
   height (a leader lifted over a low end still measures it). The scan reaches a whole formation
   footprint (+ edges) to each side, so a leader at a corner or the end of a wall, where
   the run is cut on one side only, still finds a wide wall wide enough: widths, not the
   cameras' positions, are measured (the paper's formation hanging past a corner is a
   matter of where the viewpoints fall, not of the structure being narrow).
2. The scale across is ``(W - 2 EDGE_M) / ((cols - 1) step_w)``, up
   ``(H - 2 EDGE_M) / ((rows - 1) step_h)``, each in (0, 1]; the spacing takes the
   :data:`QUANTILE` (25th percentile) of them over the viewpoints, so that the formation
   fits three quarters of them.
3. Never closer than ``min_separation_m + SEPARATION_MARGIN_M`` between neighbours (the
   per-drone aim's moves and the legs between viewpoints need the margin), and 1 on an
   axis with one column (row).

On a structure wider and taller than the formation everywhere the paper's spacing is
kept. :func:`spacing_report` says whether the formation is wider than the structure
(the rule's spacing is tighter than the paper's) and what ``auto`` does or would do,
with the share of follower axes (along the leader's look, as in the paper) that meet
the structure at both spacings, for report.json and ``plan-mission``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.footprint import axis_hits
from planner.formation import Camera, FormationSpec, formation_frames, make_formation, paper_steps
from planner.raycast import SegmentIndex
from planner.viewpoints import Viewpoints

#: The outer cameras' axes are kept this far inside the structure's section.
EDGE_M = 2.0
#: Spacing of the parallel rays that measure the section.
SCAN_STEP_M = 0.5
#: The formation fits this quantile of the viewpoints' sections.
QUANTILE = 25.0
#: Neighbours are kept at least this much more than the minimum separation apart.
SEPARATION_MARGIN_M = 3.0


@dataclass(frozen=True)
class SpacingChoice:
    """The spacing :func:`choose_spacing` picked, and what it measured.

    scale_w, scale_h : fractions of the paper's neighbour steps (1: the paper's).
    step_w_m, step_h_m : the neighbour distances across and up the formation.
    w_f_m, h_f_m : the formation footprint at that spacing.
    width_m, height_m : the structure's section across and up the formation at the
        :data:`QUANTILE` of the viewpoints (capped by the scan: ``scan_w_m``, ``scan_h_m``).
    axes_on_structure, paper_axes_on_structure : the share of follower axes (along the
        leader's look) that meet the structure at the chosen and at the paper's spacing.
    """

    scale_w: float
    scale_h: float
    step_w_m: float
    step_h_m: float
    w_f_m: float
    h_f_m: float
    width_m: float
    height_m: float
    scan_w_m: float
    scan_h_m: float
    axes_on_structure: float
    paper_axes_on_structure: float

    @property
    def is_paper(self) -> bool:
        return self.scale_w == 1.0 and self.scale_h == 1.0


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


def _runs(index: SegmentIndex, lead: np.ndarray, frames: np.ndarray, column: int, half_m: float,
          range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The longest run of rays along each look, offset along the frame's ``column`` axis
    within +-half_m, that meet the structure: its length (n,) float (0: none) and the
    offset of its middle (n,) float."""
    m = int(np.ceil(half_m / SCAN_STEP_M))
    s = np.arange(-m, m + 1) * SCAN_STEP_M
    a = (lead[:, None, :] + s[None, :, None] * frames[:, None, :, column]).reshape(-1, 3)
    b = a + range_m * np.repeat(frames[:, :, 0], len(s), axis=0)
    _, tri = index.first_hits(a, b)
    hit = (tri >= 0).reshape(len(lead), len(s))
    length, mid = np.zeros(len(lead)), np.zeros(len(lead))
    for k in range(len(lead)):
        edges = np.diff(np.r_[0, hit[k].astype(np.int8), 0])
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        if len(starts):
            j = int(np.argmax(stops - starts))
            length[k] = (stops[j] - starts[j]) * SCAN_STEP_M
            mid[k] = 0.5 * (s[starts[j]] + s[stops[j] - 1])
    return length, mid


def _axes_on(index, face_normals, lead, frames, offsets, range_m, floor, z0) -> float:
    """Share of the cameras at ``offsets`` along the leader's look that meet the structure."""
    rel = np.einsum("nij,kj->nki", frames, offsets)
    p = lead.copy()
    if floor is not None and len(p):  # the leader no higher than this formation needs
        p[:, 2] = np.minimum(p[:, 2], np.maximum(z0, float(floor) - rel[:, :, 2].min(axis=1)))
    cams = (p[:, None, :] + rel).reshape(-1, 3)
    hit, _, _ = axis_hits(index, face_normals, cams, np.repeat(frames[:, :, 0], len(offsets), axis=0),
                          range_m=range_m)
    return float(hit.mean()) if len(hit) else 0.0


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
    made at the paper's spacing; camera, spec : the formation's; min_separation_m : the
    drones' minimum separation; range_m : how far the structure is looked for.
    """
    lead = np.asarray(viewpoints.positions_m, dtype=np.float64).reshape(-1, 3)
    frames = formation_frames(np.asarray(viewpoints.look, dtype=np.float64).reshape(-1, 3), tilt=True).frames
    step_w, step_h = paper_steps(camera, spec)
    paper = make_formation(camera, spec)
    need = min_separation_m + SEPARATION_MARGIN_M
    # scanned a formation footprint (+ edges) to each side: a leader at the very end of a
    # wall still finds the wall as wide as the formation (the run is cut on one side only)
    half_w, half_h = paper.w_f_m + 2 * EDGE_M, paper.h_f_m + 2 * EDGE_M
    scales, sizes = [], []
    height, mid = _runs(index, lead, frames, 2, half_h, range_m) if len(lead) else (np.zeros(0), np.zeros(0))
    # across at the middle of the structure's height (a lifted leader may look over a low end)
    width, _ = _runs(index, lead + mid[:, None] * frames[:, :, 2], frames, 1, half_w, range_m) if len(lead) \
        else (np.zeros(0), None)
    for size, n, step, half in ((width, spec.cols, step_w, half_w), (height, spec.rows, step_h, half_h)):
        ok = size > 0
        q = float(np.percentile(size[ok], QUANTILE)) if ok.any() else 2 * half
        sizes.append(q)
        if n <= 1:
            scales.append(1.0)
            continue
        k = (q - 2 * EDGE_M) / ((n - 1) * step)
        scales.append(float(np.clip(round(k, 6), min(1.0, need / step), 1.0)))
    kw, kh = scales
    chosen = make_formation(camera, spec, scale_w=kw, scale_h=kh)
    floor = (viewpoints.height_report or {}).get("floor_z_m")
    z0 = _slice_z(viewpoints)
    on = _axes_on(index, face_normals, lead, frames, chosen.offsets_m, range_m, floor, z0)
    on_paper = _axes_on(index, face_normals, lead, frames, paper.offsets_m, range_m, floor, z0)
    return SpacingChoice(scale_w=kw, scale_h=kh, step_w_m=step_w * kw, step_h_m=step_h * kh, w_f_m=chosen.w_f_m,
                         h_f_m=chosen.h_f_m, width_m=sizes[0], height_m=sizes[1], scan_w_m=2 * half_w,
                         scan_h_m=2 * half_h, axes_on_structure=on, paper_axes_on_structure=on_paper)


def spacing_report(choice: SpacingChoice, *, spacing: str, paper_w_f_m: float, paper_h_f_m: float,
                   no_structure: int | None, followers: int | None) -> dict[str, Any]:
    """JSON-able figures and the one-line message of the spacing (report.json ``spacing``).

    spacing : the scenario's ``formation.spacing``; paper_w_f_m, paper_h_f_m : the paper's
    formation footprint; no_structure, followers : follower cameras without structure in
    their footprint, of how many (None if not known).
    """
    wider = not choice.is_paper
    r = lambda x: round(float(x), 3)  # noqa: E731
    out: dict[str, Any] = {
        "spacing": spacing,
        "wider_than_structure": wider,
        "rule": f"outer axes {EDGE_M:g} m inside the structure's section at {100 - QUANTILE:.0f} % of the viewpoints",
        "structure_width_m": r(choice.width_m),
        "structure_height_m": r(choice.height_m),
        "scan_m": [r(choice.scan_w_m), r(choice.scan_h_m)],
        "paper": {"w_f_m": r(paper_w_f_m), "h_f_m": r(paper_h_f_m),
                  "axes_on_structure": r(choice.paper_axes_on_structure)},
        "auto": {"scale_w": r(choice.scale_w), "scale_h": r(choice.scale_h), "step_w_m": r(choice.step_w_m),
                 "step_h_m": r(choice.step_h_m), "w_f_m": r(choice.w_f_m), "h_f_m": r(choice.h_f_m),
                 "axes_on_structure": r(choice.axes_on_structure)},
        "message": None,
    }
    if not wider:
        return out
    seen = "" if no_structure is None else f"{no_structure} of {followers} follower cameras see no structure; "
    verb = "spaces" if spacing == "auto" else "would space"
    now = "paper spacing" if spacing == "auto" else "now"
    size = []
    if choice.scale_w < 1.0:
        size.append(f"{choice.width_m:.0f} m across")
    if choice.scale_h < 1.0:
        size.append(f"{choice.height_m:.0f} m high")
    out["message"] = (
        f"the formation's footprint ({paper_w_f_m:.0f} m x {paper_h_f_m:.0f} m) is wider than the structure "
        f"({', '.join(size)}): {seen}formation.spacing: auto {verb} the drones {choice.step_w_m:.1f} m x "
        f"{choice.step_h_m:.1f} m apart (formation footprint {choice.w_f_m:.0f} m x {choice.h_f_m:.0f} m), "
        f"putting {100 * choice.axes_on_structure:.0f} % of the follower axes on the structure "
        f"({now}: {100 * choice.paper_axes_on_structure:.0f} %)"
    )
    return out


__all__ = ["EDGE_M", "QUANTILE", "SCAN_STEP_M", "SEPARATION_MARGIN_M", "SpacingChoice", "choose_spacing",
           "spacing_report"]
