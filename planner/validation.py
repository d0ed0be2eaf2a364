"""Small checks used by the ``__post_init__`` of every parameter dataclass.

Each raises :class:`planner.errors.ParamError` naming the field and the allowed range,
e.g. ``overlap_w must be in [0, 1), got 1.2``.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any, Iterable

from planner.errors import ParamError


def _fmt_range(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    left = "(" if (lo_open or lo is None) else "["
    right = ")" if (hi_open or hi is None) else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def check_number(
    field: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
) -> None:
    """Check that ``value`` is a finite real (an int if ``integer``) inside the range.

    ``lo``/``hi`` of ``None`` mean unbounded; ``lo_open``/``hi_open`` exclude the bound.
    """
    rng = _fmt_range(lo, hi, lo_open, hi_open)
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParamError(field, f"must be {kind} in {rng}, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParamError(field, f"must be a finite number in {rng}, got {value!r}")
    if integer and int(v) != v:
        raise ParamError(field, f"must be {kind} in {rng}, got {value!r}")
    bad = (
        (lo is not None and (v < lo or (lo_open and v == lo)))
        or (hi is not None and (v > hi or (hi_open and v == hi)))
    )
    if bad:
        raise ParamError(field, f"must be in {rng}, got {value!r}")


def check_choice(field: str, value: Any, choices: Iterable[str]) -> None:
    """Check that ``value`` is one of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise ParamError(field, f"must be one of {', '.join(map(repr, choices))}, got {value!r}")


def check_vector(field: str, value: Any, length: int) -> None:
    """Check that ``value`` is a sequence of ``length`` finite numbers."""
    try:
        items = list(value)
    except TypeError:
        raise ParamError(field, f"must be a list of {length} numbers, got {value!r}") from None
    if len(items) != length:
        raise ParamError(field, f"must be a list of {length} numbers, got {value!r}")
    for i, item in enumerate(items):
        check_number(f"{field}[{i}]", item)


def check_bool(field: str, value: Any) -> None:
    """Check that ``value`` is a bool (YAML ``true`` / ``false``)."""
    if not isinstance(value, bool):
        raise ParamError(field, f"must be true or false, got {value!r}")
