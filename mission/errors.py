"""Exceptions of the mission package: one base, subclasses for each boundary."""

from __future__ import annotations


class MissionError(Exception):
    """Base of every error the mission package raises on purpose."""


class FieldError(MissionError, ValueError):
    """A field of one of mission's parameter dataclasses is out of its allowed range.

    Raised by ``__post_init__`` (:mod:`mission.config.validation`). ``field`` is the
    field's name (``max_alt_m``), ``reason`` the rest of the sentence (``must be in
    (0, inf), got -1``); the scenario loader adds the file and the section and raises
    :class:`ScenarioError`.
    """

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field} {reason}")


class ScenarioError(MissionError):
    """A scenario file is missing, unreadable, or has a field out of range.

    The message names the file and the field path:
    ``scenarios/x.yaml: formation.overlap_w: must be in [0, 1), got 1.2``.
    """


class PlanFileError(MissionError):
    """A QGroundControl ``.plan`` or ``.waypoints`` file cannot be read or is invalid."""


class CheckError(MissionError):
    """A safety check failed where an operator would want a stop."""


class UploadError(MissionError):
    """Uploading, downloading or verifying a mission on a vehicle failed."""


class FlightError(MissionError):
    """A flight could not start or had to be stopped."""


class LogError(MissionError):
    """A flight log (MCAP) cannot be written or read."""


class Interrupted(FlightError):
    """The user stopped the flight (Ctrl-C, SIGTERM) before any drone took off.

    ``signal_name`` is ``"SIGINT"`` or ``"SIGTERM"`` (the CLI exits 130 or 143).
    """

    def __init__(self, message: str, *, signal_name: str = "SIGINT"):
        self.signal_name = signal_name
        super().__init__(message)


class PlanRejected(MissionError):
    """A plan set that must not fly: edited, mixed, or with items outside its own limits
    (``fly-mission`` refuses it before connecting to any vehicle; exit 2)."""
