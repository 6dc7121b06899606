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
from .base import Planner, PlanningProblem, Termination, make_rng, planner
from .grid import GridMap, grid_map

__all__ = [
    "random_connected_grid",
    "random_grid_benchmark",
    "run_scenarios",
    "movingai_benchmark",
    "grid3d_benchmark",
    "replanning_benchmark",
    "walk_throughput",
    "DEFAULT_ALGORITHMS",
]

DEFAULT_ALGORITHMS = ("de-mmaco", "mmas", "iaco", "pso-rrt", "astar")


def random_connected_grid(
    shape: Sequence[int], density: float, rng: np.random.Generator, max_tries: int = 1000
) -> tuple[GridMap, float]:
    """Random grid (array shape) with start = first cell, goal = last cell free and connected.

    Returns the grid and the A* length between the corners.

    Parameters
    ----------
    shape : Sequence[int]
        Array shape ``(H, W)`` or ``(D, H, W)``.
    density : float
        Obstacle probability of each cell.
    rng : np.random.Generator
        Random generator.
    max_tries : int
        Maps drawn at most.

    Returns
    -------
    tuple[GridMap, float]
        The grid and the A* length between the corners.
    """
    for _ in range(max_tries):
        blocked = rng.random(tuple(shape)) < density
        blocked.flat[0] = blocked.flat[-1] = False
        grid = grid_map(blocked, name=f"random {'x'.join(map(str, shape[::-1]))} d={density:g}")
        res = astar_search(grid, 0, grid.n_cells - 1)
        if res.found:
            return grid, res.length
    raise MapError(f"no connected random map of density {density} in {max_tries} tries")


def _build(
    spec: str | Planner, overrides: Mapping[str, Any] | None, termination: Termination | None = None
) -> Planner:
    if isinstance(spec, Planner):
        return spec
    term = termination if termination is not None and spec != "astar" else None
    return planner(spec, dict((overrides or {}).get(spec, {})), termination=term)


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


