"""The MAVLink mission protocol, vehicle side: upload, download, clear, set current.

Only the ``*_INT`` messages are answered (MISSION_REQUEST_INT / MISSION_ITEM_INT), as
MAVSDK uses them and AUTOPILOT_VERSION advertises MAV_PROTOCOL_CAPABILITY_MISSION_INT.
Upload (GCS sends MISSION_COUNT): the vehicle drives the transfer and its retries.
It requests item 0, 1, ... with MISSION_REQUEST_INT and re-requests the awaited item
after a silence of ``mission_retry_wall_s`` (0.1 s), or of 2.5 measured round trips
when that is longer, at most 0.45 s, up to ``mission_max_retries`` (10) times, then
gives up with MISSION_ACK(MAV_MISSION_OPERATION_CANCELLED). There is no back-off on
purpose: MAVSDK 4.1 counts each of its own 0.5 s item timeouts, and each repeated
request for one item, as one of its 5 retries per item, so a vehicle that waits longer
makes it give up sooner. A duplicate item (the answer to a re-request) is ignored. When
the last item arrives the vehicle commits the new mission and sends
MISSION_ACK(ACCEPTED); it re-sends that ACK whenever the last item arrives again, and
also repeats it twice unprompted, one retry interval apart (a real autopilot sends it
once, but MAVSDK 4.1 does not re-send the last item when the ACK is lost: see
``ACK_REPEATS``). A new MISSION_COUNT restarts the upload.
Download (GCS sends MISSION_REQUEST_LIST): MISSION_COUNT, then one MISSION_ITEM_INT per
MISSION_REQUEST_INT; the ground station drives the retries. Mission, fence and rally
lists are kept separately (MAV_MISSION_TYPE 0, 1, 2).

ArduPilot personality: item 0 of the mission is home. On download it carries the
vehicle's current home position (frame MAV_FRAME_GLOBAL, x/y degE7, z AMSL metres),
whatever was uploaded there, and a cleared mission still holds that home item
(count 1), as ArduPilot does.
"""

from __future__ import annotations

import logging
from typing import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_item import (MISSION_TYPE_ALL, MISSION_TYPE_MISSION, MISSION_TYPES,
                              SUPPORTED_FRAMES, MissionItem)

log = logging.getLogger(__name__)


