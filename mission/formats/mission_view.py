"""The missions.json document as arrays to draw: :func:`mission_view`.

The 3D scene (:mod:`mission.formats.scene`), the KML (:mod:`mission.formats.kml`) and
the mission picture (:mod:`mission.formats.plot_missions`) all draw what missions.json
says, read here once: every drone's path per sortie (its launch point first, then every
waypoint), the photo waypoints and where each camera looks, the launch points, the
geofence. missions.json is what ``fly-mission`` flies, so what is drawn is what is flown.

Camera axes: each waypoint carries the vehicle heading (``heading_deg``, a compass
bearing), the gimbal pitch (``gimbal_pitch_deg``, negative down) and the gimbal yaw
relative to the nose (``gimbal_yaw_deg``). They are read per drone and per waypoint, so
a plan whose drones aim each on its own (issue 13: per-drone heading and gimbal) is drawn
as planned; a waypoint without one of them takes the drone's previous waypoint's value
(0 for the first), which is how the autopilot keeps a heading or a gimbal angle that no
item changes. The axis is the unit vector at compass bearing ``heading + gimbal yaw``,
tilted by the pitch: in ENU ``(sin b cos p, cos b cos p, sin p)``.

Colours: :data:`DRONE_COLOURS`, matplotlib's tab10 order (drone 1 blue, 2 orange,
3 green, 4 red, ...), the same as the flight log's LocationFix colours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.config.origin import GeoOrigin
from mission.errors import MissionError
from mission.paths.geodetic import bearing_deg_to_model_yaw, model_to_enu

#: RGB in [0, 1] per drone (drone id 1 first), matplotlib's tab10 colours.
DRONE_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.122, 0.467, 0.706),
    (1.0, 0.498, 0.055),
    (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157),
    (0.580, 0.404, 0.741),
    (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761),
    (0.737, 0.741, 0.133),
)


def drone_colour(drone_id: int) -> tuple[float, float, float]:
    """The RGB colour of drone ``drone_id`` (1-based), cycling after eight."""
    return DRONE_COLOURS[(int(drone_id) - 1) % len(DRONE_COLOURS)]


class MissionViewError(MissionError):
    """A missions.json document lacks what the drawings need."""


@dataclass(frozen=True)
class SortieTrack:
    """One drone's path in one sortie, its launch point first.

    drone_id, sortie : 1-based.
    points_m : (m, 3) float, planning frame (metres, z up); row 0 is the launch point.
    lat_deg, lon_deg, alt_amsl_m : (m,) float each, the same points in WGS-84 (AMSL).
    kinds : (m,) str: 'launch', then each waypoint's kind ('takeoff', 'transit',
        'inspect', 'return', 'land').
    photo : (m,) bool, a photo at that waypoint.
    heading_deg, gimbal_pitch_deg, gimbal_yaw_deg : (m,) float (see the module docstring).
    viewpoint : (m,) int, the viewpoint photographed, -1 where none.
    """

    drone_id: int
    sortie: int
    points_m: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_amsl_m: np.ndarray
    kinds: tuple[str, ...]
    photo: np.ndarray
    heading_deg: np.ndarray
    gimbal_pitch_deg: np.ndarray
    gimbal_yaw_deg: np.ndarray
    viewpoint: np.ndarray

    def __post_init__(self) -> None:
        m = len(self.points_m)
        if self.points_m.shape != (m, 3) or m < 1:
            raise MissionViewError(f"uav{self.drone_id} sortie {self.sortie}: points_m must be (m, 3), "
                                   f"got {self.points_m.shape}")
        for name in ("lat_deg", "lon_deg", "alt_amsl_m", "photo", "heading_deg", "gimbal_pitch_deg",
                     "gimbal_yaw_deg", "viewpoint"):
            if getattr(self, name).shape != (m,):
                raise MissionViewError(f"uav{self.drone_id} sortie {self.sortie}: {name} must have {m} values")
        if len(self.kinds) != m:
            raise MissionViewError(f"uav{self.drone_id} sortie {self.sortie}: kinds must have {m} values")
        if not np.isfinite(self.points_m).all():
            raise MissionViewError(f"uav{self.drone_id} sortie {self.sortie}: a waypoint is not finite")

    @property
    def camera_bearing_deg(self) -> np.ndarray:
        """(m,) float: compass bearing of each camera's axis (heading + gimbal yaw)."""
        return np.mod(self.heading_deg + self.gimbal_yaw_deg, 360.0)

    def camera_axis_m(self, origin: GeoOrigin) -> np.ndarray:
        """(m, 3) float: each camera's unit axis in the planning frame."""
        yaw = bearing_deg_to_model_yaw(self.camera_bearing_deg, origin)
        p = np.radians(self.gimbal_pitch_deg)
        return np.column_stack([np.cos(yaw) * np.cos(p), np.sin(yaw) * np.cos(p), np.sin(p)])

    def camera_axis_enu(self) -> np.ndarray:
        """(m, 3) float: each camera's unit axis in ENU (east, north, up)."""
        b = np.radians(self.camera_bearing_deg)
        p = np.radians(self.gimbal_pitch_deg)
        return np.column_stack([np.sin(b) * np.cos(p), np.cos(b) * np.cos(p), np.sin(p)])


