"""Replaying a flight log against the plan."""
