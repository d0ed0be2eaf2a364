"""The operator of a fleet flight (:class:`Operator`): Ctrl-C and the answers to
"hold, return, land or resume?".

The first Ctrl-C (:meth:`Operator.interrupt`) pauses the fleet and asks; a Ctrl-C while
a question waits, or a second one in flight, means "return all home". Without an
operator at a terminal (``ask`` None) ``on_stop`` decides at once, except 'hold', which
waits ``decision_timeout_s`` for a Ctrl-C and then returns all home; an unanswered or
unknown answer is ``on_stop`` too ('hold' again meaning return).

SIGTERM in flight (:meth:`Operator.terminate`) asks nobody: the process is being ended,
so it counts as a second Ctrl-C at once and all return home. Before take-off Ctrl-C and
SIGTERM never reach the operator: :class:`mission.flight.fleet_flight.FleetFlight` stops
the sequence itself (nothing that has not armed arms).
"""

from __future__ import annotations

import asyncio
from typing import Awaitable, Callable, Sequence

#: The answers the operator can give.
DECISIONS = ("hold", "return", "land", "resume")

#: ``ask(question, choices) -> answer``: asks the operator (a terminal, a test).
Ask = Callable[[str, Sequence[str]], Awaitable[str]]


class Operator:
    """Ctrl-C presses and questions of one flight.

    ask : asks the operator, or None (``on_stop`` decides).
    on_stop : :data:`mission.flight.params.ON_STOP`, the answer without an operator.
    decision_timeout_s : wall seconds to wait for an answer (0: no limit).
    warn : tells the user (an unknown or missing answer, the second Ctrl-C).
    """

    def __init__(self, ask: Ask | None, *, on_stop: str, decision_timeout_s: float,
                 warn: Callable[[str], None]) -> None:
        self.ask = ask
        self.on_stop = on_stop
        self.decision_timeout_s = decision_timeout_s
        self.warn = warn
        self.interrupts = 0
        self._event = asyncio.Event()

    def interrupt(self) -> None:
        """Ctrl-C: the first pauses the fleet and asks; the second returns all home."""
        self.interrupts += 1
        self._event.set()

    def terminate(self) -> None:
        """SIGTERM in flight: return all home without asking (a second Ctrl-C at once)."""
        self.interrupts = max(self.interrupts + 1, 2)
        self._event.set()

    def take_interrupt(self) -> bool:
        """True once per Ctrl-C not yet handled."""
        if not self._event.is_set():
            return False
        self._event.clear()
        return True

    @property
    def second_interrupt(self) -> bool:
        """Ctrl-C was pressed twice (since the last resume)."""
        return self.interrupts >= 2

    def resumed(self) -> None:
        """The fleet resumed: the next Ctrl-C is a first one again."""
        self.interrupts = 0

    def _fallback(self) -> str:
        return "return" if self.on_stop == "hold" else self.on_stop

    async def decide(self, question: str) -> str:
        """One of :data:`DECISIONS`: the operator's answer, a Ctrl-C while waiting
        ('return'), or the ``on_stop`` fallback."""
        self._event.clear()
        if self.ask is None and self.on_stop != "hold":
            return self.on_stop
        intr = asyncio.ensure_future(self._event.wait())
        ask = asyncio.ensure_future(self.ask(question, DECISIONS)) if self.ask is not None else None
        tasks = [t for t in (intr, ask) if t is not None]
        try:
            done, _ = await asyncio.wait(tasks, timeout=self.decision_timeout_s or None,
                                         return_when=asyncio.FIRST_COMPLETED)
        finally:
            for t in tasks:
                if not t.done():
                    t.cancel()
        if intr in done:
            self._event.clear()
            self.interrupts = max(self.interrupts, 2)
            self.warn("second Ctrl-C: returning all home")
            return "return"
        if ask is not None and ask in done and ask.exception() is None:
            ans = str(ask.result()).strip().lower()
            if ans in DECISIONS:
                return ans
            self.warn(f"unknown answer {ans!r}")
        elif ask is not None:
            self.warn(f"no answer within {self.decision_timeout_s:g} s")
        return self._fallback()
