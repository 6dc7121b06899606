"""Planner benchmarks returning plain dicts (wired into ``dmeda bench`` elsewhere).

* :func:`random_grid_benchmark` — random N×N maps with a given obstacle density, start and
  goal in opposite corners and connected (maps are redrawn until A* finds a path);
  per algorithm: success rate, mean / max length ratio to A*, median planning time (ms)
  and peak planning memory (MB, tracemalloc, measured in a separate traced run so the
  timings are not slowed by tracing).
* :func:`movingai_benchmark` / :func:`run_scenarios` — Moving AI scenario files.
* :func:`grid3d_benchmark` — random 3D grids, corner to corner.
* :func:`replanning_benchmark` — success rate of :func:`~dmeda_ctrl.planners.replanning.replan_dynamic`.

Timings are wall-clock on whatever machine runs them; compile time of the numba kernels
is excluded by a warm-up solve before measuring.
"""

from __future__ import annotations

import math
import os
import statistics
import time
import tracemalloc
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dmeda_ctrl.errors import MapError

from .astar import astar_search
from .base import Planner, PlanningProblem, make_rng, planner
from .grid import GridMap, grid_map

__all__ = [
    "random_connected_grid",
    "random_grid_benchmark",
    "run_scenarios",
    "movingai_benchmark",
    "grid3d_benchmark",
    "replanning_benchmark",
    "DEFAULT_ALGORITHMS",
]

DEFAULT_ALGORITHMS = ("de-mmaco", "mmas", "iaco", "pso-rrt", "astar")


def random_connected_grid(
    shape: Sequence[int], density: float, rng: np.random.Generator, max_tries: int = 1000
) -> tuple[GridMap, float]:
    """Random grid (array shape) with start = first cell, goal = last cell free and connected.

    Returns the grid and the A* length between the corners.
    """
    for _ in range(max_tries):
        blocked = rng.random(tuple(shape)) < density
        blocked.flat[0] = blocked.flat[-1] = False
        grid = grid_map(blocked, name=f"random {'x'.join(map(str, shape[::-1]))} d={density:g}")
        res = astar_search(grid, 0, grid.n_cells - 1)
        if res.found:
            return grid, res.length
    raise MapError(f"no connected random map of density {density} in {max_tries} tries")


def _build(spec: str | Planner, overrides: Mapping[str, Any] | None) -> Planner:
    if isinstance(spec, Planner):
        return spec
    return planner(spec, dict((overrides or {}).get(spec, {})))


def _measure(algo: Planner, problem: PlanningProblem, seed: int, memory: bool):
    result = algo.solve(problem, seed=seed)
    peak = math.nan
    if memory:
        tracemalloc.start()
        try:
            algo.solve(problem, seed=seed)
            peak = tracemalloc.get_traced_memory()[1] / 2**20
        finally:
            tracemalloc.stop()
    return result, peak


def _summary(ratios: list, times: list, peaks: list, found: int, total: int, algo: Planner) -> dict[str, Any]:
    finite = [r for r in ratios if math.isfinite(r)]
    return {
        "algorithm": algo.name,
        "heuristic": algo.heuristic,
        "problems": total,
        "solved": found,
        "success_rate": found / total if total else math.nan,
        "mean_length_ratio": statistics.fmean(finite) if finite else math.nan,
        "max_length_ratio": max(finite) if finite else math.nan,
        "growth_rate_percent": 100.0 * (statistics.fmean(finite) - 1.0) if finite else math.nan,
        "median_time_ms": statistics.median(times) if times else math.nan,
        "mean_time_ms": statistics.fmean(times) if times else math.nan,
        "peak_memory_mb": max(peaks) if peaks and not all(math.isnan(p) for p in peaks) else math.nan,
    }


def random_grid_benchmark(
    size: int | Sequence[int] = 50,
    density: float = 0.25,
    maps: int = 50,
    algorithms: Sequence[str | Planner] = DEFAULT_ALGORITHMS,
    seed: int = 0,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    memory: bool = True,
) -> dict[str, Any]:
    """Success, length ratio to A*, time and memory of planners on random connected grids.

    Parameters
    ----------
    size : int or sequence
        Side N of an N×N map, or an array shape ``(H, W)`` / ``(D, H, W)``.
    density : float
        Obstacle probability of each cell.
    maps : int
        Number of maps (the same maps for every algorithm).
    algorithms : sequence
        Planner names or planner instances.
    seed : int
        Seed of the maps; planner run k on map m uses seed ``seed + m``.
    options : mapping, optional
        Per-algorithm option overrides, e.g. ``{"mmas": {"heuristic": "local"}}``.
    memory : bool
        Also measure the tracemalloc peak (one extra traced run per map).
    """
    shape = (int(size), int(size)) if isinstance(size, (int, np.integer)) else tuple(int(s) for s in size)
    rng = make_rng(seed)
    instances = [random_connected_grid(shape, density, rng) for _ in range(int(maps))]
    goal = tuple(n - 1 for n in shape[::-1])
    start = tuple(0 for _ in shape)
    out: dict[str, Any] = {
        "size": list(shape[::-1]),
        "density": density,
        "maps": int(maps),
        "seed": seed,
        "results": {},
    }
    for spec in algorithms:
        algo = _build(spec, options)
        warm_grid = instances[0][0]
        algo.solve(PlanningProblem(warm_grid, start, goal), seed=0)  # numba compile / cache load
        ratios, times, peaks, found = [], [], [], 0
        for m, (grid, optimum) in enumerate(instances):
            res, peak = _measure(algo, PlanningProblem(grid, start, goal), seed + m, memory)
            times.append(res.time_ms)
            peaks.append(peak)
            if res.found:
                found += 1
                ratios.append(res.length / optimum)
        key = algo.name if algo.name not in out["results"] else f"{algo.name}:{algo.heuristic}"
        out["results"][key] = _summary(ratios, times, peaks, found, len(instances), algo)
    return out


