"""The flown coverage: what the photos of a flight actually imaged, from the log alone
(:func:`flown_coverage`).

Every successful photo of ``/uavN/photo`` with the camera's attitude
(``camera_q_ned``, CAMERA_IMAGE_CAPTURED.q) is a camera: at the photo's position
(its latitude, longitude and altitude, where the autopilot says it took it), looking
along the earth-frame attitude of the record, with the plan's field of view alpha x
beta. The model is ``model.ply`` in the planning frame (attached to the log, or OUT's);
the camera, the coverage rule and the plan's own estimate come from ``report.json``
(attached, or OUT's): ``formation.camera`` and ``coverage.params``; a log without them
falls back to the ``camera`` / ``coverage`` sections of an attached ``scenario.yaml``,
then to the defaults (``camera_source`` says which).

The rule is the plan's (:mod:`planner.coverage`, via :mod:`planner.camera_view`): the
same number of area-uniform surface samples (``coverage.samples``), the same range
(``coverage.max_range_factor`` x d), incidence limit (``coverage.max_incidence_deg``),
occlusion test and ray caster (over a proxy above ``coverage.proxy_max_faces``), and
the same fractions (overall, walls |n_z| < 0.3, upward, downward; the model's ground
footprint left out), so ``flown`` and ``planned`` compare. The samples are drawn with
``numpy.random.default_rng(COVERAGE_SEED)``: not the plan's draw, so the two figures
differ by sampling noise too (about 0.3 points at 30,000 samples).

Per photo: whether its optical axis meets the structure within ``AXIS_RANGE_FACTOR`` x d
(2 d, 40 m at the default d: as far as a photo can still be of use), the distance to
that point and the incidence there (the angle between the axis and the face's normal:
0 head-on). The ground sampling distance at that distance needs the camera's sensor
(``camera.sensor_width_mm``, ``image_width_px``, ``focal_length_mm``); without it the
figure is None and ``gsd_note`` says what is missing.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mission.paths.geodetic import GeoOrigin, enu_to_model, geodetic_to_model, model_to_enu
from mission.replay.geometry import load_structure
from mission.telemetry.attitude import camera_axes_enu
from mission.telemetry.reader import FlightLog
from planner.camera_view import axis_hits, ground_samples, seen_samples, surface_fractions
from planner.coverage import CoverageParams, sample_surface
from planner.errors import PlannerError
from planner.formation import Camera
from planner.raycast import ray_index

log = logging.getLogger(__name__)

#: Seed of the flown coverage's surface samples.
COVERAGE_SEED = 0
#: A photo's optical axis "meets the structure" within this many d.
AXIS_RANGE_FACTOR = 2.0
#: The fractions reported, as report.json's coverage names them.
FRACTIONS = ("overall", "vertical", "upward", "downward")


@dataclasses.dataclass(frozen=True)
class PhotoCameras:
    """The photos used as cameras, planning frame.

    drone : (m,) int. position_m, forward, left, up : (m, 3) float. taken : photos
    of the log (successful ones) per drone; without_attitude : those left out (no
    ``camera_q_ned``).
    """

    drone: np.ndarray
    position_m: np.ndarray
    forward: np.ndarray
    left: np.ndarray
    up: np.ndarray
    taken: dict[int, int]
    without_attitude: dict[int, int]


def photo_cameras(flog: FlightLog, origin: GeoOrigin) -> PhotoCameras:
    """Every successful photo of the log with the camera's attitude, as a camera."""
    drone, pos, qs = [], [], []
    taken: dict[int, int] = {}
    missing: dict[int, int] = {}
    for d in flog.drone_ids():
        for m in flog.drone(d, "photo"):
            if not m.data.get("success", True):
                continue
            taken[d] = taken.get(d, 0) + 1
            q = m.data.get("camera_q_ned")
            if not q or len(q) != 4 or any(c is None for c in q):
                missing[d] = missing.get(d, 0) + 1
                continue
            drone.append(d)
            pos.append((m.data["latitude"], m.data["longitude"], m.data["altitude"]))
            qs.append(q)
    if not drone:
        z = np.zeros((0, 3))
        return PhotoCameras(np.zeros(0, int), z, z, z, z, taken, missing)
    p = np.array(pos, float)
    position = geodetic_to_model(p[:, 0], p[:, 1], p[:, 2], origin)
    f, lf, up = (enu_to_model(a, origin) for a in camera_axes_enu(np.array(qs, float)))
    return PhotoCameras(np.array(drone), position, f, lf, up, taken, missing)


def _attachment_json(flog: FlightLog, plan_dir: Path | None, name: str) -> dict | None:
    data = None
    if plan_dir is not None and (Path(plan_dir) / name).is_file():
        data = (Path(plan_dir) / name).read_bytes()
    elif name in flog.attachments:
        data = flog.attachments[name]
    if data is None:
        return None
    try:
        doc = json.loads(data) if name.endswith(".json") else yaml.safe_load(data)
    except (ValueError, yaml.YAMLError) as e:
        log.warning("%s: not readable (%s): ignored for the flown coverage", name, e)
        return None
    return doc if isinstance(doc, dict) else None


