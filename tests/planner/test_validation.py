"""The shared field checks: every bad value is a ParamError naming the field and range."""

from __future__ import annotations

import math

import pytest

from planner.errors import ParamError
from planner.validation import check_choice, check_number, check_vector


@pytest.mark.parametrize(
    "value, kwargs, message",
    [
        (math.nan, {"lo": 1, "integer": True}, "runs must be a finite number in [1, inf), got nan"),
        (math.inf, {"lo": 1, "integer": True}, "runs must be a finite number in [1, inf), got inf"),
        (2.5, {"lo": 1, "integer": True}, "runs must be an integer in [1, inf), got 2.5"),
        ("3", {"lo": 1, "integer": True}, "runs must be an integer in [1, inf), got '3'"),
        (True, {"lo": 0}, "runs must be a number in [0, inf), got True"),
        (0, {"lo": 0, "lo_open": True}, "runs must be in (0, inf), got 0"),
        (11, {"lo": 0, "hi": 10}, "runs must be in [0, 10], got 11"),
    ],
    ids=["nan-integer", "inf-integer", "fraction", "string", "bool", "open-low", "high"],
)
def test_bad_numbers_name_the_field_and_the_range(value, kwargs, message):
    with pytest.raises(ParamError) as ei:
        check_number("runs", value, **kwargs)
    assert str(ei.value) == message
    assert ei.value.field == "runs"


@pytest.mark.parametrize("value, kwargs", [(3, {"lo": 1, "integer": True}), (3.0, {"lo": 1, "integer": True}),
                                           (0.5, {"lo": 0, "hi": 1})])
def test_good_numbers_pass(value, kwargs):
    check_number("x", value, **kwargs)


def test_choices_and_vectors():
    check_choice("mode", "full", ("full", "paper"))
    with pytest.raises(ParamError, match="mode"):
        check_choice("mode", "roof", ("full", "paper"))
    check_vector("home_m", [0, 1, 2], 3)
    with pytest.raises(ParamError, match="home_m"):
        check_vector("home_m", [0, 1], 3)
