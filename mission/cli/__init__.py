"""The command-line entry points (thin: parse, call, one line per error)."""
