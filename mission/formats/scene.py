"""The plan as a Foxglove 3D scene: :func:`plan_scene`, the messages of ``plan.mcap``.

Frames (the same as the flight log's, :mod:`mission.telemetry.topics`):

* ``enu`` (:data:`ENU_FRAME`): east, north, up in metres about the plan's origin
  (``origin:`` of the scenario, :class:`mission.config.origin.GeoOrigin`), the frame of
  the flight log's ``/uavN/pose``. Every entity of the scene is in this frame, so that
  Foxglove's 3D panel draws the plan and the flying drones together whatever frame it
  displays.
* ``plan`` (:data:`PLAN_FRAME`): the planning frame of ``model.ply`` (metres, z up, +y at
  the compass bearing ``origin.heading_deg``). ``/tf`` carries one
  ``foxglove.FrameTransform`` from ``enu`` (parent) to ``plan`` (child): a rotation about
  z by ``-heading_deg``, no translation (:func:`mission.paths.geodetic.model_to_enu`).
  Choose ``plan`` as the 3D panel's display frame to see the scene in the model's axes.

Topics and entities:

============================  ===========================  =================================
topic                         schema                       content
============================  ===========================  =================================
``/scene``                    ``foxglove.SceneUpdate``     one update: the entities below
``/tf``                       ``foxglove.FrameTransform``  ``enu`` -> ``plan``
``/plan/uavN/path``           ``foxglove.LocationFix``     drone N's planned path for the
                                                           Map panel: per sortie its launch
                                                           point, then every waypoint
============================  ===========================  =================================

Entities of ``/scene`` (ids): ``model`` (the model as one triangle list, indexed,
decimated to at most ``max_triangles`` triangles, :func:`model_triangles`);
``uavN/sK/path`` (drone N's path in sortie K as a line strip in its colour, launch point
first); ``uavN/sK/photos`` (an arrow per photo waypoint from the drone along its camera's
axis, ``axis_length_m`` long: the working distance d, so the tip is where the camera is
aimed); ``uavN/launch`` (a sphere and a label); ``geofence`` (the inclusion polygon at the
launch points' height and at the fence's ceiling, with its vertical edges).

Decimation: a model with more than ``max_triangles`` triangles is simplified by vertex
clustering (the method of :func:`planner.mesh.vertex_cluster_proxy`; the cell size
searched so that 90-100 % of ``max_triangles`` remain): no optional dependency, and the
same result on every machine. The count shown and the model's count are in the entity's metadata.
Vertices are shared between triangles (``indices``) except across edges sharper than
30 deg (:func:`trimesh.graph.smooth_shade`), so that walls and corners shade flat.
Coordinates are rounded to the millimetre.

Colours are the drones' (:data:`mission.formats.mission_view.DRONE_COLOURS`), the same as
in missions.png and the flight log.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.formats.mission_view import MissionView, SortieTrack, drone_colour

log = logging.getLogger(__name__)

ENU_FRAME = "enu"
PLAN_FRAME = "plan"
SCENE_TOPIC = "/scene"
TF_TOPIC = "/tf"
SCENE_UPDATE_NAME = "foxglove.SceneUpdate"
FRAME_TRANSFORM_NAME = "foxglove.FrameTransform"
LOCATION_FIX_NAME = "foxglove.LocationFix"
#: Most model triangles in the scene (a bigger model is decimated).
MAX_TRIANGLES = 200_000
#: Edges sharper than this keep separate vertices (flat shading across them).
SHARP_EDGE_DEG = 30.0
MODEL_COLOUR = (0.72, 0.72, 0.75, 1.0)
FENCE_COLOUR = (0.85, 0.1, 0.1, 0.8)
#: Topics whose messages describe the plan, not the flight (a live view re-sends them
#: to a client that subscribes late).
PLAN_TOPIC_PREFIX = "/plan/"


def plan_path_topic(drone_id: int) -> str:
    """The Map panel's planned path of one drone: ``/plan/uav3/path``."""
    return f"{PLAN_TOPIC_PREFIX}uav{drone_id}/path"