class MissionStore:
    """Mission lists and the transfer state machine of one vehicle.

    ``send(msg)`` sends a pymavlink message; ``home_item()`` gives the ArduPilot home
    item (``None`` for PX4: no home item); ``on_change(mission_type)`` is called after
    a list changed.
    """

    def __init__(self, mav: mavlink.MAVLink, send: Callable, *,
                 home_item: Callable[[], MissionItem] | None,
                 on_change: Callable[[int], None], retry_wall_s: float = 0.1,
                 max_retries: int = 10) -> None:
        self._mav = mav
        self._send = send
        self._home_item = home_item
        self._on_change = on_change
        self._retry_s = retry_wall_s
        self._max_retries = max_retries
        self.lists: dict[int, list[MissionItem]] = {mt: [] for mt in MISSION_TYPES}
        self._up: dict | None = None
        self._last_done: tuple[int, int, int, int] | None = None  # type, count, sys, comp
        self.upload_count = 0
        self._ack_repeats: dict | None = None
        self._rtt_s: float | None = None

    @property
    def retry_interval_s(self) -> float:
        """Silence before a re-request: the configured interval, or 2.5 x the measured
        round trip if that is longer (a re-request sent while the item is still on its way
        makes MAVSDK count a retry, and it gives up after 5 for one item)."""
        if self._rtt_s is None:
            return self._retry_s
        return max(self._retry_s, min(2.5 * self._rtt_s, self.MAX_RETRY_S))

    #: extra copies of the final MISSION_ACK(ACCEPTED) of an upload, one per retry
    #: interval: MAVSDK 4.1 does not re-send the last item when that ACK is lost (it
    #: only counts timeouts and then fails), so a single lost ACK would fail the upload.
    ACK_REPEATS = 2
    #: longest silence before a re-request, below MAVSDK's 0.5 s item timeout (each of
    #: its timeouts counts as one of its 5 retries)
    MAX_RETRY_S = 0.45

    # --- views -----------------------------------------------------------------
    def download_view(self, mission_type: int) -> list[MissionItem]:
        items = list(self.lists.get(mission_type, []))
        if mission_type == MISSION_TYPE_MISSION and self._home_item is not None:
            home = self._home_item()
            if items:
                items[0] = MissionItem(seq=0, frame=home.frame, command=items[0].command,
                                       current=items[0].current,
                                       autocontinue=items[0].autocontinue,
                                       param1=items[0].param1, param2=items[0].param2,
                                       param3=items[0].param3, param4=items[0].param4,
                                       x=home.x, y=home.y, z=home.z,
                                       mission_type=MISSION_TYPE_MISSION)
            else:
                items = [home]
        return items

    @property
    def busy(self) -> bool:
        return self._up is not None

    # --- protocol ----------------------------------------------------------------
    def handle(self, m, now: float) -> bool:
        t = m.get_type()
        if t == "MISSION_COUNT":
            self._start_upload(m, now)
        elif t == "MISSION_ITEM_INT":
            self._item(m, now)
        elif t == "MISSION_REQUEST_LIST":
            mt = getattr(m, "mission_type", MISSION_TYPE_MISSION)
            items = self.download_view(mt)
            self._send(self._mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                      len(items), mt))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            mt = getattr(m, "mission_type", MISSION_TYPE_MISSION)
            items = self.download_view(mt)
            if 0 <= m.seq < len(items):
                it = items[m.seq]
                self._send(self._mav.mission_item_int_encode(
                    m.get_srcSystem(), m.get_srcComponent(), it.seq, it.frame, it.command,
                    it.current, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                    it.x, it.y, it.z, mt))
            else:
                self._ack(m.get_srcSystem(), m.get_srcComponent(),
                          mavlink.MAV_MISSION_INVALID_SEQUENCE, mt)
        elif t == "MISSION_CLEAR_ALL":
            mt = getattr(m, "mission_type", MISSION_TYPE_MISSION)
            if mt == MISSION_TYPE_ALL:
                for k in self.lists:
                    self.lists[k] = []
                    self._on_change(k)
            else:
                self.lists[mt] = []
                self._on_change(mt)
            self._up = None
            self._ack(m.get_srcSystem(), m.get_srcComponent(), mavlink.MAV_MISSION_ACCEPTED, mt)
        elif t == "MISSION_ACK":
            pass  # end of a download: nothing to do
        else:
            return False
        return True

    def _ack(self, sysid: int, compid: int, result: int, mission_type: int) -> None:
        self._send(self._mav.mission_ack_encode(sysid, compid, result, mission_type))

    def _start_upload(self, m, now: float) -> None:
        mt = getattr(m, "mission_type", MISSION_TYPE_MISSION)
        src = (m.get_srcSystem(), m.get_srcComponent())
        if mt not in self.lists:
            self._ack(*src, mavlink.MAV_MISSION_UNSUPPORTED, mt)
            return
        if m.count == 0:
            self.lists[mt] = []
            self._up = None
            self._last_done = None
            self._on_change(mt)
            self._ack(*src, mavlink.MAV_MISSION_ACCEPTED, mt)
            return
        if m.count > 10000:
            self._ack(*src, mavlink.MAV_MISSION_NO_SPACE, mt)
            return
        self._ack_repeats = None
        self._up = {"type": mt, "count": m.count, "next": 0, "items": [], "src": src,
                    "last": now, "retries": 0, "t0": now}
        self._last_done = None
        self._request(now)

    def _request(self, now: float) -> None:
        up = self._up
        if up["retries"] == 0:
            up["first"] = now
        up["last"] = now
        self._send(self._mav.mission_request_int_encode(up["src"][0], up["src"][1], up["next"],
                                                         up["type"]))

    def _item(self, m, now: float) -> None:
        mt = getattr(m, "mission_type", MISSION_TYPE_MISSION)
        up = self._up
        if up is None:
            done = self._last_done
            if done is not None and done[0] == mt and m.seq == done[1] - 1:
                self._ack(done[2], done[3], mavlink.MAV_MISSION_ACCEPTED, mt)  # our ACK was lost
            return
        if mt != up["type"]:
            return
        if m.seq != up["next"]:
            return  # a duplicate (the answer to a re-request) or out of order: the timer re-asks
        if m.frame not in SUPPORTED_FRAMES:
            self._up = None
            self._ack(*up["src"], mavlink.MAV_MISSION_UNSUPPORTED_FRAME, mt)
            return
        up["items"].append(MissionItem.from_msg(m))
        # round-trip estimate from clean round trips; the first estimate may come from a
        # re-requested item (time since the latest request: an under-estimate)
        if up["retries"] == 0:
            rtt = now - up["last"]
            self._rtt_s = rtt if self._rtt_s is None else 0.8 * self._rtt_s + 0.2 * rtt
        elif self._rtt_s is None:
            self._rtt_s = now - up["last"]
        up["next"] += 1
        up["retries"] = 0
        if up["next"] < up["count"]:
            self._request(now)
            return
        self.lists[mt] = up["items"]
        self._up = None
        self._last_done = (mt, up["count"], *up["src"])
        self.upload_count += 1
        log.debug("mission type %d: %d items uploaded in %.2f s", mt, up["count"], now - up["t0"])
        self._on_change(mt)
        self._ack(*up["src"], mavlink.MAV_MISSION_ACCEPTED, mt)
        self._ack_repeats = {"left": self.ACK_REPEATS, "next": now + self._retry_s}

    def tick(self, now: float) -> None:
        """Re-request the awaited item after a silence; give up after too many."""
        rep = self._ack_repeats
        if rep is not None and now >= rep["next"] and self._last_done is not None:
            done = self._last_done
            self._ack(done[2], done[3], mavlink.MAV_MISSION_ACCEPTED, done[0])
            rep["left"] -= 1
            rep["next"] = now + self.retry_interval_s
            if rep["left"] <= 0:
                self._ack_repeats = None
        up = self._up
        if up is None:
            return
        # no back-off: MAVSDK counts each of its own 0.5 s item timeouts as one of its 5
        # retries, so a silent vehicle makes it give up sooner, not later
        if now - up["last"] < self.retry_interval_s:
            return
        up["retries"] += 1
        if up["retries"] > self._max_retries:
            self._up = None
            self._ack(*up["src"], mavlink.MAV_MISSION_OPERATION_CANCELLED, up["type"])
            log.info("mission upload abandoned at item %d/%d", up["next"], up["count"])
            return
        self._request(now)
