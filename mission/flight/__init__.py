"""Flying the exported missions on a fleet.

fleet_mission (what OUT holds, ready to fly), params (FlightParams), vehicles (one
vehicle over MAVSDK: the only module importing mavsdk), mission_diff (the uploaded
mission against the vehicle's), drone_run (one drone during the flight), preflight,
upload, watch, landing (the phases), operator (Ctrl-C and questions), recorder (the
MCAP log as flown), live_view, clock, frames, fleet_flight (the orchestrator) and
simulated (the --sim switch: the only module importing sim).
"""
