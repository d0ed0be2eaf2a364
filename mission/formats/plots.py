"""Planning figures as PNG (matplotlib, Agg canvas; no global backend change).

* ``viewpoints.png``: the model with its viewpoints and look vectors (paper fig. 6).
* ``inspection_path.png``: the leader's path in visiting order (paper fig. 7).
* ``convergence.png``: best cost per iteration of each solver run (paper fig. 8).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

MAX_DRAWN_FACES = 6000


def _figure(size=(8, 7)) -> Figure:
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _draw_mesh(ax, mesh: Any) -> None:
    faces = mesh.faces
    if len(faces) > MAX_DRAWN_FACES:  # thin out deterministically: big faces first
        keep = np.argsort(-mesh.area_faces)[:MAX_DRAWN_FACES]
        faces = faces[np.sort(keep)]
    v = mesh.vertices
    ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=faces, color="lightgray",
                    alpha=0.35, linewidth=0.1, edgecolor="gray", shade=True)


def _equal(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(max(0.0, c[2] - r) if lo[2] >= 0 else c[2] - r, c[2] + r)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def plot_viewpoints(mesh: Any, viewpoints: Any, path: Path, *, title: str = "") -> None:
    """The model, its viewpoints (coloured by layer) and look vectors."""
    fig = _figure()
    ax = fig.add_subplot(projection="3d")
    _draw_mesh(ax, mesh)
    p, lk = viewpoints.positions_m, viewpoints.look
    if len(p):
        sc = ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=viewpoints.layer, cmap="viridis", s=12, depthshade=False)
        scale = 0.4 * float(np.linalg.norm(p - mesh.bounds.mean(axis=0), axis=1).mean()) / 5
        ax.quiver(p[:, 0], p[:, 1], p[:, 2], lk[:, 0], lk[:, 1], lk[:, 2], length=scale,
                  color="crimson", linewidth=0.6)
        fig.colorbar(sc, ax=ax, shrink=0.6, label="layer")
    _equal(ax, np.vstack([mesh.vertices, p]) if len(p) else mesh.vertices)
    ax.set_title(title or f"{len(p)} viewpoints")
    fig.savefig(path)


def plot_path(mesh: Any, points_m: np.ndarray, path: Path, *, home_m: np.ndarray | None = None,
              title: str = "") -> None:
    """The leader's inspection path in visiting order (start green, end red)."""
    fig = _figure()
    ax = fig.add_subplot(projection="3d")
    _draw_mesh(ax, mesh)
    p = np.asarray(points_m)
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "-", color="tab:blue", linewidth=1.0)
    ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=6, color="tab:blue", depthshade=False)
    ax.scatter(*p[0], s=50, color="green", label="start", depthshade=False)
    ax.scatter(*p[-1], s=50, color="red", label="end", depthshade=False)
    pts = [mesh.vertices, p]
    if home_m is not None:
        ax.scatter(*home_m, s=50, marker="^", color="black", label="home", depthshade=False)
        pts.append(np.asarray(home_m)[None])
    ax.legend(loc="upper left")
    _equal(ax, np.vstack(pts))
    ax.set_title(title or "inspection path")
    fig.savefig(path)


def plot_convergence(results: dict[str, list[Any]], path: Path) -> None:
    """Best cost per iteration for every run of every solver (BAF as a flat line)."""
    fig = _figure((8, 5))
    ax = fig.add_subplot()
    colors = {"aco": "tab:blue", "aco-paper": "tab:orange", "baf": "tab:gray"}
    longest = max((len(r.history) for runs in results.values() for r in runs), default=1)
    for name, runs in results.items():
        for k, r in enumerate(runs):
            h = np.asarray(r.history, dtype=float)
            label = name if k == 0 else None
            if name == "baf" or len(h) == 1:
                ax.axhline(h[-1], color=colors.get(name, "k"), linestyle="--", label=label)
            else:
                ax.plot(np.arange(1, len(h) + 1), h, color=colors.get(name, None), alpha=0.7,
                        linewidth=1.0, label=label)
    finals = [float(np.asarray(r.history)[-1]) for runs in results.values() for r in runs]
    if finals:  # the first iterations of the paper's ACO are far above: zoom on the end
        lo, hi = min(finals), max(finals)
        ax.set_ylim(lo - 0.03 * lo, max(1.3 * lo, hi + 0.05 * hi))
    ax.set_xlim(1, max(longest, 2))
    ax.set_xlabel("iteration")
    ax.set_ylabel("best cost J")
    ax.set_title("best cost per iteration")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.savefig(path)
