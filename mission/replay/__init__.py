"""Replaying a flight log against the plan: the planned side, the flown tracks, the figures (analysis, separation, clearance), the report and the plot."""
