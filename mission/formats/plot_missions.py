"""``missions.png``: every drone's mission over the model, one column per drone
(:func:`render_missions_png`; matplotlib, Agg canvas, no display).

Each column shows one drone: on top the plan view (x, y), below the side view (the
model's longer horizontal axis against z, seen from the other one). In each: the model's
silhouette (grey, decimated to :data:`MAX_DRAWN_TRIANGLES` for drawing), the drone's path
per sortie in its colour (inspection legs solid, take-off, transit and return legs thin;
sorties told apart by line style), a dot at every photo waypoint with an arrow along the
camera's axis (projected into the view, :data:`AXIS_FRACTION` of the working distance d
long), its launch point (a triangle; the other drones' launch points small and grey).
All plan views share their axes, and so do all side views, so the columns compare.
Everything is read from missions.json (:mod:`mission.formats.mission_view`), so per-drone
headings and gimbal angles are drawn as planned. The paper's figures stay in
:mod:`mission.formats.plots`.
"""

from __future__ import annotations

import io

import numpy as np

from mission.formats.mission_view import MissionView, SortieTrack, drone_colour

#: The model's triangles drawn per view (a bigger model is decimated for the picture).
MAX_DRAWN_TRIANGLES = 8000
#: Camera arrows are this fraction of d long (a full d clutters the plan view).
AXIS_FRACTION = 0.5
#: Drones per row of columns.
COLUMNS = 4
_SORTIE_STYLES = ("-", "--", ":", "-.")
_INSPECT = {"inspect"}


def _silhouette(ax, v2: np.ndarray, faces: np.ndarray) -> None:
    from matplotlib.collections import PolyCollection

    if len(faces):
        ax.add_collection(PolyCollection(v2[faces], facecolor="0.78", edgecolor="0.78", linewidth=0.2,
                                         rasterized=True, zorder=1))


def _draw_track(ax, tr: SortieTrack, axes_m: np.ndarray, ix: int, iy: int, d_m: float, style: str) -> None:
    c = drone_colour(tr.drone_id)
    p = tr.points_m
    insp = np.array([k in _INSPECT for k in tr.kinds])
    # every leg thin; legs between two inspection waypoints bold
    ax.plot(p[:, ix], p[:, iy], style, color=c, lw=0.7, alpha=0.6, zorder=3)
    seg = insp[:-1] & insp[1:]
    if seg.any():
        xs = np.full((seg.sum(), 3), np.nan)
        ys = np.full((seg.sum(), 3), np.nan)
        j = np.flatnonzero(seg)
        xs[:, 0], xs[:, 1] = p[j, ix], p[j + 1, ix]
        ys[:, 0], ys[:, 1] = p[j, iy], p[j + 1, iy]
        ax.plot(xs.ravel(), ys.ravel(), style, color=c, lw=1.6, zorder=4)
    ph = np.flatnonzero(tr.photo)
    if len(ph):
        a = axes_m[ph] * (AXIS_FRACTION * d_m)
        ax.quiver(p[ph, ix], p[ph, iy], a[:, ix], a[:, iy], angles="xy", scale_units="xy", scale=1.0,
                  color=c, width=0.004, headwidth=3.5, headlength=4, alpha=0.85, zorder=5)
        ax.plot(p[ph, ix], p[ph, iy], "o", ms=2.6, color=c, mec="k", mew=0.3, zorder=6)


