"""Real-world shapes made in the tests (issue 10), small enough to plan in seconds.

Each builder returns the true geometry (a trimesh mesh in metres, z up, base at z = 0)
the plans are judged against; the statue also returns its scan (a noisy point cloud
with a missing patch and without normals), which is what the planner is given.
"""

from __future__ import annotations

import numpy as np
import trimesh

from planner.procedural import box_union


def clock_tower() -> trimesh.Trimesh:
    """A 96 m clock tower: a 10 m x 10 m shaft 88 m high, a 12 m x 12 m clock stage at
    70-80 m, a 6 m x 6 m lantern on top. Its roof viewpoints are at about 116 m, under
    the 120 m limit; a transit layer stacked above them would not be."""
    return box_union([
        (-5, 5, -5, 5, 0, 88),
        (-6, 6, -6, 6, 70, 80),
        (-3, 3, -3, 3, 88, 96),
    ])


def panel_field(*, rows: int = 4, length_m: float = 80.0, tilt_deg: float = 45.0) -> trimesh.Trimesh:
    """A field of ``rows`` solar panels ``length_m`` long (along x) and 6 m up the slope,
    tilted ``tilt_deg`` to face south-up (-y, +z), their lower edges 1 m above the ground
    on posts, rows 12 m apart: 80 m x 40 m, wider than the formation's footprint
    (48 m x 34 m) both ways. 0.2 m thick plates."""
    parts = []
    t = np.radians(tilt_deg)
    for r in range(rows):
        plate = trimesh.creation.box(extents=(length_m, 6.0, 0.2))
        # tilt about x: the plate's +z normal turns towards -y
        rot = trimesh.transformations.rotation_matrix(t, [1, 0, 0])
        plate.apply_transform(rot)
        y0 = r * 12.0
        plate.apply_translation([0.0, y0 + 3.0 * np.cos(t), 1.0 + 3.0 * np.sin(t)])
        parts.append(plate)
        for x in np.linspace(-0.45 * length_m, 0.45 * length_m, 3):
            for s in (0.5, 5.5):  # posts under the lower and upper edges
                h = 1.0 + s * np.sin(t)
                post = trimesh.creation.box(extents=(0.3, 0.3, h))
                post.apply_translation([x, y0 + s * np.cos(t), h / 2.0])
                parts.append(post)
    mesh = trimesh.util.concatenate(parts)
    return mesh


#: The statue's parts: boxes (centre, extents) and its head (centre, radius), metres.
STATUE_BOXES = (
    ((-1.6, 0.0, 4.25), (2.2, 2.2, 8.5)),  # legs
    ((1.6, 0.0, 4.25), (2.2, 2.2, 8.5)),
    ((0.0, 0.0, 11.75), (6.0, 3.0, 6.5)),  # torso
    ((-4.2, 0.0, 11.5), (1.4, 1.4, 6.0)),  # arms, a little away from the torso
    ((4.2, 0.0, 11.5), (1.4, 1.4, 6.0)),
    ((0.0, 0.0, 15.6), (1.2, 1.2, 1.2)),  # neck
)
STATUE_HEAD = ((0.0, 0.0, 17.75), 1.75)


def statue_truth() -> trimesh.Trimesh:
    """A 19.5 m standing figure: two legs, a torso, two arms held a little away from it,
    a neck and a head (boxes and a sphere, :data:`STATUE_BOXES`), base at z = 0."""
    parts = [trimesh.creation.box(extents=e).apply_translation(c) for c, e in STATUE_BOXES]
    c, r = STATUE_HEAD
    parts.append(trimesh.creation.icosphere(subdivisions=2, radius=r).apply_translation(c))
    return trimesh.util.concatenate(parts)


def _depth_inside(pts: np.ndarray) -> np.ndarray:
    """How deep each point is inside the statue's parts (<= 0: outside all of them)."""
    depth = np.full(len(pts), -np.inf)
    for c, e in STATUE_BOXES:
        d = np.min(0.5 * np.asarray(e) - np.abs(pts - np.asarray(c)), axis=1)
        depth = np.maximum(depth, d)
    c, r = STATUE_HEAD
    return np.maximum(depth, r - np.linalg.norm(pts - np.asarray(c), axis=1))


def statue_scan(truth: trimesh.Trimesh, rng: np.random.Generator, *, points: int = 30000,
                noise_m: float = 0.05) -> np.ndarray:
    """A scan of ``truth``: ``points`` surface samples with Gaussian noise, the faces
    hidden inside the figure (where the parts overlap) not scanned, a 2 m x 2 m patch of
    the torso's back missing (scan shadow), 0.5 % stray points within a few metres;
    no normals. Returns (n, 3) float, metres."""
    pts, _ = trimesh.sample.sample_surface(truth, points * 2, seed=int(rng.integers(2**31)))
    pts = pts[_depth_inside(pts) < 0.05][:points]  # what a scanner sees
    hole = (np.abs(pts[:, 0]) < 1.0) & (pts[:, 1] > 1.45) & (np.abs(pts[:, 2] - 12.0) < 1.0)
    pts = pts[~hole]
    pts = pts + rng.normal(0.0, noise_m, pts.shape)
    stray = rng.uniform([-6, -4, 0], [6, 4, 20], (len(pts) // 200, 3))
    return np.vstack([pts, stray])


def low_block() -> trimesh.Trimesh:
    """A 30 m x 20 m x 6 m block: lower than the formation footprint (h_f 34 m)."""
    return box_union([(0, 30, 0, 20, 0, 6)])


def arcade() -> trimesh.Trimesh:
    """A 74 m x 24 m x 24 m building whose south face (-y) is an arcade: seven 6 m wide,
    10 m deep, 14 m high bays between eight 4 m piers (pockets much narrower than the
    formation's 48 m x 34 m), a solid upper storey and a roof."""
    boxes = [(0, 74, 10, 24, 0, 24), (0, 74, 0, 10, 14, 24)]
    boxes += [(10.0 * k, 10.0 * k + 4.0, 0, 10, 0, 14) for k in range(8)]
    return box_union(boxes)


__all__ = ["arcade", "clock_tower", "low_block", "panel_field", "statue_scan", "statue_truth"]
