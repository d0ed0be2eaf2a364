"""The clearance flown: how close each drone came to the structure (:func:`clearances`),
from ``model.ply`` (OUT's, or the one attached to the log) in the planning frame
(:mod:`mission.paths.geodetic`); and the structure in ENU for the plot
(:func:`structure_enu`)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Mapping

import numpy as np

from mission.paths.geodetic import GeoOrigin, geodetic_to_model, model_to_enu
from mission.replay.geometry import load_structure, structure_distance
from mission.replay.planned import Origin
from mission.telemetry.reader import FlightLog

log = logging.getLogger(__name__)

#: The model's file name in OUT and among the log's attachments.
MODEL_NAME = "model.ply"


def model_source(flog: FlightLog, plan_dir: Path | None) -> Path | bytes | None:
    """OUT's model.ply with ``--plan OUT``, else the one attached to the log, else None."""
    if plan_dir is not None and (Path(plan_dir) / MODEL_NAME).is_file():
        return Path(plan_dir) / MODEL_NAME
    if MODEL_NAME in flog.attachments:
        return flog.attachments[MODEL_NAME]
    return None


def geo_origin(origin: Origin) -> GeoOrigin:
    """The planning frame's placement of a replay origin (lat, lon, alt, heading)."""
    return GeoOrigin(lat_deg=origin[0], lon_deg=origin[1], alt_amsl_m=origin[2], heading_deg=origin[3])


def clearances(model: Path | bytes, tracks: Mapping[int, Mapping[str, np.ndarray]],
               origin: Origin) -> dict[int, float]:
    """Smallest distance to the structure of each drone's in-air samples (``tracks[d]``:
    ``lat``, ``lon``, ``alt``, ``in_air`` (m,) arrays); drones never in the air are left
    out. A model that cannot be used gives a warning and the figures found until then (it
    must not hide the other figures)."""
    out: dict[int, float] = {}
    try:
        geom = load_structure(model)
        go = geo_origin(origin)
        for d, tr in tracks.items():
            m = tr["in_air"]
            if not m.any():
                continue
            pts = geodetic_to_model(tr["lat"][m], tr["lon"][m], tr["alt"][m], go)
            out[d] = float(structure_distance(geom, pts).min())
    except Exception as e:  # noqa: BLE001 - a bad model must not hide the other figures
        log.warning("clearance not computed: %s", e)
    return out


def structure_enu(model: Path | bytes, origin: Origin) -> np.ndarray | None:
    """(n, 3) float: the model's vertices in ENU around the origin (None if unusable;
    only the plot uses it)."""
    try:
        return model_to_enu(np.asarray(load_structure(model).vertices), geo_origin(origin))
    except Exception:  # noqa: BLE001 - only the plot uses it
        return None
