"""Colony planner: from a 3D model of a structure to the virtual leader's inspection path.

Pure functions on numpy arrays; file reading lives in :mod:`planner.model_io` only.
"""
