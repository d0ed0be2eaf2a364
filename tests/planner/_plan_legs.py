"""An independent judge of exported plans: the legs of the ``.plan`` files, measured
against the true geometry.

Written for the tests alone, from the QGroundControl file format and the firmware
behaviour (NAV_TAKEOFF climbs at the launch point, NAV_WAYPOINT flies straight to its
position, NAV_LAND flies to its position at the current altitude and descends), with
pymap3d for the geodesy and trimesh's exact closest point for the distance: it shares
no code with the planner's router or the exporter's own check.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pymap3d
import trimesh
from scipy.spatial import cKDTree

NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF = 16, 21, 22
PHOTO = (203, 2000)


def plan_polyline(path: Path, origin: dict) -> tuple[np.ndarray, list[str]]:
    """Vertices (m, 3) in the planning frame and their kinds for one .plan file."""
    doc = json.loads(Path(path).read_text())
    lat0, lon0, alt0 = origin["lat_deg"], origin["lon_deg"], origin["alt_amsl_m"]
    h = math.radians(origin.get("heading_deg", 0.0))
    home = doc["mission"]["plannedHomePosition"]
    geo = [tuple(home)]
    kinds = ["launch"]
    items = doc["mission"]["items"]
    for k, it in enumerate(items):
        cmd = it["command"]
        if cmd not in (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF):
            continue
        lat, lon, rel = it["params"][4], it["params"][5], it["params"][6]
        alt = home[2] + rel
        cur = geo[-1]
        if cmd == NAV_TAKEOFF:
            geo.append((cur[0], cur[1], alt))
            kinds.append("takeoff")
        elif cmd == NAV_LAND:
            geo.append((lat, lon, cur[2]))
            kinds.append("waypoint")
            geo.append((lat, lon, home[2]))
            kinds.append("land")
        else:
            photo = False
            for x in items[k + 1:]:
                if x["command"] in (NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF):
                    break
                photo |= x["command"] in PHOTO
            geo.append((lat, lon, alt))
            kinds.append("photo" if photo else "waypoint")
    g = np.asarray(geo, dtype=float)
    e, n, u = pymap3d.geodetic2enu(g[:, 0], g[:, 1], g[:, 2], lat0, lon0, alt0)
    x = np.asarray(e) * math.cos(h) - np.asarray(n) * math.sin(h)
    y = np.asarray(e) * math.sin(h) + np.asarray(n) * math.cos(h)
    return np.column_stack([x, y, np.asarray(u)]), kinds


class Truth:
    """Exact distance to the true geometry (a mesh and, optionally, raw points)."""

    def __init__(self, mesh: trimesh.Trimesh, points: np.ndarray | None = None, *, spacing_m: float = 0.3):
        self.mesh = mesh
        n = int(max(20000, mesh.area / spacing_m**2))
        samples, _ = trimesh.sample.sample_surface(mesh, n, seed=1)
        extra = [points] if points is not None else []
        self.kd = cKDTree(np.vstack([samples, mesh.vertices] + extra))
        self.points = cKDTree(points) if points is not None else None
        self.error_m = 2.0 * math.sqrt(mesh.area / n)

    def distance(self, q: np.ndarray, *, below_m: float) -> np.ndarray:
        """Exact distance where it is below ``below_m`` (else a lower bound above it)."""
        d, _ = self.kd.query(q)
        near = np.flatnonzero(d < below_m + self.error_m)
        if len(near):
            _, exact, _ = trimesh.proximity.closest_point(self.mesh, q[near])
            d[near] = np.minimum(d[near], exact)
            if self.points is not None:
                dp, _ = self.points.query(q[near])
                d[near] = np.minimum(d[near], dp)
            inside = self.mesh.contains(q[near]) if self.mesh.is_watertight else np.zeros(len(near), bool)
            d[near[inside]] = 0.0
        return d


def leg_clearances(out: Path, truth: Truth, origin: dict, *, margin_m: float = 5.0, min_alt_m: float = 2.0,
                   step_m: float = 0.25) -> list[tuple[str, int, float]]:
    """(file, leg, least distance) of every leg of every .plan in ``out``; on the take-off
    and landing legs only what is more than ``min_alt_m`` above home counts."""
    rows = []
    for path in sorted(Path(out).glob("*.plan")):
        pts, kinds = plan_polyline(path, origin)
        for j in range(len(pts) - 1):
            a, b = pts[j], pts[j + 1]
            n = max(2, int(math.ceil(np.linalg.norm(b - a) / step_m)) + 1)
            q = a + (b - a) * np.linspace(0, 1, n)[:, None]
            if kinds[j + 1] in ("takeoff", "land"):
                q = q[q[:, 2] > pts[0, 2] + min_alt_m]
            if len(q) == 0:
                continue
            rows.append((path.name, j + 1, float(truth.distance(q, below_m=margin_m + 1.0).min())))
    return rows
