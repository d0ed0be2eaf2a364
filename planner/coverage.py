"""Coverage estimate with occlusion. STUB: owned by the planner-core work."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CoverageParams:
    """Settings of the coverage estimate."""

    enabled: bool = True
