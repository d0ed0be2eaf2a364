"""Keeping the fleet together while it flies one sortie (:class:`SortieWatch`).

Every 50 ms of wall time, until every drone flew its sortie and landed:

* Ctrl-C (:class:`mission.flight.operator.Operator`): the flying drones hold and the
  operator is asked hold / return / land / resume; a second Ctrl-C returns all home;
* a drone that stopped (:meth:`mission.flight.drone_run.DroneRun.stopped_reason`: link
  lost, failsafe RTL/LAND, landed mid-mission) makes the others hold, and the operator
  decides (resume is not offered: the stopped drone cannot rejoin);
* the fleet clock (:class:`mission.flight.formation_keeper.FormationKeeper`, when the
  plan has a clock and ``FlightParams.formation_clock``) runs beside the watch: it
  speeds up a drone that is behind the plan's clock and slows the others, the clock
  itself slowing to the slowest drone;
* a drone ``lag_waypoints`` waypoints behind the most advanced one (with the fleet
  clock: ``lag_limit_s`` of planned time behind the clock, the plan's tolerated skew or 3 s,
  :meth:`mission.flight.formation_keeper.FormationKeeper.laggards`) makes the drones
  ahead hold until it caught up, then the fleet resumes. With the fleet clock a drone
  ahead is held only where the plan says it may wait (standing in its hold at a
  ``hold_safe`` waypoint, :func:`mission.paths.separation.hold_clearance`: no other
  drone's nearby legs pass within the separation); until it gets to one it flies on at
  the clock's slowest ratio. Without the clock they hold where they are;
* a drone that flew its sortie is sent home if its mission does not end with RTL or
  LAND, and counts as landed once on the ground (or lost, if its link goes on the way
  home: its own failsafe brings it back);
* past ``sortie_timeout_s`` all return home.

An abort (return or land of all, a timeout) waits for the drones to land and raises
:class:`mission.errors.FlightError` with the outcome (``aborted: <why>``).
"""

from __future__ import annotations

import asyncio
import time
from typing import Callable, Sequence

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.errors import FlightError
from mission.flight.drone_run import ACTIVE, DroneRun, command_all
from mission.flight.formation_keeper import FormationKeeper
from mission.flight.landing import wait_landed
from mission.flight.operator import Operator
from mission.flight.params import FlightParams

#: A mission ending with one of these brings the drone down by itself.
LANDING_COMMANDS = (mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, mavlink.MAV_CMD_NAV_LAND)
#: Wall seconds between two looks at the fleet.
POLL_S = 0.05