def _summary(
    ratios: list,
    times: list,
    peaks: list,
    found: int,
    total: int,
    algo: Planner,
    walks: list | None = None,
    cpus: list | None = None,
) -> dict[str, Any]:
    finite = [r for r in ratios if math.isfinite(r)]
    walks = walks or []
    spent = sum(walks)
    return {
        "algorithm": algo.name,
        "heuristic": algo.heuristic,
        "local_search": str(getattr(algo.options, "local_search", "none")),
        "walks_min": min(walks) if walks else None,
        "walks_max": max(walks) if walks else None,
        "walks_mean": statistics.fmean(walks) if walks else None,
        "walks_per_s": 1000.0 * spent / sum(times) if spent and sum(times) > 0 else None,
        "problems": total,
        "solved": found,
        "success_rate": found / total if total else math.nan,
        "mean_length_ratio": statistics.fmean(finite) if finite else math.nan,
        "max_length_ratio": max(finite) if finite else math.nan,
        "growth_rate_percent": 100.0 * (statistics.fmean(finite) - 1.0) if finite else math.nan,
        "median_time_ms": statistics.median(times) if times else math.nan,
        "mean_time_ms": statistics.fmean(times) if times else math.nan,
        "median_cpu_ms": statistics.median(cpus) if cpus else math.nan,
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
    labels: Sequence[str] | None = None,
    termination: Termination | None = None,
) -> dict[str, Any]:
    """Success, length ratio to A*, time, memory and ant walks of planners on random connected grids.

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
    labels : sequence of str, optional
        Result keys, one per algorithm (default: the planner name, or name:heuristic).
    termination : Termination, optional
        Stopping rule of every planner built from a name (not A*), e.g. an equal walk
        budget ``Termination(max_evaluations=400)``.

    Returns
    -------
    dict
        ``size``, ``density``, ``maps``, ``seed`` and ``results``: key -> summary (success,
        mean/max ratio, median time, peak memory, walks min/max/mean, walks per second).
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
    for n, spec in enumerate(algorithms):
        algo = _build(spec, options, termination)
        warm_grid = instances[0][0]
        algo.solve(PlanningProblem(warm_grid, start, goal), seed=0)  # numba compile / cache load
        ratios, times, peaks, walks, cpus, found = [], [], [], [], [], 0
        for m, (grid, optimum) in enumerate(instances):
            res, peak = _measure(algo, PlanningProblem(grid, start, goal), seed + m, memory)
            times.append(res.time_ms)
            peaks.append(peak)
            walks.append(int(res.info.get("walks", 0)))
            cpus.append(res.cpu_ms)
            if res.found:
                found += 1
                ratios.append(res.length / optimum)
        if labels is not None:
            key = labels[n]
        else:
            key = algo.name if algo.name not in out["results"] else f"{algo.name}:{algo.heuristic}"
        out["results"][key] = _summary(ratios, times, peaks, found, len(instances), algo, walks, cpus)
    return out


def walk_throughput(
    size: int = 50,
    density: float = 0.25,
    maps: int = 5,
    walks: int = 2000,
    seed: int = 0,
    heuristic: str = "detour",
    epsilon: float = 0.5,
) -> dict[str, Any]:
    """Ant walks per second of the compiled walk alone (uniform pheromone, α = 1, β = 3, q0 = 0.5).

    Parameters
    ----------
    size, density, maps, seed
        Random connected ``size``×``size`` maps, corner to corner.
    walks : int
        Walks timed per map (in batches of 10 ants).
    heuristic : str
        Ant heuristic.
    epsilon : float
        Its ε (the planners' default 0.5).

    Returns
    -------
    dict
        ``walks_per_s`` (wall clock) and ``walks_per_cpu_s`` (process CPU time), medians
        over maps, ``per_map`` and the mean cells per walk.
    """
    from .antwalk import Colony

    rng = make_rng(seed)
    rates, cpu_rates, cells = [], [], []
    batches = max(1, int(walks) // 10)
    for _ in range(int(maps)):
        grid, _ = random_connected_grid((size, size), density, rng)
        colony = Colony(grid, 0, grid.n_cells - 1, heuristic, epsilon, 10, 1.0)
        colony.walk(10, 1.0, 3.0, 0.5, rng)  # compile / cache load
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(batches):
            colony.walk(10, 1.0, 3.0, 0.5, rng)
            cells.append(float(colony.lens[:10].mean()))
        rates.append(10 * batches / (time.perf_counter() - t0))
        cpu_rates.append(10 * batches / max(time.process_time() - c0, 1e-9))
    return {
        "size": size,
        "density": density,
        "heuristic": heuristic,
        "walks_per_s": statistics.median(rates),
        "walks_per_cpu_s": statistics.median(cpu_rates),
        "per_map": rates,
        "mean_path_cells": statistics.fmean(cells),
    }


def _check_scenario(grid: GridMap, p: Any, where: str) -> None:
    """MapError when a scenario line does not fit the map (size, start/goal free)."""
    w, h = grid.size
    if (p.width, p.height) != (w, h):
        raise MapError(f"{where}, line {p.line}: scenario map is {p.width}x{p.height} but the map is {w}x{h}")
    for name, cell in (("start", p.start), ("goal", p.goal)):
        if not grid.is_free(cell):
            raise MapError(
                f"{where}, line {p.line}: {name} ({cell[0]},{cell[1]}) is outside the map or inside an obstacle"
            )


def run_scenarios(
    grid: GridMap, problems: Sequence, algo: Planner, seed: int = 0, where: str = "scenario"
) -> dict[str, Any]:
    """Run Moving AI scenario problems (see :func:`~dmeda_ctrl.planners.mapio.read_scenario`).

    Length ratio = found length / stored optimal length.  Lines with optimal length 0 and
    start != goal are unreachable goals: solved when the planner reports not found.  Lines
    with start == goal are solved by the trivial path.  Neither enters the ratios.

    Parameters
    ----------
    grid : GridMap
        The map.
    problems : Sequence
        Scenario problems (:func:`~dmeda_ctrl.planners.mapio.read_scenario`).
    algo : Planner
        The planner.
    seed : int
        Seed of problem k is ``seed + k``.
    where : str
        Source name for error messages.

    Returns
    -------
    dict[str, Any]
        Per-scenario results and the summary (success, ratios, times).
    """
    if grid.ndim != 2:
        raise MapError("Moving AI scenarios need a 2-D map")
    ratios, times, cpus, walks, solved, unreachable, results = [], [], [], [], 0, 0, []
    for k, p in enumerate(problems):
        _check_scenario(grid, p, where)
        res = algo.solve(PlanningProblem(grid, p.start, p.goal), seed=seed + k)
        times.append(res.time_ms)
        cpus.append(res.cpu_ms)
        walks.append(int(res.info.get("walks", 0)))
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
        "median_cpu_ms": statistics.median(cpus) if cpus else math.nan,
        "walks_min": min(walks) if walks else None,
        "walks_max": max(walks) if walks else None,
        "results": results,
    }


def movingai_benchmark(
    map_path: str | os.PathLike[str],
    scen_path: str | os.PathLike[str] | None = None,
    limit: int | None = None,
    algorithm: str | Planner = "de-mmaco",
    seed: int = 0,
    options: Mapping[str, Any] | None = None,
    termination: Termination | None = None,
) -> dict[str, Any]:
    """Run a planner on a Moving AI map's scenario file (default ``MAP.scen`` beside the map).

    Parameters
    ----------
    map_path, scen_path : path
        The ``.map`` file and its scenarios (default ``MAP.scen``).
    limit : int, optional
        Only the first *limit* scenario lines.
    algorithm : str or Planner
        The planner.
    seed : int
        Seed of scenario k is ``seed + k``.
    options : mapping, optional
        Planner options (with a name).
    termination : Termination, optional
        Stopping rule (with a name; not for A*).

    Returns
    -------
    dict
        :func:`run_scenarios` summary plus ``wall_time_s``.
    """
    from .mapio import load_map, read_scenario

    grid = load_map(map_path)
    scen = scen_path if scen_path is not None else f"{os.fspath(map_path)}.scen"
    problems = read_scenario(scen)
    if limit is not None:
        problems = problems[: int(limit)]
    if isinstance(algorithm, Planner):
        algo = algorithm
    else:
        term = termination if algorithm != "astar" else None
        algo = planner(algorithm, dict(options or {}), termination=term)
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
    labels: Sequence[str] | None = None,
    termination: Termination | None = None,
) -> dict[str, Any]:
    """:func:`random_grid_benchmark` on ``depth × height × width`` 3D grids (26-connected).

    Parameters
    ----------
    width, height, depth : int
        Grid size.
    density, maps, algorithms, seed, options, memory, labels, termination
        As in :func:`random_grid_benchmark`.

    Returns
    -------
    dict
        The keys of :func:`random_grid_benchmark`, on 3-D maps.
    """
    return random_grid_benchmark(
        (depth, height, width), density, maps, algorithms, seed, options, memory, labels, termination
    )


def replanning_benchmark(
    size: int = 20,
    density: float = 0.2,
    runs: int = 20,
    n_obstacles: int = 5,
    algorithms: Sequence[str] = ("de-mmaco", "astar"),
    seed: int = 0,
    termination: Termination | None = None,
) -> dict[str, Any]:
    """Success rate, re-plans and travelled-length ratio of dynamic replanning on random maps.

    Parameters
    ----------
    size, density, runs, n_obstacles, seed
        Random connected maps and the number of wandering obstacles.
    algorithms : sequence of str
        Planner names.
    termination : Termination, optional
        Stopping rule of each re-plan (not for A*), e.g. an equal walk budget.

    Returns
    -------
    dict
        Per algorithm: success rate, mean re-plans, travelled ratio, median planning time.
    """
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
                grid,
                (0, 0),
                (size - 1, size - 1),
                algorithm=name,
                n_obstacles=n_obstacles,
                seed=seed + k,
                termination=termination if name != "astar" else None,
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
