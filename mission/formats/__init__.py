"""Files: raw mission items, QGroundControl .plan, Mission Planner .waypoints, dialects, outputs."""
