"""Exceptions of the planner package: one base, subclasses that build their own messages."""

from __future__ import annotations


class PlannerError(Exception):
    """Base of every error the planner raises on purpose."""


class ParamError(PlannerError, ValueError):
    """A parameter is out of its allowed range.

    ``field`` is the parameter's name (``overlap_w``), ``reason`` the rest of the
    sentence (``must be in [0, 1), got 1.2``). The scenario loader prefixes the
    file and the section, so users read
    ``scenarios/x.yaml: formation.overlap_w: must be in [0, 1), got 1.2``.
    """

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field} {reason}")


class ModelError(PlannerError):
    """The 3D model cannot be used (missing, unreadable, empty, flat, NaN, wrong units...)."""
