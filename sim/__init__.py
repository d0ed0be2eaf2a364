"""Colony's lightweight point-mass MAVLink vehicle simulator (pymavlink, MAVLink 2 over UDP)."""
