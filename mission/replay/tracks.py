"""A drone's flown track as the log has it (:func:`drone_track`): its position samples in
the plan's ENU frame, whether it was in the air at each, and the autopilot's state
(flight mode, mission progress, sortie) at each sample.

In the air: the autopilot says so (EXTENDED_SYS_STATE, which can lag behind at a low
status rate) or the drone is more than ``air_height_m`` above its launch point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

from mission.telemetry.reader import FlightLog, LoggedMessage


def unqueued_times(t_ns: np.ndarray, *, min_share: float = 0.5, max_shift: float = 4.0) -> np.ndarray:
    """Log times of position samples with the ground station's queueing taken out.

    The log stamps a sample when the ground station handles it. When its process
    stalls (a loaded host), the samples the vehicle sent meanwhile are handled in one
    burst and stamped together, the older ones late by up to the stall (0.7 s of flight
    at a 20x time warp was seen). A vehicle sends its position at a steady rate, so no
    two samples were sent much closer than the usual (median) interval: going backwards
    from the last sample of a burst (the freshest), each one is put at least
    ``min_share`` of that interval before the next, and moved at most ``max_shift``
    intervals. ``t_ns`` : (m,) int64 ns, non-decreasing; returns the same shape, never
    later than logged."""
    t = np.asarray(t_ns, dtype=np.int64)
    if len(t) < 3:
        return t.copy()
    med = int(np.median(np.diff(t)))
    step, cap = int(med * min_share), int(med * max_shift)
    out = t.copy()
    for k in range(len(t) - 2, -1, -1):
        out[k] = max(t[k] - cap, min(out[k], out[k + 1] - step))
    return out


def step_series(msgs: list[LoggedMessage], key: str) -> tuple[np.ndarray, list]:
    """The log times ((k,) int64 ns) and values of ``key`` of a stream of state changes."""
    return np.array([m.log_time_ns for m in msgs], dtype=np.int64), [m.data.get(key) for m in msgs]


def value_at(times: np.ndarray, values: list, t: np.ndarray, default) -> list:
    """The value of a step series at each time of ``t`` (``default`` before the first)."""
    if len(times) == 0:
        return [default] * len(t)
    idx = np.searchsorted(times, t, side="right") - 1
    return [values[i] if i >= 0 else default for i in idx]


@dataclass
class DroneTrack:
    """One drone's samples; arrays have one row per position sample (m of them).

    t : (m,) int64, log time in ns.  enu : (m, 3) float.  lat, lon, alt : (m,) float.
    in_air : (m,) bool.  mode : flight mode at each sample.  current, sortie : (m,)
    int64, mission item and sortie at each sample (-1 and 1 before any progress).
    armed_t, armed_in_air : the ``in_air`` state changes (times, values).
    progress_t, progress_current, progress_sortie : the mission progress messages.
    """

    t: np.ndarray
    enu: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    in_air: np.ndarray
    mode: list
    current: np.ndarray
    sortie: np.ndarray
    armed_t: np.ndarray
    armed_in_air: list
    progress_t: np.ndarray
    progress_current: list
    progress_sortie: list

    def as_dict(self) -> dict[str, np.ndarray]:
        """The track as :func:`mission.replay.analysis.analyse_flight` returns it
        (``t``, ``enu``, ``in_air``, ``lat``, ``lon``, ``alt``)."""
        return {"t": self.t, "enu": self.enu, "in_air": self.in_air, "lat": self.lat, "lon": self.lon,
                "alt": self.alt}


def drone_track(flog: FlightLog, drone_id: int, origin: tuple[float, float, float], *,
                launch_up_m: float | None, air_height_m: float) -> DroneTrack:
    """Drone ``drone_id``'s track around ``origin`` (lat_deg, lon_deg, alt_amsl_m);
    ``launch_up_m`` is its planned launch point's height in that frame (None: its lowest
    sample)."""
    loc = flog.drone(drone_id, "location")
    t = np.array([m.log_time_ns for m in loc], dtype=np.int64)
    if len(loc):
        lat = np.array([m.data["latitude"] for m in loc])
        lon = np.array([m.data["longitude"] for m in loc])
        alt = np.array([m.data["altitude"] for m in loc])
        e, n, u = pymap3d.geodetic2enu(lat, lon, alt, *origin)
        enu = np.stack([e, n, u], axis=1)
    else:
        lat = lon = alt = np.zeros(0)
        enu = np.zeros((0, 3))
    at, air = step_series(flog.drone(drone_id, "armed"), "in_air")
    in_air = np.array([bool(x) for x in value_at(at, air, t, False)], dtype=bool)
    if len(t):
        base = launch_up_m if launch_up_m is not None else enu[:, 2].min()
        in_air |= enu[:, 2] > base + air_height_m
    mt, modes = step_series(flog.drone(drone_id, "flight_mode"), "mode")
    pt, cur = step_series(flog.drone(drone_id, "mission"), "current")
    _, srt = step_series(flog.drone(drone_id, "mission"), "sortie")
    return DroneTrack(
        t=t, enu=enu, lat=lat, lon=lon, alt=alt, in_air=in_air,
        mode=value_at(mt, modes, t, "UNKNOWN"),
        current=np.array(value_at(pt, cur, t, -1), dtype=np.int64),
        sortie=np.array(value_at(pt, srt, t, 1), dtype=np.int64),
        armed_t=at, armed_in_air=air, progress_t=pt, progress_current=cur, progress_sortie=srt,
    )