def _limits(pts: np.ndarray, pad: float) -> tuple[tuple[float, float], tuple[float, float]]:
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def render_missions_png(mesh, view: MissionView, *, axis_length_m: float, title: str = "", dpi: int = 100) -> bytes:
    """Render the mission picture (see the module docstring).

    Parameters
    ----------
    mesh : trimesh.Trimesh (``vertices`` (n, 3), ``faces`` (k, 3)) in the planning frame.
    view : MissionView
        The missions.json document (:func:`mission.formats.mission_view.mission_view`).
    axis_length_m : float
        The working distance d (the camera arrows are :data:`AXIS_FRACTION` of it).
    title : str
    dpi : int

    Returns
    -------
    bytes : the PNG image.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from mission.formats.scene import model_triangles

    verts, faces = model_triangles(mesh.vertices, mesh.faces, max_triangles=MAX_DRAWN_TRIANGLES)
    ext = np.ptp(np.asarray(mesh.vertices), axis=0) if len(mesh.vertices) else np.ones(3)
    side = 0 if ext[0] >= ext[1] else 1  # the side view's horizontal axis: the model's longer one
    ids = view.drone_ids
    ncol = min(COLUMNS, len(ids))
    groups = -(-len(ids) // ncol)
    all_pts = np.vstack([verts] + [t.points_m for t in view.tracks] if len(verts) else [t.points_m for t in view.tracks])
    pad = 0.05 * float(np.ptp(all_pts, axis=0).max() or 1.0)
    top_lim = _limits(all_pts[:, [0, 1]], pad)
    side_lim = _limits(all_pts[:, [side, 2]], pad)
    # each view's row as tall as its aspect needs (a tall tower's side view gets a tall row)
    ratios = [min(3.0, max(0.3, (lim[1][1] - lim[1][0]) / (lim[0][1] - lim[0][0]))) for lim in (top_lim, side_lim)]
    col_in = 4.1
    fig = Figure(figsize=(col_in * ncol, (col_in * sum(ratios) + 1.0) * groups + 0.6), dpi=dpi)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2 * groups, ncol, height_ratios=ratios * groups)
    ax0_top = ax0_side = None
    for n, did in enumerate(ids):
        g, col = divmod(n, ncol)
        top = fig.add_subplot(grid[2 * g, col], sharex=ax0_top, sharey=ax0_top)
        sid = fig.add_subplot(grid[2 * g + 1, col], sharex=ax0_side, sharey=ax0_side)
        ax0_top, ax0_side = ax0_top or top, ax0_side or sid
        _silhouette(top, verts[:, [0, 1]], faces)
        _silhouette(sid, verts[:, [side, 2]], faces)
        tracks = view.tracks_of(did)
        photos = 0
        dist = 0.0
        for k, tr in enumerate(tracks):
            style = _SORTIE_STYLES[k % len(_SORTIE_STYLES)]
            axes_m = tr.camera_axis_m(view.origin)
            _draw_track(top, tr, axes_m, 0, 1, axis_length_m, style)
            _draw_track(sid, tr, axes_m, side, 2, axis_length_m, style)
            photos += int(tr.photo.sum())
            dist += float(np.linalg.norm(np.diff(tr.points_m, axis=0), axis=1).sum())
        i = ids.index(did)
        others = [j for j in range(len(ids)) if j != i]
        for ax, (a, b) in ((top, (0, 1)), (sid, (side, 2))):
            if others:
                ax.plot(view.launch_m[others, a], view.launch_m[others, b], "^", ms=4, color="0.55", zorder=6)
            ax.plot(view.launch_m[i, a], view.launch_m[i, b], "^", ms=9, color=drone_colour(did), mec="k",
                    mew=0.8, zorder=7)
            ax.set_aspect("equal", adjustable="box")
            ax.grid(True, lw=0.3, alpha=0.6)
            ax.tick_params(labelsize=7)
        top.set_title(f"uav{did}: {len(tracks)} sortie(s), {photos} photos, {dist / 1000:.2f} km", fontsize=9)
        top.set_xlabel("x [m]", fontsize=8)
        top.set_ylabel("y [m]", fontsize=8)
        sid.set_xlabel(f"{'xy'[side]} [m] (side view)", fontsize=8)
        sid.set_ylabel("z [m]", fontsize=8)
        if 1 < len(tracks) <= len(_SORTIE_STYLES):  # more sorties than line styles: no legend
            top.legend(handles=[Line2D([], [], ls=_SORTIE_STYLES[k % 4], color=drone_colour(did), lw=1.4,
                                       label=f"sortie {tr.sortie}") for k, tr in enumerate(tracks)],
                       loc="upper right", fontsize=7, framealpha=0.8)
    ax0_top.set_xlim(*top_lim[0])
    ax0_top.set_ylim(*top_lim[1])
    ax0_side.set_xlim(*side_lim[0])
    ax0_side.set_ylim(*side_lim[1])
    fig.suptitle((title + "\n" if title else "") + "bold: inspection legs, thin: take-off, transit and return; "
                 f"dots: photos, arrows: camera axis ({AXIS_FRACTION:g} d); triangles: launch points", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


__all__ = ["render_missions_png"]