class SortieWatch:
    """One sortie ``k`` of ``runs`` (their sortie set, their missions started).

    ``event(level, message)`` tells the user and the log; ``refresh()`` redraws the
    live view.
    """

    def __init__(self, runs: Sequence[DroneRun], k: int, params: FlightParams, operator: Operator, *,
                 event: Callable[[str, str], None], refresh: Callable[[], None],
                 keeper: FormationKeeper | None = None) -> None:
        self.runs = list(runs)
        self.k = k
        self.params = params
        self.operator = operator
        self.event = event
        self.refresh = refresh
        self.keeper = keeper if keeper is not None and keeper.enabled else None
        #: names of the drones the others hold for (they fell behind)
        self.paused_by: set[str] = set()
        self.outcome = ""

    def _warn(self, message: str) -> None:
        self.event("WARNING", message)

    def _stopped(self, run: DroneRun) -> str:
        return run.stopped_reason(self.params.link_timeout_s)

    async def _command(self, what: str, runs: Sequence[DroneRun]) -> None:
        await command_all(what, runs, self._warn)

    async def handle_decision(self, decision: str, why: str) -> bool:
        """Apply hold / return / land / resume to the fleet; True if the sortie goes on
        (resume falls back to return when some drone stopped)."""
        runs = self.runs
        if decision == "resume":
            if all(not self._stopped(r) for r in runs):
                self.event("INFO", f"resuming the mission ({why})")
                await self._command("resume", [r for r in runs if not r.finished()])
                for r in runs:
                    r.status = "flying"
                self.paused_by.clear()
                self.operator.resumed()
                return True
            decision = "return"
        if decision == "hold":
            self.event("WARNING", f"fleet holding ({why}); Ctrl-C again returns all home")
            return True
        self.event("WARNING", f"{'returning all home' if decision == 'return' else 'landing all'} ({why})")
        await self._command(decision, runs)
        for r in runs:
            r.status = "aborted"
        self.outcome = f"aborted: {why}"
        return False

    async def _on_interrupt(self) -> tuple[bool, bool]:
        """A Ctrl-C: (go on, holding)."""
        if self.operator.second_interrupt:
            await self.handle_decision("return", "second Ctrl-C")
            return False, False
        self.event("WARNING", "Ctrl-C: pausing the fleet")
        moving = [r for r in self.runs if r.status in ("flying", "behind")]
        await self._command("hold", moving)
        for r in moving:
            r.status = "paused"
        decision = await self.operator.decide("Fleet paused. hold, return, land or resume?")
        why = "second Ctrl-C" if self.operator.second_interrupt else "operator"
        if not await self.handle_decision(decision, why):
            return False, False
        return True, decision == "hold"

    async def _on_stopped(self, stopped: list[tuple[DroneRun, str]]) -> bool:
        """Drones stopped: the others hold, the operator decides; True if the sortie goes on."""
        for r, why in stopped:
            r.status = "stopped"
            r.stop_reason = why
        others = [r for r in self.runs if r.status in ACTIVE]
        names = ", ".join(f"{r.name} ({why})" for r, why in stopped)
        self.event("WARNING", f"{names} stopped; pausing {', '.join(o.name for o in others) or 'nobody'}")
        await self._command("hold", [o for o in others if o.status != "paused"])
        for o in others:
            o.status = "paused"
        decision = await self.operator.decide(f"{names} stopped; the others hold. hold, return, land?")
        if decision == "resume":
            decision = "return"
        return await self.handle_decision(decision, f"{names} stopped")

    async def _keep_in_step(self, behind_since: dict[str, float]) -> None:
        """Hold the drones ahead of one that fell ``lag_waypoints`` behind; resume when
        it caught up."""
        active = [r for r in self.runs if r.status in ACTIVE]
        if not active:
            return
        idx = {r.name: r.waypoint_index() for r in active}
        lead = max(idx.values())
        now = time.monotonic()
        if self.keeper is not None:
            # on the plan's clock: the drones leave some waypoints at their own planned
            # times, so waypoint indices may differ by plan
            laggards = self.keeper.laggards(active)
        else:
            laggards = [r for r in active if lead - idx[r.name] >= self.params.lag_waypoints]
        for r in active:
            if r in laggards:
                behind_since.setdefault(r.name, now)
            else:
                behind_since.pop(r.name, None)
        if laggards and not self.paused_by:
            names = ", ".join(f"{r.name} (wp {idx[r.name]}, lead {lead})" for r in laggards)
            where = " at their next hold-safe waypoint" if self.keeper else ""
            self.event("WARNING", f"{names} fell behind; the others hold{where} until it catches up")
            for r in laggards:
                r.status = "behind"
            self.paused_by = {r.name for r in laggards}
        caught_up = bool(self.paused_by) and self._held_for_caught_up(idx, active)
        if laggards and self.paused_by and not caught_up:
            ahead = [r for r in active if r not in laggards and r.status == "flying"]
            if self.keeper is not None:
                ahead = [r for r in ahead if self.keeper.at_safe_hold(r)]
            if ahead:
                await self._command("hold", ahead)
                for r in ahead:
                    r.status = "paused"
        elif self.paused_by and (not laggards or caught_up):
            paused = [r for r in active if r.status == "paused" and not r.finished()]
            self.event("INFO", f"{', '.join(sorted(self.paused_by))} caught up; resuming")
            if self.keeper is not None:
                # standing in a hold: resumed by the clock, to leave on it
                paused = [r for r in paused if not self.keeper.adopt_hold(r)]
            await self._command("resume", paused)
            for r in active:
                r.status = "flying"
            self.paused_by.clear()

    def _held_for_caught_up(self, idx: dict[str, int], active) -> bool:
        """The drones the others hold for reached the held ones (they may pass them between
        two looks at a high time warp: the held ones then look behind, yet must go on)."""
        held = [idx[r.name] for r in active if r.status == "paused"]
        return bool(held) and all(idx.get(n, 0) >= min(held) for n in self.paused_by)

    async def _bring_home(self) -> None:
        """Drones that flew the sortie: sent home if needed, then landed or lost."""
        for r in self.runs:
            st = r.vehicle.state
            if r.status == "flying" and r.finished():
                r.status = "returning"
                if st.in_air and st.flight_mode not in ("RETURN_TO_LAUNCH", "LAND"):
                    last = r.sortie.items[-1].command if r.sortie.items else 0
                    if last not in LANDING_COMMANDS:
                        try:
                            await r.vehicle.return_to_launch()
                        except FlightError as e:
                            self._warn(f"{r.name}: {e}")
                self.event("INFO", f"{r.name}: sortie {self.k} flown")
            if r.status == "returning" and not r.vehicle.state.in_air:
                r.status = "landed"
                self.event("INFO", f"{r.name}: landed")
            elif r.status == "returning" and self._stopped(r) == "link lost":
                r.status = "lost"
                self._warn(f"{r.name}: link lost on its way home (it flew its sortie; "
                           "its own failsafe brings it home)")

    async def run(self) -> None:
        """Watch until every drone flew its sortie and landed (see the module docstring)."""
        deadline = time.monotonic() + self.params.sortie_timeout_s
        behind_since: dict[str, float] = {}
        clock = asyncio.get_running_loop().create_task(self.keeper.run()) if self.keeper else None
        try:
            await self._watch(deadline, behind_since)
        finally:
            if clock is not None:
                clock.cancel()
                try:
                    await clock
                except asyncio.CancelledError:
                    pass
                self.event("INFO", f"sortie {self.k}: {self.keeper.summary()}")

    async def _watch(self, deadline: float, behind_since: dict[str, float]) -> None:
        p = self.params
        aborted = False
        holding = False
        while True:
            self.refresh()
            if time.monotonic() > deadline:
                self.event("ERROR", f"sortie {self.k} took longer than {p.sortie_timeout_s:g} s; all return home")
                await self._command("return", self.runs)
                aborted = True
                self.outcome = "aborted: sortie timeout"
                break
            if self.operator.take_interrupt():
                go_on, holding = await self._on_interrupt()
                if not go_on:
                    aborted = True
                    break
                continue
            if holding:
                await asyncio.sleep(POLL_S)
                continue
            stopped = [(r, self._stopped(r)) for r in self.runs if r.status in ACTIVE]
            stopped = [(r, why) for r, why in stopped if why]
            if stopped:
                if not await self._on_stopped(stopped):
                    aborted = True
                    break
                holding = True
                continue
            await self._keep_in_step(behind_since)
            await self._bring_home()
            if all(r.status in ("landed", "lost") for r in self.runs):
                break
            await asyncio.sleep(POLL_S)
        await wait_landed(self.runs, timeout_s=p.land_timeout_s, event=self.event, refresh=self.refresh)
        if aborted:
            raise FlightError(self.outcome)
