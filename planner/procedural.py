"""Procedural structures built in code (no model file needed).

Each model is a union of axis-aligned boxes whose outer surface is extracted on the
grid of the boxes' own coordinates, so the result is one clean, watertight mesh with
no internal faces (no boolean engine needed), in metres, z up, lowest point at z = 0.

* ``small_tower``: the built-in default, an L-shaped building: a 40 m x 20 m wing
  48 m tall and a 20 m x 20 m wing 30 m tall. It plans in a few seconds.
* ``twin_tower``: like the paper's scenario 2, overall 119.14 m x 242.61 m x 669.75 m:
  two 119.14 m x 90 m towers (669.75 m and 600 m tall) 62.61 m apart, joined by a
  30 m wide, 30 m high bridge from z = 310 m to 340 m.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh

from planner.errors import ModelError

Box = tuple[float, float, float, float, float, float]  # xmin, xmax, ymin, ymax, zmin, zmax


def box_union(boxes: list[Box], *, subdivide_m: float | None = None) -> trimesh.Trimesh:
    """Outer surface of a union of axis-aligned boxes as one watertight triangle mesh.

    boxes : list of ``(xmin, xmax, ymin, ymax, zmin, zmax)`` in metres.
    subdivide_m : if given, extra grid lines every ``subdivide_m`` so faces are at most
        that large (used by the scale benchmark to make dense meshes).
    """
    b = np.asarray(boxes, dtype=float)
    axes = []
    for k in range(3):
        coords = np.unique(np.concatenate([b[:, 2 * k], b[:, 2 * k + 1]]))
        if subdivide_m:
            n = int(np.ceil((coords[-1] - coords[0]) / subdivide_m))
            coords = np.unique(np.concatenate([coords, np.linspace(coords[0], coords[-1], n + 1)]))
        axes.append(coords)
    centres = [0.5 * (a[1:] + a[:-1]) for a in axes]
    cx, cy, cz = np.meshgrid(*centres, indexing="ij")
    occ = np.zeros(cx.shape, dtype=bool)
    for x0, x1, y0, y1, z0, z1 in b:
        occ |= (cx > x0) & (cx < x1) & (cy > y0) & (cy < y1) & (cz > z0) & (cz < z1)
    padded = np.pad(occ, 1)
    faces_v: list[np.ndarray] = []
    nx, ny, nz = (len(a) for a in axes)

    def vid(i, j, k):
        return (i * ny + j) * nz + k

    for axis in range(3):
        diff = np.diff(padded.astype(np.int8), axis=axis)
        # keep the cells of the un-padded grid in the two other axes
        sl = [slice(1, -1)] * 3
        sl[axis] = slice(None)
        diff = diff[tuple(sl)]
        for sign in (1, -1):  # +1: empty -> full along +axis, the face looks to -axis
            idx = np.argwhere(diff == sign)
            if len(idx) == 0:
                continue
            # idx[:, axis] is the grid-line index of the face along `axis`
            a, o1, o2 = axis, (axis + 1) % 3, (axis + 2) % 3
            base = np.zeros((len(idx), 3), dtype=np.int64)
            base[:, a] = idx[:, a]
            base[:, o1] = idx[:, o1]
            base[:, o2] = idx[:, o2]
            corners = []
            for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
                c = base.copy()
                c[:, o1] += d1
                c[:, o2] += d2
                corners.append(vid(c[:, 0], c[:, 1], c[:, 2]))
            q = np.stack(corners, axis=1)
            if sign == 1:  # outward normal is -axis: reverse the (o1, o2) winding
                q = q[:, ::-1]
            faces_v.append(np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    vertices = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.concatenate(faces_v), process=True)
    mesh.remove_unreferenced_vertices()
    return mesh


def small_tower(*, subdivide_m: float | None = None) -> trimesh.Trimesh:
    """The built-in default: an L-shaped building, 40 x 40 m footprint, 48 m tall."""
    return box_union(
        [(0.0, 40.0, 0.0, 20.0, 0.0, 48.0), (0.0, 20.0, 20.0, 40.0, 0.0, 30.0)],
        subdivide_m=subdivide_m,
    )


def twin_tower(*, subdivide_m: float | None = None) -> trimesh.Trimesh:
    """Twin tower like the paper's scenario 2: 119.14 x 242.61 x 669.75 m, bridge at 310-340 m."""
    x, depth, gap = 119.14, 90.0, 62.61
    y2 = depth + gap
    return box_union(
        [
            (0.0, x, 0.0, depth, 0.0, 669.75),
            (0.0, x, y2, y2 + depth, 0.0, 600.0),
            (x / 2 - 15.0, x / 2 + 15.0, depth, y2, 310.0, 340.0),
        ],
        subdivide_m=subdivide_m,
    )


PROCEDURAL: dict[str, Callable[..., trimesh.Trimesh]] = {
    "small_tower": small_tower,
    "twin_tower": twin_tower,
}


def build(name: str, **kwargs) -> trimesh.Trimesh:
    """Build a procedural model by name (``small_tower``, ``twin_tower``)."""
    try:
        fn = PROCEDURAL[name]
    except KeyError:
        raise ModelError(
            f"unknown procedural model {name!r} (allowed: {', '.join(PROCEDURAL)})"
        ) from None
    return fn(**kwargs)
