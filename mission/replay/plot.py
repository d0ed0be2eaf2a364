"""The flown paths over the planned ones and the surface imaged, as a PNG (:func:`plot_flight`)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


#: Surface samples drawn at most in the coverage panel (a seeded subset beyond).
MAX_PLOT_SAMPLES = 12000


def plot_flight(tracks: dict[int, dict[str, np.ndarray]], planned: list, path: Path,
                *, structure_enu: np.ndarray | None = None, coverage: dict[str, np.ndarray] | None = None) -> None:
    """Flown paths (solid) over planned ones (dashed): top view and side view (PNG),
    written atomically. ``structure_enu`` : (n, 3) float, the model's vertices in ENU,
    drawn as its outline (convex hull) when given. ``coverage``: ``samples_enu``,
    ``normals_enu`` (n, 3) float and ``imaged`` (n,) bool
    (:func:`mission.replay.coverage.flown_coverage`): two more panels, the surface
    imaged (green) and missed (red) seen from the south-west and from the north-east
    (each draws the samples facing it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with_cov = bool(coverage) and len(coverage.get("samples_enu", ())) > 0
    rows = 2 if with_cov else 1
    fig = plt.figure(figsize=(13, 6 * rows))
    ax1 = fig.add_subplot(rows, 2, 1)
    ax2 = fig.add_subplot(rows, 2, 2)
    cmap = plt.get_cmap("tab10")
    if structure_enu is not None and len(structure_enu) >= 3:
        from scipy.spatial import ConvexHull, QhullError

        for ax, (i, j) in ((ax1, (0, 1)), (ax2, (0, 2))):
            pts = structure_enu[:, [i, j]]
            try:
                hull = pts[ConvexHull(pts).vertices]
                ax.fill(hull[:, 0], hull[:, 1], color="0.8", zorder=0, label="structure" if ax is ax1 else None)
            except QhullError:
                pass
    for p in planned:
        c = cmap((p.drone_id - 1) % 10)
        for s in p.sorties:
            if len(s.enu):
                ax1.plot(s.enu[:, 0], s.enu[:, 1], "--o", color=c, ms=3, lw=0.8, alpha=0.6)
                ax2.plot(s.enu[:, 0], s.enu[:, 2], "--o", color=c, ms=3, lw=0.8, alpha=0.6)
    for d, tr in sorted(tracks.items()):
        c = cmap((d - 1) % 10)
        e = tr["enu"]
        if len(e):
            ax1.plot(e[:, 0], e[:, 1], "-", color=c, lw=1.4, label=f"uav{d} flown")
            ax2.plot(e[:, 0], e[:, 2], "-", color=c, lw=1.4)
    ax1.set_xlabel("east (m)")
    ax1.set_ylabel("north (m)")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_title("top view (dashed: planned)")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("east (m)")
    ax2.set_ylabel("up (m)")
    ax2.set_title("side view")
    if with_cov:
        for k, azim in ((3, -135.0), (4, 45.0)):
            _coverage_panel(fig.add_subplot(rows, 2, k, projection="3d"), coverage, azim_deg=azim)
    fig.tight_layout()
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent or ".", suffix=".png.tmp")
    os.close(fd)
    try:
        fig.savefig(tmp, format="png", dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)


def _coverage_panel(ax, coverage: dict[str, np.ndarray], *, azim_deg: float, elev_deg: float = 25.0) -> None:
    """The surface samples facing the viewer (at ``azim_deg``, ``elev_deg``), imaged in
    green and missed in red, in 3D; the legend gives the fractions of all samples."""
    pts, imaged = np.asarray(coverage["samples_enu"]), np.asarray(coverage["imaged"], bool)
    shares = {"imaged": imaged.mean(), "missed": 1.0 - imaged.mean()}
    span = float(np.ptp(pts, axis=0).max()) if len(pts) else 1.0
    mid = (pts.min(axis=0) + pts.max(axis=0)) / 2 if len(pts) else np.zeros(3)  # equal scales, all in view
    a, e = np.radians(azim_deg), np.radians(elev_deg)
    towards_viewer = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    facing = np.asarray(coverage["normals_enu"]) @ towards_viewer > 0.0
    pts, imaged = pts[facing], imaged[facing]
    if len(pts) > MAX_PLOT_SAMPLES:
        keep = np.random.default_rng(0).choice(len(pts), MAX_PLOT_SAMPLES, replace=False)
        pts, imaged = pts[keep], imaged[keep]
    for mask, colour, label in ((~imaged, "tab:red", "missed"), (imaged, "tab:green", "imaged")):
        ax.scatter(pts[mask, 0], pts[mask, 1], pts[mask, 2], s=1.5, c=colour,
                   label=f"{label} ({shares[label]:.0%} of the surface)", depthshade=False)
    for setter, m in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid):
        setter(m - span / 2, m + span / 2)
    ax.view_init(elev=elev_deg, azim=azim_deg)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up (m)")
    side = "south-west" if np.cos(np.radians(azim_deg)) < 0 and np.sin(np.radians(azim_deg)) < 0 else "north-east"
    ax.set_title(f"surface imaged by the photos, seen from the {side}")
    ax.legend(fontsize=8, markerscale=6)
