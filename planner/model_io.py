"""Loading 3D models (STL, PLY mesh or point cloud, OBJ) into the planning frame.

STUB: owned by the planner-core work; the fields of ModelSpec are the scenario contract.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.errors import ParamError
from planner.validation import check_choice, check_number

UNITS_TO_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "ft": 0.3048, "in": 0.0254}


@dataclass(frozen=True)
class ModelSpec:
    """Where the model comes from and how to bring it into the planning frame (metres, z up).

    Exactly one of ``path`` (a model file) or ``procedural`` (a model built in code:
    ``small_tower``, ``twin_tower``) is given.
    """

    path: str | None = None
    procedural: str | None = None
    units: str = "m"
    up_axis: str = "z"
    scale: float = 1.0
    rotate_z_deg: float = 0.0
    transform: tuple[float, ...] | None = None  # 16 numbers, row-major 4x4, applied last
    ground: bool = True  # shift so that the lowest point is at z = 0

    def __post_init__(self) -> None:
        if (self.path is None) == (self.procedural is None):
            raise ParamError("path", "give exactly one of model.path or model.procedural")
        check_choice("units", self.units, UNITS_TO_M)
        check_choice("up_axis", self.up_axis, ("x", "y", "z"))
        check_number("scale", self.scale, lo=0, lo_open=True)
        check_number("rotate_z_deg", self.rotate_z_deg, lo=-360, hi=360)