def plan_camera_and_rule(flog: FlightLog, plan_dir: Path | None = None
                         ) -> tuple[Camera, CoverageParams, dict | None, str]:
    """The plan's camera, coverage rule and coverage estimate (report.json's
    ``coverage``, None if absent), and where the camera came from."""
    report = _attachment_json(flog, plan_dir, "report.json") or {}
    scenario = _attachment_json(flog, plan_dir, "scenario.yaml") or {}
    cam_doc, source = (report.get("formation") or {}).get("camera"), "report.json"
    if not isinstance(cam_doc, dict):
        cam_doc, source = scenario.get("camera"), "scenario.yaml"
    if not isinstance(cam_doc, dict):
        cam_doc, source = {}, "default"
    cov_doc = (report.get("coverage") or {}).get("params") or scenario.get("coverage") or {}
    try:
        camera = Camera(**cam_doc)
    except (PlannerError, TypeError) as e:
        log.warning("the plan's camera %s is not usable (%s): the default camera is assumed", cam_doc, e)
        camera, source = Camera(), "default"
    try:
        params = CoverageParams(**cov_doc)
    except (PlannerError, TypeError) as e:
        log.warning("the plan's coverage settings %s are not usable (%s): the defaults are used", cov_doc, e)
        params = CoverageParams()
    return camera, params, report.get("coverage"), source


def _stats(x: np.ndarray, nd: int = 2) -> dict[str, float] | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not len(x):
        return None
    return {"median": round(float(np.median(x)), nd), "p90": round(float(np.percentile(x, 90)), nd),
            "min": round(float(x.min()), nd), "max": round(float(x.max()), nd)}


def _round(v: float | None, nd: int = 4) -> float | None:
    return None if v is None else round(float(v), nd)


def flown_coverage(flog: FlightLog, model: Path | bytes, origin: GeoOrigin, *,
                   plan_dir: Path | None = None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The flown coverage of a flight log (see the module docstring).

    Returns the JSON-able figures (``replay-flight --json``'s ``coverage``) and, for the
    plot, ``samples_enu`` and ``normals_enu`` (n, 3) float and ``imaged`` (n,) bool
    (ground samples left out).
    A model without faces (a point cloud) gives ``{"available": False, "reason": ...}``.
    """
    mesh = load_structure(model)
    if getattr(mesh, "faces", None) is None or len(mesh.faces) == 0:
        return {"available": False, "reason": "the model has no faces (a point cloud): no surface to image"}, {}
    camera, params, planned, source = plan_camera_and_rule(flog, plan_dir)
    d = camera.distance_m
    cams = photo_cameras(flog, origin)
    index, tol = ray_index(mesh, params.proxy_max_faces)
    pts, normals, _ = sample_surface(mesh, params.samples, np.random.default_rng(COVERAGE_SEED))
    ground = ground_samples(pts, normals, float(mesh.bounds[0, 2]))
    imaged = seen_samples(pts, normals, cams.position_m, cams.forward, cams.left, cams.up,
                          alpha_deg=camera.alpha_deg, beta_deg=camera.beta_deg,
                          max_range_m=params.max_range_factor * d, max_incidence_deg=params.max_incidence_deg,
                          index=index, tolerance_m=tol, skip=ground)
    flown = surface_fractions(imaged, normals, ground)
    hit, dist, inc = axis_hits(cams.position_m, cams.forward, index, max_range_m=AXIS_RANGE_FACTOR * d)
    gsd = camera.gsd_m(dist[hit])
    n_cam = len(cams.drone)
    per_drone = []
    for dr in sorted(set(cams.taken) | set(cams.without_attitude)):
        m = cams.drone == dr
        per_drone.append({
            "drone_id": int(dr), "photos": cams.taken.get(dr, 0),
            "without_attitude": cams.without_attitude.get(dr, 0), "axis_hits": int(hit[m].sum()),
            "incidence_median_deg": _round(np.median(inc[m & hit]) if (m & hit).any() else None, 2),
        })
    planned_fr = {k: (planned or {}).get(k) for k in FRACTIONS} if planned else None
    out: dict[str, Any] = {
        "available": True,
        "photos": int(sum(cams.taken.values())),
        "photos_with_attitude": n_cam,
        "axis_hits": int(hit.sum()),
        "axis_hit_fraction": _round(hit.mean() if n_cam else None),
        "incidence_deg": _stats(inc[hit]),
        "distance_m": _stats(dist[hit]),
        "gsd_cm_per_px": None if gsd is None else _stats(100.0 * gsd, 3),
        "gsd_note": None if gsd is not None else
        "no camera sensor in the plan (camera.sensor_width_mm, image_width_px, focal_length_mm)",
        "flown": {k: _round(flown[k]) for k in FRACTIONS},
        "planned": None if planned_fr is None else {k: _round(v) for k, v in planned_fr.items()},
        "flown_minus_planned_points": None if not planned_fr or planned_fr["overall"] is None
        or flown["overall"] is None else round(100.0 * (flown["overall"] - planned_fr["overall"]), 2),
        "per_drone": per_drone,
        "rule": {
            "samples": int(params.samples), "samples_counted": flown["samples"], "seed": COVERAGE_SEED,
            "max_range_m": params.max_range_factor * d, "max_incidence_deg": params.max_incidence_deg,
            "axis_range_m": AXIS_RANGE_FACTOR * d, "alpha_deg": camera.alpha_deg, "beta_deg": camera.beta_deg,
            "distance_m": d, "camera_source": source,
        },
    }
    keep = ~ground
    plot = {"samples_enu": model_to_enu(pts[keep], origin), "normals_enu": model_to_enu(normals[keep], origin),
            "imaged": imaged[keep]}
    return out, plot


__all__ = ["AXIS_RANGE_FACTOR", "COVERAGE_SEED", "PhotoCameras", "flown_coverage", "photo_cameras",
           "plan_camera_and_rule"]
