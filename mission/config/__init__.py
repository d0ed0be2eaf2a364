"""Scenario files and the validated settings they load into (scenario, mission, vehicle)."""
