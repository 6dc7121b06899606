"""Planning experiments (Fig. 8, Table 2 planning rows, the planner performance suite) as tasks.

Column mapping (Table 2 planning rows).  The paper lists its planning rows under the
*controller* columns (DME-DA, PSO-GA-PID, ACO-NN, GA-SMC) without saying which planner each
used.  We do not guess the pairing: DME-DA's planner is DE-MMACO (the paper's method), and
we report every planner of the toolbox explicitly — DE-MMACO, plain MMAS, IACO, PSO-RRT and
A* (the optimum, the outside anchor) — with the paper's four values shown beside the
DE-MMACO row and the Wilcoxon test of each planner against DE-MMACO.

Repeats: repeat r draws its own random maps (25 % obstacle density, start/goal in opposite
corners, connected — :func:`dmeda_ctrl.planners.benchmark.random_connected_grid`) from the
repeat's seed; every planner runs on the same maps (paired).  Per repeat: success rate,
path-length growth ``100·(mean L/L_A* − 1)``, median single planning time (ms) and the
tracemalloc peak of one planning run (MB) on the 50×50 maps.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "PLANNERS",
    "grid_repeat",
    "replanning_repeat",
    "fig8_run",
    "movingai_run",
    "grid3d_run",
    "random_grid_run",
    "MOVINGAI_MAPS",
]

#: Planners of the planning experiments (A* = optimum / anchor).
PLANNERS = ("de-mmaco", "mmas", "iaco", "pso-rrt", "astar")
#: Moving AI maps of the performance suite (dao set).
MOVINGAI_MAPS = ("arena", "den009d", "lak105d")
_MOVINGAI_DIR = "/work/shared/benchmarks/movingai/single-agent/dao"


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def grid_repeat(
    size: int, maps: int, seed: int, density: float = 0.25, memory: bool = True
) -> dict[str, Any]:
    """One Table 2 repeat on random *size*×*size* grids: per-planner summary."""
    from dmeda_ctrl.planners.benchmark import random_grid_benchmark

    res = random_grid_benchmark(size, density, maps=maps, algorithms=PLANNERS, seed=int(seed), memory=memory)
    return {
        "size": size,
        "maps": maps,
        "seed": int(seed),
        "results": {k: _clean(v) for k, v in res["results"].items()},
    }


def replanning_repeat(
    runs: int, seed: int, size: int = 20, density: float = 0.2, n_obstacles: int = 5
) -> dict[str, Any]:
    """One Table 2 repeat of dynamic-obstacle replanning: per-planner success rate."""
    from dmeda_ctrl.planners.benchmark import replanning_benchmark

    res = replanning_benchmark(
        size, density, runs=runs, n_obstacles=n_obstacles, algorithms=PLANNERS, seed=int(seed)
    )
    return {
        "size": size,
        "runs": runs,
        "seed": int(seed),
        "n_obstacles": n_obstacles,
        "results": {k: _clean(v) for k, v in res["results"].items()},
    }


def fig8_run(map_seed: int, seed: int, size: int = 30, density: float = 0.25) -> dict[str, Any]:
    """Fig. 8: every planner on one random map (fixed by *map_seed*), planner seed *seed*."""
    from dmeda_ctrl.planners.base import PlanningProblem, planner
    from dmeda_ctrl.planners.benchmark import random_connected_grid

    grid, optimum = random_connected_grid((size, size), density, np.random.default_rng(int(map_seed)))
    problem = PlanningProblem(grid, (0, 0), (size - 1, size - 1))
    out: dict[str, Any] = {
        "map_seed": int(map_seed),
        "seed": int(seed),
        "size": size,
        "density": density,
        "astar_length": float(optimum),
        "results": {},
    }
    for name in PLANNERS:
        r = planner(name).solve(problem, seed=int(seed))
        out["results"][name] = {
            "found": bool(r.found),
            "length": float(r.length) if r.found else None,
            "smoothed_length": float(r.smoothed_length) if r.found else None,
            "ratio_to_astar": float(r.length / optimum) if r.found else None,
            "time_ms": float(r.time_ms),
            "heuristic": r.heuristic,
            "path": [list(map(int, c)) for c in r.path],
        }
    return out


def random_grid_run(size: int, maps: int, seed: int) -> dict[str, Any]:
    """Performance suite: random grid benchmark (all planners, memory traced)."""
    return grid_repeat(size, maps, seed)


def movingai_run(name: str, limit: int, seed: int) -> dict[str, Any]:
    """Performance suite: DE-MMACO and A* on a Moving AI map's scenarios (first *limit*)."""
    import os

    from dmeda_ctrl.planners.benchmark import movingai_benchmark

    path = os.path.join(_MOVINGAI_DIR, f"{name}.map")
    if not os.path.isfile(path):
        return {"map": name, "skipped": f"{path} not found"}
    out = {"map": name, "limit": limit, "results": {}}
    for algo in ("de-mmaco", "astar"):
        r = movingai_benchmark(path, limit=limit, algorithm=algo, seed=int(seed))
        r.pop("results", None)
        out["results"][algo] = _clean(r)
    return out


def grid3d_run(maps: int, seed: int) -> dict[str, Any]:
    """Performance suite: DE-MMACO vs A* on random 40×40×10 3D grids."""
    from dmeda_ctrl.planners.benchmark import grid3d_benchmark

    res = grid3d_benchmark(40, 40, 10, maps=maps, seed=int(seed))
    return {"size": [40, 40, 10], "maps": maps, "results": {k: _clean(v) for k, v in res["results"].items()}}
