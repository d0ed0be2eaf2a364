"""The flown paths over the planned ones, as a PNG (:func:`plot_flight`)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def plot_flight(tracks: dict[int, dict[str, np.ndarray]], planned: list, path: Path,
                *, structure_enu: np.ndarray | None = None) -> None:
    """Flown paths (solid) over planned ones (dashed): top view and side view (PNG),
    written atomically. ``structure_enu`` : (n, 3) float, the model's vertices in ENU,
    drawn as its outline (convex hull) when given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 6))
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