@dataclass(frozen=True)
class MissionView:
    """What the drawings show of a plan.

    scenario : its name.
    origin : where the planning frame lies on Earth.
    drone_ids : (n,) the drones, in id order.
    launch_m : (n, 3) float, each drone's launch point (planning frame).
    launch_lat_deg, launch_lon_deg, launch_alt_amsl_m : (n,) float each.
    tracks : every drone's every sortie, drone by drone, sortie by sortie.
    fence_xy_m : (k, 2) float, the geofence's inclusion polygon (planning frame), or (0, 2).
    fence_lat_deg, fence_lon_deg : (k,) float each.
    fence_alt_max_m : the fence's ceiling above the launch points (None: unknown).
    """

    scenario: str
    origin: GeoOrigin
    drone_ids: tuple[int, ...]
    launch_m: np.ndarray
    launch_lat_deg: np.ndarray
    launch_lon_deg: np.ndarray
    launch_alt_amsl_m: np.ndarray
    tracks: tuple[SortieTrack, ...]
    fence_xy_m: np.ndarray
    fence_lat_deg: np.ndarray
    fence_lon_deg: np.ndarray
    fence_alt_max_m: float | None

    def __post_init__(self) -> None:
        n = len(self.drone_ids)
        if n == 0:
            raise MissionViewError("missions.json: no drones")
        if self.launch_m.shape != (n, 3):
            raise MissionViewError(f"missions.json: launch points must be ({n}, 3), got {self.launch_m.shape}")
        if self.fence_xy_m.ndim != 2 or self.fence_xy_m.shape[1] != 2:
            raise MissionViewError(f"missions.json: geofence polygon must be (k, 2), got {self.fence_xy_m.shape}")

    def tracks_of(self, drone_id: int) -> tuple[SortieTrack, ...]:
        """The sorties of one drone, in order."""
        return tuple(t for t in self.tracks if t.drone_id == drone_id)

    def to_enu(self, points_m: np.ndarray) -> np.ndarray:
        """(..., 3) planning-frame points to ENU about the origin (a rotation by the heading)."""
        return model_to_enu(points_m, self.origin)

    @property
    def ground_z_m(self) -> float:
        """The lowest launch point's z (the fence's floor)."""
        return float(self.launch_m[:, 2].min())


def _num(w: dict[str, Any], key: str, prev: float) -> float:
    v = w.get(key)
    if v is None:
        return prev
    v = float(v)
    return v if math.isfinite(v) else prev


