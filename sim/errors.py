"""Exceptions of the simulator package."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error the simulator raises on purpose."""
