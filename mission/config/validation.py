"""Field checks for mission's parameter dataclasses, raising :class:`mission.errors.FieldError`.

The range checks are the planner's (:mod:`planner.validation`, so both packages word
their messages alike: ``max_alt_m must be in (0, inf), got -1``); this module wraps them
at the package boundary so that mission's dataclasses raise mission's error, and adds
the shapes only mission's settings have (flags, lists of points, lists of names).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from mission.errors import FieldError
from planner import validation as _pv
from planner.errors import ParamError


def check_number(field: str, value: Any, **bounds: Any) -> None:
    """A finite real inside a range (keywords of :func:`planner.validation.check_number`)."""
    try:
        _pv.check_number(field, value, **bounds)
    except ParamError as e:
        raise FieldError(e.field, e.reason) from e


def check_choice(field: str, value: Any, choices: Iterable[str]) -> None:
    """One of ``choices``."""
    try:
        _pv.check_choice(field, value, choices)
    except ParamError as e:
        raise FieldError(e.field, e.reason) from e


def check_vector(field: str, value: Any, length: int) -> None:
    """A sequence of ``length`` finite numbers."""
    try:
        _pv.check_vector(field, value, length)
    except ParamError as e:
        raise FieldError(e.field, e.reason) from e


def check_bool(field: str, value: Any) -> None:
    """``True`` or ``False`` (not 0 / 1 or a string)."""
    if not isinstance(value, bool):
        raise FieldError(field, f"must be true or false, got {value!r}")


def check_points(field: str, value: Any, dim: int, *, min_count: int = 1) -> None:
    """A list of at least ``min_count`` points of ``dim`` finite numbers each."""
    what = "[x, y, z]" if dim == 3 else "[x, y]"
    least = "" if min_count <= 1 else f"at least {min_count} "
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) < max(min_count, 1):
        raise FieldError(field, f"must be a list of {least}{what} points, got {value!r}")
    for i, p in enumerate(value):
        check_vector(f"{field}[{i}]", p, dim)


def check_names(field: str, value: Any, choices: Iterable[str], *, what: str = "names") -> None:
    """A list of ``what`` (e.g. "check names"), each one of ``choices``."""
    choices = tuple(choices)
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise FieldError(field, f"must be a list of {what} ({', '.join(choices)}), got {value!r}")
    for i, name in enumerate(value):
        check_choice(f"{field}[{i}]", name, choices)


__all__ = ["check_bool", "check_choice", "check_names", "check_number", "check_points", "check_vector"]
