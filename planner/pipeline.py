"""The planning pipeline: model -> formation -> viewpoints -> path -> coverage.

STUB: owned by the planner-core work. ``PlanResult`` is the contract with mission/.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.formation import Formation
from planner.viewpoints import Viewpoints


@dataclass(frozen=True)
class PlanResult:
    """Everything the mission side needs, in the planning frame (metres, z up).

    mesh : the cleaned trimesh.Trimesh the plan was made on (written as model.ply).
    order : (n,) int, the chosen solver's visiting order of ``viewpoints``.
    leader_points_m : (n, 3) float, viewpoints in visiting order.
    leader_look : (n, 3) float, unit look vectors in visiting order.
    home_m : (3,) float or None, the launch point used for ``endpoints: home``.
    solver_runs : per solver name, a summary dict (J mean/std, length, wall time...).
    coverage : coverage fractions (overall, vertical, horizontal), or None if disabled.
    timings_s : wall time of each stage.
    """

    mesh: Any
    formation: Formation
    viewpoints: Viewpoints
    order: np.ndarray
    leader_points_m: np.ndarray
    leader_look: np.ndarray
    home_m: np.ndarray | None = None
    solver_runs: dict[str, Any] = field(default_factory=dict)
    coverage: dict[str, Any] | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
