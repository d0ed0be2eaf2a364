"""The back-and-forth baseline: layers from the bottom, sweeps, alternating direction."""

from __future__ import annotations

import numpy as np

from planner.baf import baf_order, layers_from_z


def ring(n, r, z, cx=0.0, cy=0.0):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a), np.full(n, z)])


def test_layers_from_z_groups_heights():
    z = np.array([10.0, 0.0, 10.2, 30.0, 0.3])
    assert list(layers_from_z(z)) == [1, 0, 1, 2, 0]


def test_layer_by_layer_from_bottom_alternating():
    rng = np.random.default_rng(3)
    pts = np.vstack([ring(12, 30, 0), ring(12, 30, 20), ring(12, 30, 40)])
    perm = rng.permutation(len(pts))
    pts = pts[perm]
    order = baf_order(pts)
    assert np.array_equal(np.sort(order), np.arange(36))
    z = pts[order, 2]
    assert np.all(np.diff(z) >= 0), "layers must be visited from the bottom up"
    # direction: the signed angle step within each layer alternates sign
    signs = []
    for lz in (0, 20, 40):
        q = pts[order][z == lz]
        ang = np.arctan2(q[:, 1], q[:, 0])
        step = np.angle(np.exp(1j * np.diff(ang)))
        assert np.all(np.sign(step) == np.sign(step[0])), "one sweep per layer"
        signs.append(np.sign(step[0]))
    assert signs[0] == -signs[1] == signs[2]
    # each layer starts next to where the previous one ended (closest point, 20 m up)
    for k in (12, 24):
        assert np.linalg.norm(pts[order[k]] - pts[order[k - 1]]) <= 20 + 1e-9 + 2 * 30 * np.sin(np.pi / 12)


def test_clusters_visited_one_after_another():
    a = ring(8, 10, 0, cx=0)
    b = ring(8, 10, 0, cx=200)
    pts = np.vstack([a, b])
    clusters = np.array([0] * 8 + [1] * 8)
    order = baf_order(pts, layers=np.zeros(16, dtype=int), clusters=clusters)
    assert sorted(order[:8]) == list(range(8)) or sorted(order[:8]) == list(range(8, 16))


def test_home_start_is_nearest_to_home():
    pts = ring(10, 30, 5)
    home = np.array([100.0, 0.0, 0.0])
    order = baf_order(pts, home_m=home)
    assert order[0] == int(np.argmin(np.linalg.norm(pts[:, :2] - home[:2], axis=1)))


def test_layers_flown_by_height_not_by_id():
    # layer id 2 (say a roof, numbered after the slices) lies between layers 0 and 1
    pts = np.vstack([ring(6, 30, 0), ring(6, 30, 40), ring(6, 10, 20)])
    layers = np.repeat([0, 1, 2], 6)
    order = baf_order(pts, layers=layers)
    assert list(layers[order]) == [0] * 6 + [2] * 6 + [1] * 6


def test_open_arc_is_flown_end_to_end_from_the_nearer_end():
    a = np.linspace(0, np.pi, 9)  # one side of a structure: a half ring
    arc = np.column_stack([30 * np.cos(a), 30 * np.sin(a), np.zeros(9)])
    home = np.array([-40.0, 0.0, 0.0])  # next to the arc's end at angle pi
    order = baf_order(arc, home_m=home)
    assert list(order) == list(range(8, -1, -1))
