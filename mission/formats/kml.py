"""``missions.kml``: the plan for Google Earth (:func:`missions_kml`), written with fastkml.

Layout (KML 2.2, OGC):

* a Document named after the scenario, with one shared Style per drone (line and icon in
  the drone's colour, :data:`mission.formats.mission_view.DRONE_COLOURS`) and one for the
  geofence;
* a Folder ``uavN`` per drone, holding the drone's launch point (a Placemark) and one
  Folder ``uavN sortie K`` per sortie, holding

  - ``uavN sK path``: a LineString, ``altitudeMode`` absolute, one coordinate per point
    of the sortie: the launch point, then every waypoint of missions.json, each at its
    altitude above mean sea level (``alt_amsl_m``: the plan's origin altitude plus the
    waypoint's z), so Google Earth draws the path at the height it is flown;
  - a Folder ``uavN sK photos`` with a Placemark per photo waypoint (absolute altitude),
    its description giving the vehicle heading, the camera's bearing, the gimbal pitch
    and yaw and the viewpoint photographed;

* a Folder ``geofence``: the inclusion polygon, clamped to the ground, its ceiling above
  the launch points in the description.

Coordinates are longitude, latitude in degrees (8 decimals, ~1 mm) and altitude in metres
(3 decimals). AMSL is what KML's ``absolute`` means; the plan's origin altitude is taken
as AMSL (:mod:`mission.paths.geodetic`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mission.formats.mission_view import MissionView, SortieTrack, drone_colour


def kml_colour(rgb: tuple[float, float, float], alpha: float = 1.0) -> str:
    """KML's ``aabbggrr`` hex colour."""
    r, g, b = (max(0, min(255, round(255 * float(c)))) for c in rgb[:3])
    a = max(0, min(255, round(255 * float(alpha))))
    return f"{a:02x}{b:02x}{g:02x}{r:02x}"


def _styles(view: MissionView) -> list[Any]:
    from fastkml import styles

    out = []
    for did in view.drone_ids:
        c = drone_colour(did)
        # KML 2.2 orders a Style's children: IconStyle, LabelStyle, LineStyle, PolyStyle
        out.append(styles.Style(id=f"uav{did}", styles=[
            styles.IconStyle(color=kml_colour(c), scale=0.6,
                             icon_href="http://maps.google.com/mapfiles/kml/shapes/camera.png"),
            styles.LabelStyle(scale=0.0),
            styles.LineStyle(color=kml_colour(c), width=3.0),
        ]))
        out.append(styles.Style(id=f"uav{did}_launch", styles=[
            styles.IconStyle(color=kml_colour(c), scale=1.1,
                             icon_href="http://maps.google.com/mapfiles/kml/shapes/triangle.png"),
        ]))
    out.append(styles.Style(id="geofence", styles=[
        styles.LineStyle(color=kml_colour((0.85, 0.1, 0.1)), width=2.0),
        styles.PolyStyle(color=kml_colour((0.85, 0.1, 0.1), 0.15), fill=True, outline=True),
    ]))
    return out


def _point(lon: float, lat: float, alt: float, *, absolute: bool = True):
    from fastkml import enums, geometry
    from pygeoif.geometry import Point

    return geometry.Point(geometry=Point(round(lon, 8), round(lat, 8), round(alt, 3)),
                          altitude_mode=enums.AltitudeMode.absolute if absolute else enums.AltitudeMode.clamp_to_ground)


def _photo_description(tr: SortieTrack, j: int) -> str:
    vp = int(tr.viewpoint[j])
    return (f"heading {tr.heading_deg[j]:.1f} deg; camera bearing {tr.camera_bearing_deg[j]:.1f} deg; "
            f"gimbal pitch {tr.gimbal_pitch_deg[j]:.1f} deg; gimbal yaw {tr.gimbal_yaw_deg[j]:.1f} deg; "
            f"altitude {tr.alt_amsl_m[j]:.1f} m AMSL; viewpoint {vp if vp >= 0 else 'none'}; waypoint {j}")