def run_scenarios(
    grid: GridMap, problems: Sequence, algo: Planner, seed: int = 0, where: str = "scenario"
) -> dict[str, Any]:
    """Run Moving AI scenario problems (see :func:`~dmeda_ctrl.planners.mapio.read_scenario`).

    Length ratio = found length / stored optimal length.  Lines with optimal length 0 and
    start != goal are unreachable goals: solved when the planner reports not found.  Lines
    with start == goal are solved by the trivial path.  Neither enters the ratios.
    """
    if grid.ndim != 2:
        raise MapError("Moving AI scenarios need a 2-D map")
    w, h = grid.size
    ratios, times, solved, unreachable, results = [], [], 0, 0, []
    for k, p in enumerate(problems):
        if (p.width, p.height) != (w, h):
            raise MapError(
                f"{where}, line {p.line}: scenario map is {p.width}x{p.height} but the map is {w}x{h}"
            )
        for name, cell in (("start", p.start), ("goal", p.goal)):
            if not grid.is_free(cell):
                raise MapError(
                    f"{where}, line {p.line}: {name} ({cell[0]},{cell[1]}) is outside the map "
                    "or inside an obstacle"
                )
        res = algo.solve(PlanningProblem(grid, p.start, p.goal), seed=seed + k)
        times.append(res.time_ms)
        if p.unreachable:
            unreachable += 1
            ok = not res.found
        elif p.start == p.goal:
            ok = res.found and res.length == 0.0
        else:
            ok = res.found and res.length >= p.optimal_length - (1e-4 + 1e-5 * p.optimal_length)
            if res.found:
                ratios.append(res.length / p.optimal_length)
        solved += int(ok)
        results.append(
            {
                "line": p.line,
                "found": res.found,
                "length": res.length if res.found else None,
                "optimal": p.optimal_length,
                "time_ms": res.time_ms,
            }
        )
    n = len(problems)
    return {
        "map": grid.name,
        "algorithm": algo.name,
        "heuristic": algo.heuristic,
        "problems": n,
        "solved": solved,
        "success_rate": solved / n if n else math.nan,
        "unreachable": unreachable,
        "mean_length_ratio": statistics.fmean(ratios) if ratios else math.nan,
        "max_length_ratio": max(ratios) if ratios else math.nan,
        "median_time_ms": statistics.median(times) if times else math.nan,
        "mean_time_ms": statistics.fmean(times) if times else math.nan,
        "results": results,
    }


def movingai_benchmark(
    map_path: str | os.PathLike[str],
    scen_path: str | os.PathLike[str] | None = None,
    limit: int | None = None,
    algorithm: str | Planner = "de-mmaco",
    seed: int = 0,
    options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Run a planner on a Moving AI map's scenario file (default ``MAP.scen`` beside the map)."""
    from .mapio import load_map, read_scenario

    grid = load_map(map_path)
    scen = scen_path if scen_path is not None else f"{os.fspath(map_path)}.scen"
    problems = read_scenario(scen)
    if limit is not None:
        problems = problems[: int(limit)]
    algo = algorithm if isinstance(algorithm, Planner) else planner(algorithm, dict(options or {}))
    if problems:
        first = problems[0]
        algo.solve(PlanningProblem(grid, first.start, first.start), seed=0)
    t0 = time.perf_counter()
    out = run_scenarios(grid, problems, algo, seed=seed, where=os.fspath(scen))
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def grid3d_benchmark(
    width: int = 40,
    height: int = 40,
    depth: int = 10,
    density: float = 0.2,
    maps: int = 10,
    algorithms: Sequence[str | Planner] = ("de-mmaco", "astar"),
    seed: int = 0,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    memory: bool = False,
) -> dict[str, Any]:
    """:func:`random_grid_benchmark` on ``depth × height × width`` 3D grids (26-connected)."""
    return random_grid_benchmark((depth, height, width), density, maps, algorithms, seed, options, memory)


def replanning_benchmark(
    size: int = 20,
    density: float = 0.2,
    runs: int = 20,
    n_obstacles: int = 5,
    algorithms: Sequence[str] = ("de-mmaco", "astar"),
    seed: int = 0,
) -> dict[str, Any]:
    """Success rate, re-plans and travelled-length ratio of dynamic replanning on random maps."""
    from .replanning import replan_dynamic

    rng = make_rng(seed)
    instances = [random_connected_grid((size, size), density, rng) for _ in range(int(runs))]
    out: dict[str, Any] = {
        "size": size,
        "density": density,
        "runs": runs,
        "n_obstacles": n_obstacles,
        "results": {},
    }
    for name in algorithms:
        ok, replans, ratios, times = 0, [], [], []
        for k, (grid, optimum) in enumerate(instances):
            res = replan_dynamic(
                grid, (0, 0), (size - 1, size - 1), algorithm=name, n_obstacles=n_obstacles, seed=seed + k
            )
            ok += int(res.success)
            replans.append(res.replans)
            times.append(res.planning_time_ms)
            if res.success:
                ratios.append(res.length / optimum)
        out["results"][name] = {
            "success_rate": ok / len(instances),
            "mean_replans": statistics.fmean(replans),
            "mean_travel_ratio": statistics.fmean(ratios) if ratios else math.nan,
            "median_planning_time_ms": statistics.median(times),
        }
    return out
