"""Legs that graze the structure are split away from it, measured exactly; transit stays in its altitude band."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from mission.paths.checks import SurfaceIndex
from mission.paths.drone_legs import leg_separation
from mission.paths.leg_repair import leg_clearance, repair_legs
from mission.paths.transit import transit_layers


@pytest.fixture(scope="module")
def surface():
    box = trimesh.creation.box(extents=(20.0, 20.0, 30.0)).apply_translation([0.0, 0.0, 15.0])
    return SurfaceIndex(box, 0.5, rng=np.random.default_rng(0))


def test_a_leg_round_a_corner_is_pushed_out_and_the_formation_moves_alike(surface):
    # two drones 6 m apart flying past the box's (10, 10) corner: the closer one at 4 m
    c = 20.0 + 4.0 * np.sqrt(2.0)  # the line x + y = c passes 4 m from the corner
    off = 6.0 / np.sqrt(2.0)
    a = np.array([[c + 10.0, -10.0, 10.0], [c + 10.0 + off, -10.0 + off, 10.0]])
    b = np.array([[-10.0, c + 10.0, 10.0], [-10.0 + off, c + 10.0 + off, 10.0]])
    before = leg_clearance(surface, a, b, step_m=0.25, refine_below_m=6.0)
    assert before.min_m[0] == pytest.approx(4.0, abs=0.05)
    p, src, ins, rep = repair_legs(np.stack([a, b], axis=1), surface, margin_m=5.0, step_m=0.25)
    assert rep["legs_repaired"] >= 1 and ins.any() and src.tolist()[: 2] == [0, 0]
    after = leg_clearance(surface, p[:, :-1].reshape(-1, 3), p[:, 1:].reshape(-1, 3), step_m=0.25,
                          refine_below_m=6.0)
    assert after.min_m.min() >= 5.0
    # the whole formation moved by the same vector: its separation is the straight leg's
    assert leg_separation(a, p[:, 1:-1], b) == pytest.approx(leg_separation(a, np.zeros((2, 0, 3)), b), abs=1e-6)


def test_a_leg_through_the_structure_is_left_for_the_export_to_refuse(surface):
    a = np.array([[-30.0, 0.0, 10.0]])
    b = np.array([[30.0, 0.0, 10.0]])
    p, _, ins, rep = repair_legs(np.stack([a, b], axis=1), surface, margin_m=5.0, step_m=0.5)
    assert rep["legs_left"] == 1 and not ins.any() and p.shape[1] == 2


def _params(**kw):
    base = dict(transit_layer_spacing_m=7.0, min_separation_m=5.0, transit_alt_m=None, max_alt_m=120.0,
                min_alt_m=2.0)
    return SimpleNamespace(**(base | kw))


def test_transit_layers_move_down_under_the_ceiling():
    launch = np.zeros(4)
    layers = transit_layers(np.full(4, 115.5), launch, _params())
    assert layers.max() <= 120.0 + 1e-9 and np.all(np.diff(np.sort(layers)) >= 7.0 - 1e-9)
    # order kept: the drone with the highest slot on the highest layer
    layers = transit_layers(np.array([100.0, 115.5, 108.0, 115.0]), launch, _params())
    assert np.argsort(layers).tolist() == [0, 2, 3, 1] and layers.max() <= 120.0 + 1e-9


def test_transit_layers_never_go_under_the_floor_and_squeeze_into_a_narrow_band():
    layers = transit_layers(np.full(4, 1.0), np.zeros(4), _params())
    assert layers.min() >= 2.0 - 1e-9
    layers = transit_layers(np.full(4, 10.0), np.zeros(4), _params(max_alt_m=20.0))
    assert layers.min() >= 2.0 - 1e-9 and layers.max() <= 20.0 + 1e-9
    assert np.all(np.diff(np.sort(layers)) >= 5.0 - 1e-9)