def _sortie_folder(tr: SortieTrack) -> Any:
    from fastkml import containers, enums, features, geometry, styles

    did, k = tr.drone_id, tr.sortie
    style = styles.StyleUrl(url=f"#uav{did}")
    coords = [(round(a, 8), round(b, 8), round(c, 3))
              for a, b, c in zip(tr.lon_deg.tolist(), tr.lat_deg.tolist(), tr.alt_amsl_m.tolist())]
    line = features.Placemark(
        name=f"uav{did} s{k} path", style_url=style,
        description=f"{len(coords)} points: the launch point, then {len(coords) - 1} waypoints",
        # the coordinates as they are: a pygeoif LineString would drop a repeated point (a
        # waypoint where the drone only turns), and the path has one coordinate per point
        kml_geometry=geometry.LineString(kml_coordinates=geometry.Coordinates(coords=coords),
                                         altitude_mode=enums.AltitudeMode.absolute),
    )
    photos = [
        features.Placemark(name=f"uav{did} s{k} photo {n + 1}", style_url=styles.StyleUrl(url=f"#uav{did}"),
                           description=_photo_description(tr, j),
                           kml_geometry=_point(tr.lon_deg[j], tr.lat_deg[j], tr.alt_amsl_m[j]))
        for n, j in enumerate(np.flatnonzero(tr.photo).tolist())
    ]
    photo_folder = containers.Folder(name=f"uav{did} s{k} photos", features=photos, description=f"{len(photos)} photos")
    return containers.Folder(name=f"uav{did} sortie {k}", features=[line, photo_folder])


def _fence_folder(view: MissionView) -> Any:
    from fastkml import containers, enums, features, geometry, styles
    from pygeoif.geometry import Polygon

    if len(view.fence_lat_deg) < 3:
        return None
    ring = [(round(lo, 8), round(la, 8)) for la, lo in zip(view.fence_lat_deg.tolist(), view.fence_lon_deg.tolist())]
    ring.append(ring[0])
    ceiling = "unknown" if view.fence_alt_max_m is None else f"{view.fence_alt_max_m:g} m above the launch points"
    poly = features.Placemark(
        name="geofence", style_url=styles.StyleUrl(url="#geofence"),
        description=f"inclusion polygon, {len(ring) - 1} vertices; ceiling {ceiling}",
        kml_geometry=geometry.Polygon(geometry=Polygon(ring), altitude_mode=enums.AltitudeMode.clamp_to_ground),
    )
    return containers.Folder(name="geofence", features=[poly])


def missions_kml(view: MissionView) -> str:
    """The KML document of a plan (see the module docstring), as UTF-8 text."""
    from fastkml import containers, features, kml, styles

    folders = []
    for i, did in enumerate(view.drone_ids):
        launch = features.Placemark(
            name=f"uav{did} launch", style_url=styles.StyleUrl(url=f"#uav{did}_launch"),
            description=f"launch point of uav{did}, {view.launch_alt_amsl_m[i]:.1f} m AMSL",
            kml_geometry=_point(view.launch_lon_deg[i], view.launch_lat_deg[i], view.launch_alt_amsl_m[i]),
        )
        folders.append(containers.Folder(name=f"uav{did}", features=[launch] + [
            _sortie_folder(tr) for tr in view.tracks_of(did)]))
    fence = _fence_folder(view)
    if fence is not None:
        folders.append(fence)
    n_sorties = max(len(view.tracks_of(d)) for d in view.drone_ids)
    doc = containers.Document(
        name=view.scenario or "missions", styles=_styles(view), features=folders,
        description=f"{len(view.drone_ids)} drones, {n_sorties} sortie(s); altitudes AMSL (altitudeMode absolute)",
    )
    return kml.KML(features=[doc]).to_string(prettyprint=True)


__all__ = ["kml_colour", "missions_kml"]
