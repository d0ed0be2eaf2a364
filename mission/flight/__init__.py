"""Flying the exported missions: one MAVSDK vehicle per drone and the fleet orchestrator."""
