"""Scale benchmark: viewpoints + coverage on a ~1,000,000-face mesh vs a ~10,000-face one.

The issue's target: a 10^6-face mesh plans (viewpoints and coverage) in at most 30 s on
the 2-core machine without running out of memory. Both meshes are the procedural twin
tower (119 x 243 x 670 m) with its faces subdivided to a grid (``box_union(...,
subdivide_m=...)``) and the vertices jittered by a few centimetres, measured in the same
run so that the ratio is meaningful on a shared, noisy machine.

    python bench/mesh_scale.py [--faces 1000000] [--base-faces 10000] [--samples 30000]

Prints the time of each stage (clean, ray index, viewpoints, coverage) for both meshes,
the ratio, and the peak memory (ru_maxrss) of the process.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time
from pathlib import Path

# bench/planner.py (another benchmark) would shadow the planner package: drop this folder
# from the import path.
_here = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _here]

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from planner.coverage import CoverageParams, estimate_coverage
from planner.formation import Camera, FormationSpec, make_formation
from planner.mesh import clean_mesh
from planner.procedural import twin_tower
from planner.raycast import ray_index
from planner.viewpoints import ViewpointParams, generate_viewpoints


def build(target_faces: int, jitter_m: float, rng: np.random.Generator) -> trimesh.Trimesh:
    """Twin tower subdivided to about ``target_faces`` faces."""
    area = twin_tower().area
    # a grid of cells of side s has about 2 * area / s^2 triangles
    s = math.sqrt(2.0 * area / target_faces)
    m = twin_tower(subdivide_m=s)
    v = m.vertices + rng.normal(0.0, jitter_m, m.vertices.shape)
    return trimesh.Trimesh(v, m.faces, process=False)


def run(mesh: trimesh.Trimesh, samples: int) -> dict[str, float]:
    form = make_formation(Camera(), FormationSpec())
    times: dict[str, float] = {}
    t = time.perf_counter()
    m = clean_mesh(mesh)
    times["clean"] = time.perf_counter() - t
    t = time.perf_counter()
    index, tol = ray_index(m, CoverageParams().proxy_max_faces)
    times["ray_index"] = time.perf_counter() - t
    t = time.perf_counter()
    vps = generate_viewpoints(m, form, ViewpointParams(), rng=np.random.default_rng(0), index=index)
    times["viewpoints"] = time.perf_counter() - t
    t = time.perf_counter()
    cov = estimate_coverage(m, vps.positions_m, vps.look, form, CoverageParams(samples=samples),
                            rng=np.random.default_rng(1), index=index, tolerance_m=tol)
    times["coverage"] = time.perf_counter() - t
    times["plan (index + viewpoints + coverage)"] = times["ray_index"] + times["viewpoints"] + times["coverage"]
    times["_viewpoints"] = len(vps)
    times["_coverage"] = cov["overall"]
    times["_faces"] = len(m.faces)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, default=1_000_000)
    ap.add_argument("--base-faces", type=int, default=10_000)
    ap.add_argument("--samples", type=int, default=30_000)
    ap.add_argument("--jitter-m", type=float, default=0.03)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rows = {}
    for label, n in (("base", args.base_faces), ("big", args.faces)):
        t = time.perf_counter()
        mesh = build(n, args.jitter_m, rng)
        build_s = time.perf_counter() - t
        rows[label] = run(mesh, args.samples)
        print(f"{label}: {len(mesh.faces):,} faces built in {build_s:.1f} s")
    print(f"\n{'stage':<40}{'base s':>10}{'big s':>10}{'ratio':>8}")
    for k in rows["big"]:
        if k.startswith("_"):
            continue
        b, g = rows["base"][k], rows["big"][k]
        print(f"{k:<40}{b:>10.2f}{g:>10.2f}{g / max(b, 1e-9):>8.1f}")
    for k in ("_faces", "_viewpoints", "_coverage"):
        print(f"{k[1:]:<40}{rows['base'][k]:>10.3g}{rows['big'][k]:>10.3g}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    total = rows["big"]["plan (index + viewpoints + coverage)"]
    print(f"\npeak memory: {peak:.0f} MiB; 1e6-face plan {total:.1f} s "
          f"({'within' if total <= 30 else 'over'} the 30 s target; clean {rows['big']['clean']:.1f} s extra)")


if __name__ == "__main__":
    main()
