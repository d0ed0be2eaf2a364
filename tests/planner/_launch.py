"""The launch point the planner tests plan with: 2 d west of the model, on the ground.

It is the point ``plan()`` chose by itself before the launch point became the caller's
(the mission side's) decision, so that these tests keep checking the same plans.
"""

from __future__ import annotations

import numpy as np


def west_home(mesh, distance_m: float = 20.0) -> np.ndarray:
    """(3,) float: 2 ``distance_m`` in front of the model's -x side, mid-y, at its lowest z."""
    lo, hi = mesh.bounds
    return np.array([lo[0] - 2.0 * distance_m, 0.5 * (lo[1] + hi[1]), lo[2]])
