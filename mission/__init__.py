"""Colony missions: scenarios, per-drone geodetic missions, export, flight and logs."""
