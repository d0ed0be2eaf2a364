"""Mission execution: the order in which nav, do and condition items run.

ArduCopter (AP_Mission's scheduler, reproduced): item 0 is home and never flown. One
navigation command (WAYPOINT 16, LOITER_UNLIM 17, LOITER_TIME 19, RETURN_TO_LAUNCH
20, LAND 21, TAKEOFF 22) is active at a time. When it completes, the scheduler scans
forward: the first do/condition item found before the next navigation command is
started at once, then the next navigation command starts in the same step; the
remaining do/condition items before that navigation command then run one after
another while it flies (a CONDITION_YAW 115 or CONDITION_DELAY 112 blocks the items
after it until it is satisfied; a do/condition item still running when the navigation
command completes is abandoned). So the items *after* waypoint N run when N is
complete (after its hold time, p1), i.e. at the start of the leg to N+1.
Practical consequence for a photo at waypoint N: put CONDITION_YAW and
DO_MOUNT_CONTROL *before* waypoint N (they run during the leg to N) and the
DO_DIGICAM_CONTROL / IMAGE_START_CAPTURE *after* waypoint N with a hold time p1 > 0,
so the photo is taken at N with the vehicle stopped, turned and the gimbal settled.
NAV_WAYPOINT's yaw (p4) is ignored; the heading follows the yaw mode
(``sim.guidance``): WP_YAW_BEHAVIOR's default (2: face the next waypoint), a
CONDITION_YAW heading, a DO_MOUNT_CONTROL heading (3.6+, pitch-only mount) or a region of
interest (DO_SET_ROI). A waypoint start keeps an ROI, keeps a CONDITION_YAW heading only
on 4.x with WP_YAW_BEHAVIOR 0, and resets the rest to the default (3.x
``Copter::auto_wp_start``, master ``ModeAuto::wp_start``); a running CONDITION_YAW keeps
re-asserting its heading until within 2 deg (``verify_yaw``). Entering AUTO clears an ROI
left from before (``ModeAuto::init``: ROI -> HOLD). A waypoint with a hold p1 counts its
whole seconds from arrival (``ModeAuto::verify_nav_wp``). MISSION_ITEM_REACHED is sent
for navigation items.

PX4 (Navigator, simplified): items run strictly in order from item 0; do items execute
instantly when reached in the sequence; a waypoint with a finite yaw p4 turns to that
heading during the leg and counts as reached only within MIS_YAW_ERR of it, then holds
p1 seconds; NaN yaw faces the direction of travel. CONDITION_YAW is not supported
(ignored). MISSION_ITEM_REACHED is sent for every item.

Both: a mission that ends without RTL/LAND hovers at its last position (mission state
COMPLETE, mode unchanged); TAKEOFF climbs vertically; LAND and RETURN_TO_LAUNCH
complete on touchdown (the vehicle disarms). DO_JUMP and spline waypoints are not
simulated (ignored); PX4 ignores ROI items.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sim.mission_item import FRAME_MISSION, MissionItem
from sim.pointmass import wrap_deg

if TYPE_CHECKING:
    from sim.vehicle import SimVehicle

NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
                NAV_LAND, NAV_TAKEOFF)
CONDITION_DELAY = 112
CONDITION_YAW = 115
DO_CHANGE_SPEED = 178
DO_DIGICAM_CONTROL = 203
DO_MOUNT_CONTROL = 205
DO_SET_ROI_LOCATION = 195
DO_SET_ROI_NONE = 197
DO_SET_ROI = 201
DO_GIMBAL_MANAGER_PITCHYAW = 1000
IMAGE_START_CAPTURE = 2000
IMAGE_STOP_CAPTURE = 2001

# MISSION_STATE
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


def is_nav(cmd: int) -> bool:
    return cmd in NAV_COMMANDS or 16 <= cmd < 100


class MissionExecutor:
    """Runs the vehicle's mission; ``update(dt)`` is called every simulation step in AUTO."""

    def __init__(self, vehicle: "SimVehicle", *, ardupilot: bool) -> None:
        self.v = vehicle
        self.apm = ardupilot
        self.items: list[MissionItem] = []
        self.first = 1 if ardupilot else 0
        self.reset()

    # --- state ---------------------------------------------------------------
    def reset(self) -> None:
        self.nav_idx: int | None = None
        self.nav_loaded = False
        self.do_idx: int | None = None
        self.do_loaded = False
        self.do_all_done = False
        self.nav_state: dict = {}
        self.do_state: dict = {}
        self.complete = False
        self.started = False
        self.current = self.first
        self._start_at: int | None = None

    def load(self, items: list[MissionItem]) -> None:
        self.items = items
        self.reset()

    @property
    def has_mission(self) -> bool:
        return len(self.items) > self.first

    def set_current(self, seq: int) -> bool:
        if not (0 <= seq < len(self.items)):
            return False
        if self.apm and seq == 0:
            seq = 1
        self.nav_idx = None
        self.nav_loaded = self.do_loaded = False
        self.do_idx = None
        self.complete = False
        self._start_at = seq
        self.current = seq
        return True

    def start_or_resume(self) -> None:
        """Entering AUTO: restart if complete or never started, else resume the nav item.
        ArduCopter: an ROI left from a previous run stops steering the yaw."""
        if self.apm:
            self.v.clear_roi_on_auto()
        if self.complete or not self.started:
            start = self._start_at if self._start_at is not None else self.first
            self.reset()
            self._start_at = start
            self.current = start
        else:
            # resume: restart the current navigation command
            self._start_at = self.nav_idx if self.nav_idx is not None else self.current
            self.nav_idx = None
            self.nav_loaded = self.do_loaded = False
        self.started = True

    def state(self, in_auto: bool) -> int:
        if not self.has_mission:
            return NO_MISSION
        if self.complete:
            return COMPLETE
        if not self.started:
            return NOT_STARTED
        return ACTIVE if in_auto else PAUSED

    def nav_points(self):
        """ENU position (east, north, up above the ENU origin) of every positional nav item."""
        for it in self.items[self.first:]:
            if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_TAKEOFF,
                              NAV_LAND) and it.frame != FRAME_MISSION:
                if it.command == NAV_TAKEOFF or (it.x == 0 and it.y == 0):
                    hx, hy, _ = self.v.home_enu()
                    yield it.seq, hx, hy, self.v.item_up_m(it)
                else:
                    yield (it.seq, *self.v.item_enu(it))

    # --- running ---------------------------------------------------------------
    def update(self) -> None:
        if self.complete or not self.items:
            return
        if self.apm:
            self._update_apm()
        else:
            self._update_px4()

    def _finish(self) -> None:
        self.complete = True
        self.nav_loaded = False
        self.v.on_mission_complete()

    def _update_apm(self) -> None:
        if not self.nav_loaded:
            if not self._advance_nav():
                self._finish()
                return
        elif self._verify(self.items[self.nav_idx], self.nav_state):
            self.v.send_item_reached(self.nav_idx)
            self.nav_loaded = False
            if not self._advance_nav():
                self._finish()
                return
        if not self.do_loaded:
            self._advance_do()
        elif self._verify(self.items[self.do_idx], self.do_state):
            self.do_loaded = False

    def _advance_nav(self) -> bool:
        self.do_idx = None
        self.do_loaded = False
        self.do_all_done = False
        if self._start_at is not None:
            i = self._start_at
            self._start_at = None
        else:
            i = self.first if self.nav_idx is None else self.nav_idx + 1
        while True:
            if i >= len(self.items):
                return False
            it = self.items[i]
            if is_nav(it.command):
                self.nav_idx = i
                self.nav_loaded = True
                self.nav_state = {}
                self.current = i
                self.v.on_current_changed()
                self._start(it, self.nav_state)
                break
            if not self.do_loaded:
                self.do_idx = i
                self.do_loaded = True
                self.do_state = {}
                self._start(it, self.do_state)
            i += 1
        if not self.do_loaded:
            self.do_all_done = True
        return True

    def _advance_do(self) -> None:
        if self.do_loaded or self.do_all_done:
            return
        i = self.first if self.do_idx is None else self.do_idx + 1
        if i >= len(self.items) or is_nav(self.items[i].command):
            self.do_all_done = True
            return
        self.do_idx = i
        self.do_loaded = True
        self.do_state = {}
        self._start(self.items[i], self.do_state)

    def _update_px4(self) -> None:
        if self.nav_idx is None:
            self.nav_idx = self._start_at if self._start_at is not None else self.first
            self._start_at = None
            self.nav_loaded = False
        for _ in range(len(self.items) + 1):
            if self.nav_idx >= len(self.items):
                self._finish()
                return
            it = self.items[self.nav_idx]
            if self.current != self.nav_idx:
                self.current = self.nav_idx
                self.v.on_current_changed()
            if not self.nav_loaded:
                self.nav_state = {}
                self._start(it, self.nav_state)
                self.nav_loaded = True
            if not self._verify(it, self.nav_state):
                return
            self.v.send_item_reached(self.nav_idx)
            self.nav_idx += 1
            self.nav_loaded = False

    # --- individual commands ----------------------------------------------------
    def _start(self, it: MissionItem, st: dict) -> None:
        v = self.v
        c = it.command
        st["t0"] = v.sim_time_s
        if c == NAV_TAKEOFF:
            st["alt"] = max(v.item_up_m(it), 0.5)
            v.guide_takeoff(st["alt"])
        elif c in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM):
            target = v.item_enu(it) if (it.x or it.y) else v.here_enu(alt=v.item_up_m(it))
            st["target"] = target
            yaw = None
            if not self.apm and c == NAV_WAYPOINT and math.isfinite(it.param4):
                yaw = it.param4 % 360.0
            st["yaw"] = yaw
            v.guide_goto(target, yaw_deg=yaw, wp_start=True)
        elif c == NAV_LAND:
            target = v.item_enu(it) if (it.x or it.y) else None
            v.guide_land(target)
        elif c == NAV_RETURN_TO_LAUNCH:
            v.guide_rtl()
        elif c == CONDITION_YAW and self.apm:
            angle, rate, direction, rel = it.param1, it.param2, it.param3, it.param4
            target = (v.heading_deg + (angle if direction >= 0 else -angle)) if rel else angle
            st["yaw"] = target % 360.0
            v.set_fixed_yaw(st["yaw"], rate_deg_s=rate if rate > 0 else None)
        elif c == CONDITION_DELAY:
            st["delay"] = max(0.0, it.param1)
        else:
            v.do_command(c, (it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z),
                         seq=it.seq, frame=it.frame, int_coords=True)

    def _verify(self, it: MissionItem, st: dict) -> bool:
        v = self.v
        c = it.command
        if c == NAV_TAKEOFF:
            return v.pm.u_m >= st["alt"] - 0.3
        if c in (NAV_WAYPOINT, NAV_LOITER_TIME):
            # ArduPilot keeps the hold as whole seconds (AP_Mission: uint16 cmd.p1)
            hold = float(int(max(0.0, it.param1))) if self.apm else it.param1
            if "arrived" not in st:
                radius = it.param2 if (c == NAV_WAYPOINT and it.param2 > 0) else \
                    v.settings.acceptance_radius_m
                if hold > 0:
                    radius = min(radius, 0.5)  # a hold stops on the point
                if v.distance_to(st["target"]) > radius:
                    return False
                if st.get("yaw") is not None and \
                        abs(wrap_deg(st["yaw"] - v.heading_deg)) > v.settings.yaw_error_deg:
                    return False
                st["arrived"] = v.sim_time_s
            return v.sim_time_s - st["arrived"] >= max(0.0, hold)
        if c == NAV_LOITER_UNLIM:
            return False
        if c in (NAV_LAND, NAV_RETURN_TO_LAUNCH):
            return not v.armed and v.pm.landed
        if c == CONDITION_YAW and self.apm:
            v.set_fixed_yaw(st["yaw"], keep=True)
            return abs(wrap_deg(st["yaw"] - v.heading_deg)) < 2.0
        if c == CONDITION_DELAY:
            return v.sim_time_s - st["t0"] >= st["delay"]
        return True