def _track(drone_id: int, launch: dict[str, Any], s: dict[str, Any]) -> SortieTrack:
    wps = s.get("waypoints") or []
    pts = [[float(launch["x"]), float(launch["y"]), float(launch["z"])]]
    lat, lon, alt = [float(launch["lat_deg"])], [float(launch["lon_deg"])], [float(launch["alt_amsl_m"])]
    kinds, photo, vp = ["launch"], [False], [-1]
    heading, pitch, gyaw = [0.0], [0.0], [0.0]
    for w in wps:
        pts.append([float(w["x"]), float(w["y"]), float(w["z"])])
        lat.append(float(w["lat_deg"]))
        lon.append(float(w["lon_deg"]))
        alt.append(float(w["alt_amsl_m"]))
        kinds.append(str(w.get("kind", "")))
        photo.append(bool(w.get("photo", False)))
        vp.append(-1 if w.get("viewpoint") is None else int(w["viewpoint"]))
        heading.append(_num(w, "heading_deg", heading[-1]))
        pitch.append(_num(w, "gimbal_pitch_deg", pitch[-1]))
        gyaw.append(_num(w, "gimbal_yaw_deg", gyaw[-1]))
    f = np.asarray
    return SortieTrack(
        drone_id=drone_id, sortie=int(s.get("index", 1)), points_m=f(pts, dtype=np.float64),
        lat_deg=f(lat, dtype=np.float64), lon_deg=f(lon, dtype=np.float64), alt_amsl_m=f(alt, dtype=np.float64),
        kinds=tuple(kinds), photo=f(photo, dtype=bool), heading_deg=f(heading, dtype=np.float64),
        gimbal_pitch_deg=f(pitch, dtype=np.float64), gimbal_yaw_deg=f(gyaw, dtype=np.float64),
        viewpoint=f(vp, dtype=np.int64),
    )


def mission_view(doc: dict[str, Any], *, source: str = "missions.json") -> MissionView:
    """Read a missions.json document (:func:`mission.formats.missions_json.missions_document`).

    ``source`` names the document in errors. Raises :class:`MissionViewError` (one line
    naming the source and what is missing) for a document without drones or positions.
    """
    try:
        o = doc["origin"]
        origin = GeoOrigin(float(o["lat_deg"]), float(o["lon_deg"]), float(o["alt_amsl_m"]),
                           float(o.get("heading_deg", 0.0)))
        ids, launch, llat, llon, lalt, tracks = [], [], [], [], [], []
        for d in doc["drones"]:
            la = d["launch"]
            ids.append(int(d["id"]))
            launch.append([float(la["x"]), float(la["y"]), float(la["z"])])
            llat.append(float(la["lat_deg"]))
            llon.append(float(la["lon_deg"]))
            lalt.append(float(la["alt_amsl_m"]))
            tracks.extend(_track(int(d["id"]), la, s) for s in d["sorties"])
        fence = (doc.get("checks") or {}).get("geofence") or {}
        fxy = np.asarray(fence.get("polygon_xy_m") or np.zeros((0, 2)), dtype=np.float64).reshape(-1, 2)
        fll = np.asarray(fence.get("polygon_latlon") or np.zeros((0, 2)), dtype=np.float64).reshape(-1, 2)
        if len(fll) != len(fxy):
            raise MissionViewError(f"{source}: checks.geofence: polygon_xy_m and polygon_latlon differ in length")
        alt_max = fence.get("alt_max_m")
        return MissionView(
            scenario=str(doc.get("scenario", "")), origin=origin, drone_ids=tuple(ids),
            launch_m=np.asarray(launch, dtype=np.float64).reshape(-1, 3),
            launch_lat_deg=np.asarray(llat), launch_lon_deg=np.asarray(llon), launch_alt_amsl_m=np.asarray(lalt),
            tracks=tuple(tracks), fence_xy_m=fxy, fence_lat_deg=fll[:, 0].copy(), fence_lon_deg=fll[:, 1].copy(),
            fence_alt_max_m=None if alt_max is None else float(alt_max),
        )
    except MissionViewError as e:
        raise MissionViewError(str(e) if str(e).startswith(source) else f"{source}: {e}") from e
    except MissionError as e:  # a GeoOrigin field out of range
        raise MissionViewError(f"{source}: origin.{e}") from e
    except (KeyError, TypeError, ValueError) as e:
        raise MissionViewError(f"{source}: not a missions.json document ({type(e).__name__}: {e})") from e


__all__ = ["DRONE_COLOURS", "MissionView", "MissionViewError", "SortieTrack", "drone_colour", "mission_view"]