def is_plan_topic(topic: str) -> bool:
    """A topic of the plan's scene (``/scene``, ``/tf``, ``/plan/...``)."""
    return topic in (SCENE_TOPIC, TF_TOPIC) or topic.startswith(PLAN_TOPIC_PREFIX)


@dataclass(frozen=True)
class SceneMessage:
    """One message of the scene: topic, schema name, log time (ns) and the JSON payload."""

    topic: str
    schema_name: str
    t_ns: int
    message: dict[str, Any]

    def __post_init__(self) -> None:
        if not self.topic.startswith("/"):
            raise ValueError(f"topic must start with '/', got {self.topic!r}")
        if self.t_ns < 0:
            raise ValueError(f"t_ns must be >= 0, got {self.t_ns}")


def stamp(t_ns: int) -> dict[str, int]:
    """A Foxglove ``time`` from nanoseconds."""
    t_ns = max(0, int(t_ns))
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def restamp(messages: list[SceneMessage], t_ns: int) -> list[SceneMessage]:
    """The same messages at log time ``t_ns``, every ``timestamp`` inside them too (the
    flight log shows the plan's scene at the flight's start)."""

    def walk(o: Any) -> Any:
        if isinstance(o, dict):
            return {k: stamp(t_ns) if k == "timestamp" and isinstance(v, dict) else walk(v) for k, v in o.items()}
        if isinstance(o, list):
            return [walk(v) for v in o]
        return o

    return [SceneMessage(m.topic, m.schema_name, int(t_ns), walk(copy.deepcopy(m.message))) for m in messages]


# -- geometry helpers ---------------------------------------------------------------
def _p3(a: np.ndarray) -> list[dict[str, float]]:
    return [{"x": x, "y": y, "z": z} for x, y, z in np.round(np.asarray(a, dtype=np.float64), 3).tolist()]


def _colour(rgb: tuple[float, ...], a: float | None = None) -> dict[str, float]:
    """A Foxglove colour; alpha ``a``, else ``rgb``'s fourth value, else 1."""
    alpha = a if a is not None else (rgb[3] if len(rgb) > 3 else 1.0)
    return {"r": float(rgb[0]), "g": float(rgb[1]), "b": float(rgb[2]), "a": float(alpha)}


def _pose(p=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)) -> dict[str, Any]:
    w, x, y, z = (float(v) for v in q)
    return {"position": {"x": round(float(p[0]), 3), "y": round(float(p[1]), 3), "z": round(float(p[2]), 3)},
            "orientation": {"x": x, "y": y, "z": z, "w": w}}


