"""Exceptions of the simulator package."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error the simulator raises on purpose."""


class LinkError(SimError):
    """A vehicle's UDP endpoint could not be opened (port in use, bad address)."""

    def __init__(self, address: str, reason: str) -> None:
        super().__init__(f"cannot open UDP link {address}: {reason}")
        self.address = address
        self.reason = reason
