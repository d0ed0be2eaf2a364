"""The operator of a flight (mission.flight.operator): answers, no answer, Ctrl-C."""

from __future__ import annotations

import asyncio

import pytest

from mission.flight.operator import DECISIONS, Operator


def _operator(ask, *, on_stop="return", timeout_s=5.0):
    warnings: list[str] = []
    return Operator(ask, on_stop=on_stop, decision_timeout_s=timeout_s, warn=warnings.append), warnings


def test_without_an_operator_on_stop_decides_at_once():
    op, warnings = _operator(None, on_stop="land")
    assert asyncio.run(op.decide("?")) == "land" and warnings == []


@pytest.mark.parametrize("answer, want", [(" Resume\n", "resume"), ("hold", "hold"), ("LAND", "land")])
def test_the_answer_is_the_decision(answer, want):
    asked = []

    async def ask(question, choices):
        asked.append((question, tuple(choices)))
        return answer

    op, warnings = _operator(ask)
    assert asyncio.run(op.decide("Fleet paused?")) == want
    assert asked == [("Fleet paused?", DECISIONS)] and warnings == []


@pytest.mark.parametrize("on_stop, want", [("land", "land"), ("hold", "return")])
def test_an_unknown_answer_falls_back_to_on_stop(on_stop, want):
    async def ask(question, choices):
        return "maybe"

    op, warnings = _operator(ask, on_stop=on_stop)
    assert asyncio.run(op.decide("?")) == want
    assert warnings == ["unknown answer 'maybe'"]


def test_no_answer_in_time_falls_back_to_on_stop():
    async def ask(question, choices):
        await asyncio.Event().wait()

    op, warnings = _operator(ask, on_stop="hold", timeout_s=0.05)
    assert asyncio.run(op.decide("?")) == "return"
    assert warnings == ["no answer within 0.05 s"]


def test_hold_without_an_operator_waits_then_returns_home():
    op, warnings = _operator(None, on_stop="hold", timeout_s=0.05)
    assert asyncio.run(op.decide("?")) == "return" and warnings == []


def test_ctrl_c_while_a_question_waits_returns_all_home():
    async def ask(question, choices):
        await asyncio.Event().wait()

    async def go(op):
        asyncio.get_running_loop().call_later(0.05, op.interrupt)
        return await op.decide("?")

    op, warnings = _operator(ask, timeout_s=10.0)
    assert asyncio.run(go(op)) == "return"
    assert op.second_interrupt and warnings == ["second Ctrl-C: returning all home"]


def test_each_ctrl_c_is_taken_once_and_a_resume_starts_counting_again():
    op, _ = _operator(None)
    assert not op.take_interrupt()
    op.interrupt()
    assert op.take_interrupt() and not op.take_interrupt() and not op.second_interrupt
    op.interrupt()
    assert op.take_interrupt() and op.second_interrupt
    op.resumed()
    assert not op.second_interrupt
