"""Small generated structures for the aim tests: a column, a dome, a pitched-roof house,
a long wall and a big box (watertight trimesh meshes, metres, z up, on z = 0)."""

from __future__ import annotations

import math

import numpy as np
import trimesh


def revolve(profile_rz: np.ndarray, sections: int = 36) -> trimesh.Trimesh:
    """A closed solid of revolution about z: ``profile_rz`` (m, 2) of (r, z) from the
    bottom rim up to the top point (r = 0); the bottom is closed by a fan."""
    prof = np.asarray(profile_rz, dtype=float)
    a = np.linspace(0.0, 2.0 * math.pi, sections, endpoint=False)
    rings = [np.column_stack([r * np.cos(a), r * np.sin(a), np.full(sections, z)]) for r, z in prof[:-1]]
    verts = np.vstack(rings + [[[0.0, 0.0, prof[-1, 1]]], [[0.0, 0.0, prof[0, 1]]]])
    top, bottom, m = len(verts) - 2, len(verts) - 1, len(rings)
    faces = []
    for i in range(m - 1):
        for j in range(sections):
            a0, a1 = i * sections + j, i * sections + (j + 1) % sections
            faces += [[a0, a1, a1 + sections], [a0, a1 + sections, a0 + sections]]
    for j in range(sections):
        faces.append([(m - 1) * sections + j, (m - 1) * sections + (j + 1) % sections, top])
        faces.append([bottom, (j + 1) % sections, j])
    mesh = trimesh.Trimesh(verts, np.array(faces))
    mesh.fix_normals()
    return mesh


def column(radius_m: float = 5.0, height_m: float = 30.0, sections: int = 48) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius_m, height=height_m, sections=sections)
    return mesh.apply_translation([0.0, 0.0, height_m / 2])


def dome(radius_m: float = 15.0) -> trimesh.Trimesh:
    t = np.radians(np.linspace(0.0, 90.0, 13))
    return revolve(np.column_stack([radius_m * np.cos(t), radius_m * np.sin(t)]))


def house(width_m: float = 20.0, length_m: float = 30.0, eave_m: float = 8.0,
          pitch_deg: float = 20.0) -> trimesh.Trimesh:
    """A gabled house: walls to ``eave_m``, the ridge along y, roof planes at ``pitch_deg``."""
    w, h = width_m / 2, eave_m + width_m / 2 * math.tan(math.radians(pitch_deg))
    sec = np.array([[-w, 0.0], [w, 0.0], [w, eave_m], [0.0, h], [-w, eave_m]])
    y = np.array([-length_m / 2, length_m / 2])
    v = np.vstack([np.column_stack([sec[:, 0], np.full(5, yy), sec[:, 1]]) for yy in y])
    f = [[0, 1, 2], [0, 2, 4], [4, 2, 3], [5, 7, 6], [5, 9, 7], [9, 8, 7]]
    for i in range(5):
        j = (i + 1) % 5
        f += [[i, i + 5, j + 5], [i, j + 5, j]]
    mesh = trimesh.Trimesh(v, np.array(f))
    mesh.fix_normals()
    return mesh


def box(extents_m: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=extents_m)
    return mesh.apply_translation([0.0, 0.0, extents_m[2] / 2])