def quat_x_to(axis: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z): the rotation taking +x onto the unit vector ``axis`` (3,) without roll
    (Foxglove's arrows point along their pose's +x)."""
    ax, ay, az = (float(v) for v in axis)
    yaw = math.atan2(ay, ax)
    pitch = -math.asin(max(-1.0, min(1.0, az)))  # about +y: positive pitch turns +x down
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return (cy * cp, -sy * sp, cy * sp, sy * cp)


def model_triangles(vertices: np.ndarray, faces: np.ndarray, *,
                    max_triangles: int = MAX_TRIANGLES) -> tuple[np.ndarray, np.ndarray]:
    """The model as at most ``max_triangles`` triangles for drawing.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (k, 3) int
    max_triangles : int, >= 1

    Returns
    -------
    vertices : (n', 3) float; faces : (k', 3) int, ``k' == k`` if ``k <= max_triangles``
        else ``0.9 max_triangles <= k' <= max_triangles`` as a rule (see the module
        docstring: vertex clustering, vertices split at sharp edges).
    """
    import trimesh

    if max_triangles < 1:
        raise ValueError(f"max_triangles must be >= 1, got {max_triangles}")
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) > max_triangles:
        v, f = _decimate(v, f, max_triangles)
    if len(f) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    mesh = trimesh.Trimesh(v, f, process=False)
    try:
        shaded = trimesh.graph.smooth_shade(mesh, angle=math.radians(SHARP_EDGE_DEG))
        if len(shaded.faces) == len(mesh.faces):
            mesh = shaded
    except Exception as e:  # noqa: BLE001 -- shading is cosmetic; degenerate input keeps shared vertices
        log.debug("smooth_shade failed (%s); vertices stay shared", e)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def _cluster(v: np.ndarray, f: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering on a grid of ``cell_m`` (the method of
    :func:`planner.mesh.vertex_cluster_proxy`, with 1-D keys: ~10x faster on 10^6 faces):
    one vertex per occupied cell (the mean), collapsed and repeated faces dropped, the
    first of each kept in order. Returns (vertices (n', 3), faces (k', 3))."""
    q = np.floor((v - v.min(axis=0)) / cell_m).astype(np.int64)
    dims = q.max(axis=0) + 1
    key = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    _, inv = np.unique(key, return_inverse=True)
    inv = inv.ravel()
    n = int(inv.max()) + 1
    counts = np.bincount(inv, minlength=n).astype(np.float64)
    newv = np.column_stack([np.bincount(inv, weights=v[:, c], minlength=n) for c in range(3)]) / counts[:, None]
    ff = inv[f]
    ok = (ff[:, 0] != ff[:, 1]) & (ff[:, 1] != ff[:, 2]) & (ff[:, 0] != ff[:, 2])
    ff = ff[ok]
    srt = np.sort(ff, axis=1)
    if n < 2_000_000:  # n^3 fits in int64
        _, first = np.unique((srt[:, 0] * n + srt[:, 1]) * n + srt[:, 2], return_index=True)
    else:
        _, first = np.unique(srt, axis=0, return_index=True)
    ff = ff[np.sort(first)]
    used = np.unique(ff)
    remap = np.full(n, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return newv[used], remap[ff]


def _decimate(v: np.ndarray, f: np.ndarray, max_triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering with the cell size searched so that between 90 % and 100 % of
    ``max_triangles`` remain (the count falls about as 1 / cell^2: each step interpolates
    in log-log between the sizes tried; at most 12 tries, the last size within the cap
    wins)."""
    tri = v[f]
    area = 0.5 * float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())
    ext = float(np.ptp(v, axis=0).max()) or 1.0
    cell = max(math.sqrt(2.0 * max(area, 1e-12) / max_triangles) / 2.0, ext * 1e-6)
    target = 0.95 * max_triangles
    over: tuple[float, int] | None = None  # (cell, count) with too many triangles
    under: tuple[float, int] | None = None  # the largest count within the cap
    best: tuple[np.ndarray, np.ndarray] | None = None
    for _ in range(12):
        out = _cluster(v, f, cell)
        k = len(out[1])
        if k > max_triangles:
            over = (cell, k)
        else:
            under, best = (cell, k), out
            if k >= 0.9 * max_triangles:
                break
        if over and under and over[1] > under[1]:
            (c0, k0), (c1, k1) = over, under
            t = (math.log(target) - math.log(k0)) / (math.log(k1) - math.log(max(k0, 1)) or 1.0)
            cell = math.exp(math.log(c0) + t * (math.log(c1) - math.log(c0)))
        else:
            cell *= math.sqrt(max(k, 1) / target) if k > target else max(1.0 / 1.5, math.sqrt(k / target))
    if best is None:  # never under the cap in 12 tries: keep doubling
        while True:
            cell *= 2.0
            best = _cluster(v, f, cell)
            if len(best[1]) <= max_triangles:
                break
    return best


# -- entities -------------------------------------------------------------------------
def _entity(eid: str, t_ns: int, **prims: Any) -> dict[str, Any]:
    e: dict[str, Any] = {
        "timestamp": stamp(t_ns), "frame_id": ENU_FRAME, "id": eid, "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": True, "metadata": [],
    }
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.pop(k, [])
    e["metadata"] = [{"key": str(k), "value": str(v)} for k, v in prims.pop("metadata", {}).items()]
    if prims:
        raise TypeError(f"unknown primitives: {sorted(prims)}")
    return e


def _line(points: np.ndarray, rgb, *, kind: int = 0, thickness_px: float = 2.0) -> dict[str, Any]:
    return {"type": kind, "pose": _pose(), "thickness": thickness_px, "scale_invariant": True,
            "points": _p3(points), "color": _colour(rgb, 1.0), "colors": [], "indices": []}


def _path_entity(view: MissionView, tr: SortieTrack, t_ns: int) -> dict[str, Any]:
    enu = view.to_enu(tr.points_m)
    return _entity(f"uav{tr.drone_id}/s{tr.sortie}/path", t_ns, lines=[_line(enu, drone_colour(tr.drone_id))],
                   metadata={"drone": tr.drone_id, "sortie": tr.sortie, "points": len(enu)})


def _photo_entity(view: MissionView, tr: SortieTrack, t_ns: int, axis_length_m: float) -> dict[str, Any]:
    idx = np.flatnonzero(tr.photo)
    enu = view.to_enu(tr.points_m[idx])
    axes = tr.camera_axis_enu()[idx]
    d = float(axis_length_m)
    rgb = drone_colour(tr.drone_id)
    arrows = [{"pose": _pose(p, quat_x_to(a)), "shaft_length": 0.85 * d, "shaft_diameter": 0.025 * d,
               "head_length": 0.15 * d, "head_diameter": 0.075 * d, "color": _colour(rgb, 0.9)}
              for p, a in zip(enu, axes)]
    return _entity(f"uav{tr.drone_id}/s{tr.sortie}/photos", t_ns, arrows=arrows,
                   metadata={"drone": tr.drone_id, "sortie": tr.sortie, "photos": len(arrows), "axis_length_m": d})


def _launch_entity(view: MissionView, i: int, t_ns: int, size_m: float) -> dict[str, Any]:
    did = view.drone_ids[i]
    p = view.to_enu(view.launch_m[i])
    rgb = drone_colour(did)
    sphere = {"pose": _pose(p), "size": {"x": size_m, "y": size_m, "z": size_m}, "color": _colour(rgb, 1.0)}
    text = {"pose": _pose(p + np.array([0.0, 0.0, 2.0 * size_m])), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": _colour(rgb, 1.0), "text": f"uav{did}"}
    return _entity(f"uav{did}/launch", t_ns, spheres=[sphere], texts=[text], metadata={"drone": did})


def _fence_entity(view: MissionView, t_ns: int) -> dict[str, Any] | None:
    xy = view.fence_xy_m
    if len(xy) < 3:
        return None
    z0 = view.ground_z_m
    z1 = z0 + (view.fence_alt_max_m if view.fence_alt_max_m is not None else 0.0)
    ring = lambda z: view.to_enu(np.column_stack([xy, np.full(len(xy), z)]))
    lo, hi = ring(z0), ring(z1)
    nxt = np.roll(np.arange(len(xy)), -1)
    segs = [np.stack([lo, lo[nxt]], 1), np.stack([hi, hi[nxt]], 1)] if z1 > z0 else [np.stack([lo, lo[nxt]], 1)]
    if z1 > z0:
        segs.append(np.stack([lo, hi], 1))
    pts = np.concatenate(segs).reshape(-1, 3)
    return _entity("geofence", t_ns, lines=[_line(pts, FENCE_COLOUR, kind=2, thickness_px=1.5)],
                   metadata={"vertices": len(xy), "ceiling_above_launch_m": view.fence_alt_max_m})


def _model_entity(vertices_m, faces, view: MissionView, t_ns: int, max_triangles: int) -> dict[str, Any]:
    v, f = model_triangles(vertices_m, faces, max_triangles=max_triangles)
    tri = {"pose": _pose(), "points": _p3(view.to_enu(v)), "color": _colour(MODEL_COLOUR), "colors": [],
           "indices": f.reshape(-1).tolist()}
    return _entity("model", t_ns, triangles=[tri],
                   metadata={"model_triangles": len(faces), "triangles": len(f), "max_triangles": max_triangles})


def frame_transform(view: MissionView, t_ns: int) -> dict[str, Any]:
    """``enu`` -> ``plan``: a point in the planning frame is R p in ENU, R = Rz(-heading)."""
    h = math.radians(view.origin.heading_deg)
    return {"timestamp": stamp(t_ns), "parent_frame_id": ENU_FRAME, "child_frame_id": PLAN_FRAME,
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(-h / 2), "w": math.cos(-h / 2)}}


def _location_fixes(tr: SortieTrack, t_ns: int) -> list[dict[str, Any]]:
    r, g, b = drone_colour(tr.drone_id)
    return [{"timestamp": stamp(t_ns), "frame_id": f"plan/uav{tr.drone_id}", "latitude": la, "longitude": lo,
             "altitude": al, "position_covariance": [0.0] * 9, "position_covariance_type": 0,
             "color": {"r": r, "g": g, "b": b, "a": 1.0}}
            for la, lo, al in zip(tr.lat_deg.tolist(), tr.lon_deg.tolist(), np.round(tr.alt_amsl_m, 3).tolist())]


def plan_scene(vertices_m: np.ndarray, faces: np.ndarray, view: MissionView, *, axis_length_m: float,
               max_triangles: int = MAX_TRIANGLES, t_ns: int = 0) -> list[SceneMessage]:
    """The messages of the plan's scene (see the module docstring), all at ``t_ns``.

    Parameters
    ----------
    vertices_m : (n, 3) float, the model in the planning frame (``model.ply``).
    faces : (k, 3) int
    view : the missions.json document read by :func:`mission.formats.mission_view.mission_view`.
    axis_length_m : length of the photo arrows (the camera's working distance d), > 0.
    max_triangles : the model's triangle cap.
    t_ns : log time of every message.

    Returns
    -------
    list of SceneMessage: ``/tf``, ``/scene``, then ``/plan/uavN/path`` drone by drone.
    """
    if not (axis_length_m > 0 and math.isfinite(axis_length_m)):
        raise ValueError(f"axis_length_m must be in (0, inf), got {axis_length_m}")
    entities = [_model_entity(vertices_m, faces, view, t_ns, max_triangles)]
    for tr in view.tracks:
        entities.append(_path_entity(view, tr, t_ns))
        entities.append(_photo_entity(view, tr, t_ns, axis_length_m))
    size = max(1.0, 0.1 * axis_length_m)
    entities += [_launch_entity(view, i, t_ns, size) for i in range(len(view.drone_ids))]
    fence = _fence_entity(view, t_ns)
    if fence is not None:
        entities.append(fence)
    out = [SceneMessage(TF_TOPIC, FRAME_TRANSFORM_NAME, t_ns, frame_transform(view, t_ns)),
           SceneMessage(SCENE_TOPIC, SCENE_UPDATE_NAME, t_ns, {"deletions": [], "entities": entities})]
    for did in view.drone_ids:
        for tr in view.tracks_of(did):
            out += [SceneMessage(plan_path_topic(did), LOCATION_FIX_NAME, t_ns, m) for m in _location_fixes(tr, t_ns)]
    return out


__all__ = [
    "ENU_FRAME", "MAX_TRIANGLES", "PLAN_FRAME", "SCENE_TOPIC", "TF_TOPIC", "SceneMessage",
    "frame_transform", "is_plan_topic", "model_triangles", "plan_path_topic", "plan_scene", "quat_x_to",
    "restamp", "stamp",
]
