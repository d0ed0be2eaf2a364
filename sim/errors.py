"""Exceptions of the simulator package: one base, subclasses that build their own messages."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error the simulator raises on purpose."""


class ConfigError(SimError, ValueError):
    """A simulator setting is out of its allowed range (``VehicleConfig``, ``SimFleet``,
    fault injection, a stored mission item).

    ``field`` is the setting's name (``speedup``), ``reason`` the rest of the sentence
    (``must be in (0, 1000], got 0``); the message is both: ``speedup must be in (0,
    1000], got 0``. It is also a ``ValueError`` (as the simulator's bad settings always
    were), so a caller that catches ``ValueError`` around the simulator keeps working.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field} {reason}")


class LinkError(SimError):
    """A vehicle's UDP endpoint could not be opened (port in use, bad address)."""

    def __init__(self, address: str, reason: str) -> None:
        super().__init__(f"cannot open UDP link {address}: {reason}")
        self.address = address
        self.reason = reason
