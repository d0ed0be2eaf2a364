"""A PNG of the drone paths around the model (matplotlib, Agg backend, no display)."""

from __future__ import annotations

import io

import numpy as np

#: Most mesh faces drawn in the 3D view (a random subset beyond that, fixed seed).
MAX_FACES = 4000
MAX_POINTS = 20000


def render_missions_png(mesh, sorties, *, title: str = "", dpi: int = 110) -> bytes:
    """Render every drone's path (all sorties) around the model.

    Parameters
    ----------
    mesh : trimesh.Trimesh or anything with ``vertices`` (and maybe ``faces``)
    sorties : list of mission.paths.sorties.SortiePath
    title : str
    dpi : int

    Returns
    -------
    bytes
        The PNG image: a 3D view and a top view side by side.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = Figure(figsize=(13, 6.2), dpi=dpi)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    faces = getattr(mesh, "faces", None)
    rng = np.random.default_rng(0)
    if faces is not None and len(faces):
        f = np.asarray(faces)
        if len(f) > MAX_FACES:
            f = f[rng.choice(len(f), MAX_FACES, replace=False)]
        coll = Poly3DCollection(verts[f], facecolor=(0.7, 0.7, 0.72, 0.35), edgecolor=(0.4, 0.4, 0.4, 0.15), linewidth=0.2)
        ax3.add_collection3d(coll)
    else:
        v = verts if len(verts) <= MAX_POINTS else verts[rng.choice(len(verts), MAX_POINTS, replace=False)]
        ax3.scatter(v[:, 0], v[:, 1], v[:, 2], s=0.5, c="0.6")
    if faces is not None and len(faces):
        from matplotlib.collections import PolyCollection

        f = np.asarray(faces)
        if len(f) > 4 * MAX_FACES:
            f = f[rng.choice(len(f), 4 * MAX_FACES, replace=False)]
        ax2.add_collection(PolyCollection(verts[f][:, :, :2], facecolor="0.8", edgecolor="none", alpha=0.6))
    else:
        top = verts if len(verts) <= MAX_POINTS else verts[rng.choice(len(verts), MAX_POINTS, replace=False)]
        ax2.scatter(top[:, 0], top[:, 1], s=0.5, c="0.7")
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]
    all_pts = [verts]
    for s in sorties:
        n_uav = s.points_m.shape[0]
        for i in range(n_uav):
            p = s.points_m[i]
            c = colors[i % len(colors)]
            ls = "-" if s.index == 1 else "--"
            label = f"UAV {i + 1}" if s.index == 1 else None
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], ls, color=c, lw=1.0, label=label)
            insp = np.asarray(s.photo[i])
            ax3.scatter(p[insp, 0], p[insp, 1], p[insp, 2], s=4, color=c)
            ax2.plot(p[:, 0], p[:, 1], ls, color=c, lw=0.9, label=label)
            ax2.plot(p[0, 0], p[0, 1], "^", color=c, ms=6)
            all_pts.append(p)
    allp = np.vstack(all_pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2 + 1.0
    ax3.set_xlim(mid[0] - half, mid[0] + half)
    ax3.set_ylim(mid[1] - half, mid[1] + half)
    ax3.set_zlim(max(lo[2], mid[2] - half), max(lo[2], mid[2] - half) + 2 * half)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize=8)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title("top view (triangles: launch points)", fontsize=9)
    ax2.grid(True, lw=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


__all__ = ["render_missions_png"]
