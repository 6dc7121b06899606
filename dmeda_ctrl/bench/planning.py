"""Planning experiments (Fig. 8, Table 2 planning rows, the planner performance suite) as tasks.

Fair comparisons: equal information, equal budget
-------------------------------------------------
Every comparison runs *configurations* (:func:`configurations`) that share one heuristic
family and one local search, at the same walk budget ``Termination(max_evaluations=W)``
(ant walks; PSO-RRT: RRT path constructions), without any other stopping rule, so every
run spends exactly ``W`` walks (the tables carry the walk counts, so a reader can check it):

* ``own``    — DE-MMACO, MMAS, IACO with the ``detour`` heuristic (the goal's position
  only) + the bounded-window local search; PSO-RRT (no heuristic) with the same local
  search.  These are the defaults of the toolbox.
* ``paper``  — DE-MMACO, MMAS, IACO with the paper's ``local`` heuristic η = 1/d_ij and no
  local search, labelled as such.
* ``oracle`` — DE-MMACO with ``cost-to-go``, labelled "guided by an exact whole-map
  search"; shown for reference only, never compared as if it had the same information.

A* (the optimum) is the anchor of every ratio.

Column mapping (Table 2 planning rows).  The paper lists its planning rows under the
*controller* columns (DME-DA, PSO-GA-PID, ACO-NN, GA-SMC) without saying which planner
each used; DME-DA's planner is DE-MMACO, and every configuration is reported explicitly.

Repeats: repeat r draws its own random maps (25 % obstacle density, start/goal in opposite
corners, connected — :func:`dmeda_ctrl.planners.benchmark.random_connected_grid`) from the
repeat's seed; every configuration runs on the same maps with the same seeds (paired).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dmeda_ctrl import datasets
from dmeda_ctrl.planners.base import ORACLE_LABEL, heuristic_label
from dmeda_ctrl.terminations import Termination

__all__ = [
    "PLANNERS",
    "WALKS",
    "QUICK_WALKS",
    "MOVINGAI_MAPS",
    "ORACLE_LABEL",
    "configurations",
    "config_label",
    "checkpoints",
    "compare_run",
    "grid_repeat",
    "replanning_repeat",
    "fig8_run",
    "movingai_run",
    "grid3d_run",
    "random_grid_run",
    "throughput_run",
]

#: Planner algorithms of the planning experiments (A* = optimum / anchor).
PLANNERS = ("de-mmaco", "mmas", "iaco", "pso-rrt", "astar")
#: Equal walk budget of the comparisons (full / quick runs).
WALKS = 400
QUICK_WALKS = 40
#: Moving AI maps of the performance suite (dao set).
MOVINGAI_MAPS = ("arena", "den009d", "lak105d")

_OWN = {"heuristic": "detour", "local_search": "window"}
_PAPER = {"heuristic": "local", "local_search": "none"}
_ORACLE = {"heuristic": "cost-to-go", "local_search": "window"}


def config_label(algorithm: str, options: dict[str, Any]) -> str:
    """Table label of a configuration, e.g. ``"mmas [detour + window LS]"``.

    Parameters
    ----------
    algorithm : str
        Planner name.
    options : dict
        Its options (``heuristic``, ``local_search``).

    Returns
    -------
    str
        The label; the oracle's carries :data:`ORACLE_LABEL`, the paper's heuristic "paper".
    """
    if algorithm == "astar":
        return "astar (optimum)"
    heur = options.get("heuristic", "none")
    text = heuristic_label(heur, options.get("local_search", "none"))
    if heur == "none":
        text = text.replace("none + ", "")
    if heur == "local":
        text += ", paper's η = 1/d"
    return f"{algorithm} [{text}]"


def configurations(families: tuple[str, ...] = ("own", "paper")) -> list[dict[str, Any]]:
    """The compared configurations: ``{"label", "algorithm", "options", "family"}``.

    Parameters
    ----------
    families : tuple of str
        Any of ``own``, ``paper``, ``oracle`` (see the module docstring), then A*.

    Returns
    -------
    list of dict
        In table order; A* last.
    """
    out: list[dict[str, Any]] = []
    for fam in families:
        if fam == "own":
            items = [(a, dict(_OWN)) for a in ("de-mmaco", "mmas", "iaco")]
            items.append(("pso-rrt", {"local_search": "window"}))
        elif fam == "paper":
            items = [(a, dict(_PAPER)) for a in ("de-mmaco", "mmas", "iaco")]
        elif fam == "oracle":
            items = [("de-mmaco", dict(_ORACLE))]
        else:
            raise ValueError(f"unknown configuration family {fam!r}")
        for algo, opts in items:
            out.append({"label": config_label(algo, opts), "algorithm": algo, "options": opts, "family": fam})
    out.append({"label": config_label("astar", {}), "algorithm": "astar", "options": {}, "family": "anchor"})
    return out


def checkpoints(walks: int) -> list[int]:
    """Walk counts at which the convergence curves are sampled (1-2-5 steps up to *walks*).

    Parameters
    ----------
    walks : int
        The budget.

    Returns
    -------
    list of int
        Increasing checkpoints ending at *walks*.
    """
    out = [c for c in (6, 10, 20, 50, 100, 150, 200, 300, 400, 500, 800, 1000, 2000) if c < walks]
    return out + [int(walks)]


def _curve(history: list, history_walks: list, marks: list[int], optimum: float) -> list[float | None]:
    """Best length / optimum after each checkpoint's walks (None before the first path)."""
    out: list[float | None] = []
    for c in marks:
        got = [h for h, w in zip(history, history_walks) if w <= c and h is not None and math.isfinite(h)]
        out.append(min(got) / optimum if got else None)
    return out


def compare_run(
    size: int,
    map_seed: int,
    seed: int,
    walks: int,
    families: tuple[str, ...] = ("own", "paper"),
    density: float = 0.25,
    keep_paths: bool = False,
) -> dict[str, Any]:
    """Every configuration on one random map at an equal walk budget, with convergence curves.

    Parameters
    ----------
    size : int
        Map side (corner to corner).
    map_seed, seed : int
        Seed of the map and of the planners.
    walks : int
        Walk budget of every configuration.
    families : tuple of str
        Configuration families (:func:`configurations`).
    density : float
        Obstacle density.
    keep_paths : bool
        Store the cell paths (for the figure).

    Returns
    -------
    dict
        ``results``: label -> found, length, ratio, time_ms, walks, curve (ratio at
        :func:`checkpoints`); plus the map's A* length.
    """
    from dmeda_ctrl.planners.base import PlanningProblem, planner
    from dmeda_ctrl.planners.benchmark import random_connected_grid

    grid, optimum = random_connected_grid((size, size), density, np.random.default_rng(int(map_seed)))
    problem = PlanningProblem(grid, (0, 0), (size - 1, size - 1))
    marks = checkpoints(walks)
    out: dict[str, Any] = {
        "map_seed": int(map_seed),
        "seed": int(seed),
        "size": size,
        "density": density,
        "walks": int(walks),
        "checkpoints": marks,
        "astar_length": float(optimum),
        "results": {},
    }
    for cfg in configurations(families):
        term = None if cfg["algorithm"] == "astar" else Termination(max_evaluations=int(walks))
        algo = planner(cfg["algorithm"], cfg["options"], termination=term)
        r = algo.solve(problem, seed=int(seed))
        row = {
            "algorithm": cfg["algorithm"],
            "family": cfg["family"],
            "heuristic": r.heuristic,
            "found": bool(r.found),
            "length": float(r.length) if r.found else None,
            "ratio_to_astar": float(r.length / optimum) if r.found else None,
            "time_ms": float(r.time_ms),
            "walks": int(r.info.get("walks", 0)),
            "local_search_calls": int(r.info.get("local_search_calls", 0)),
            "curve": _curve(r.info.get("trace_best", []), r.info.get("trace_walks", []), marks, optimum)
            if cfg["algorithm"] != "astar"
            else None,
        }
        if keep_paths:
            row["path"] = [list(map(int, c)) for c in r.path]
        out["results"][cfg["label"]] = row
    return out


def fig8_run(
    map_seed: int, seed: int, size: int = 50, density: float = 0.25, walks: int = WALKS
) -> dict[str, Any]:
    """Fig. 8: :func:`compare_run` with the ``own``, ``paper`` and ``oracle`` families, paths kept.

    Parameters
    ----------
    map_seed, seed : int
        Seeds of the map and of the planners.
    size : int
        Map side.
    density : float
        Obstacle density.
    walks : int
        Equal walk budget.

    Returns
    -------
    dict
        As :func:`compare_run`.
    """
    return compare_run(size, map_seed, seed, walks, ("own", "paper", "oracle"), density, keep_paths=True)


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in d.items()}


def _grid(
    shape: int | tuple[int, ...], maps: int, seed: int, walks: int, families: tuple[str, ...], memory: bool
) -> dict[str, Any]:
    from dmeda_ctrl.planners.base import planner
    from dmeda_ctrl.planners.benchmark import random_grid_benchmark

    cfgs = configurations(families)
    term = Termination(max_evaluations=int(walks))
    algos = [
        planner(c["algorithm"], c["options"], termination=None if c["algorithm"] == "astar" else term)
        for c in cfgs
    ]
    density = 0.25 if isinstance(shape, int) or len(shape) == 2 else 0.2
    res = random_grid_benchmark(
        shape,
        density,
        maps=maps,
        algorithms=algos,
        seed=int(seed),
        memory=memory,
        labels=[c["label"] for c in cfgs],
    )
    return {k: _clean(v) for k, v in res["results"].items()}


def grid_repeat(
    size: int,
    maps: int,
    seed: int,
    walks: int = WALKS,
    memory: bool = True,
    families: tuple[str, ...] = ("own", "paper"),
) -> dict[str, Any]:
    """One Table 2 repeat on random *size*×*size* grids (25 %): per-configuration summary.

    Parameters
    ----------
    size, maps, seed : int
        Map side, number of maps, seed of the maps (planner seed ``seed + m`` on map m).
    walks : int
        Equal walk budget.
    memory : bool
        Also trace the memory peak.
    families : tuple of str
        Configuration families.

    Returns
    -------
    dict
        ``size``, ``maps``, ``seed``, ``walks`` and ``results`` (label -> summary).
    """
    results = _grid(int(size), maps, seed, walks, families, memory)
    return {"size": size, "maps": maps, "seed": int(seed), "walks": int(walks), "results": results}


def replanning_repeat(
    runs: int, seed: int, size: int = 20, density: float = 0.2, n_obstacles: int = 5, walks: int = WALKS
) -> dict[str, Any]:
    """One Table 2 repeat of dynamic-obstacle replanning: success rate per planner (defaults, equal walks).

    Parameters
    ----------
    runs, seed : int
        Number of runs and their seed.
    size, density, n_obstacles
        Map and moving obstacles.
    walks : int
        Walk budget of every (re-)plan.

    Returns
    -------
    dict
        ``results``: planner -> success rate, re-plans, travelled ratio, planning time.
    """
    from dmeda_ctrl.planners.benchmark import replanning_benchmark

    res = replanning_benchmark(
        size,
        density,
        runs=runs,
        n_obstacles=n_obstacles,
        algorithms=PLANNERS,
        seed=int(seed),
        termination=Termination(max_evaluations=int(walks)),
    )
    return {
        "size": size,
        "runs": runs,
        "seed": int(seed),
        "n_obstacles": n_obstacles,
        "walks": int(walks),
        "results": {k: _clean(v) for k, v in res["results"].items()},
    }


def random_grid_run(size: int, maps: int, seed: int, walks: int = WALKS) -> dict[str, Any]:
    """Performance suite: random grid benchmark (own, paper and oracle families, memory traced).

    Parameters
    ----------
    size, maps, seed : int
        Map side, number of maps, seed.
    walks : int
        Equal walk budget.

    Returns
    -------
    dict
        As :func:`grid_repeat`.
    """
    return grid_repeat(size, maps, seed, walks, True, ("own", "paper", "oracle"))


def movingai_run(name: str, limit: int | None, seed: int, walks: int = WALKS) -> dict[str, Any]:
    """Performance suite: default DE-MMACO, MMAS (same information, equal walks) and A* on a Moving AI map.

    Parameters
    ----------
    name : str
        Map name of :data:`MOVINGAI_MAPS`.
    limit : int or None
        First *limit* scenario lines (None: all).
    seed : int
        Seed.
    walks : int
        Walk budget of the ant planners.

    Returns
    -------
    dict
        ``results`` per label, or ``skipped`` with the reason when the data is missing.
    """
    from dmeda_ctrl.planners.benchmark import movingai_benchmark

    path, why = datasets.movingai_map(name)
    if path is None:
        return {"map": name, "skipped": why}
    out: dict[str, Any] = {"map": name, "limit": limit, "walks": int(walks), "results": {}}
    term = Termination(max_evaluations=int(walks))
    for cfg in configurations(("own",)):
        if cfg["algorithm"] not in ("de-mmaco", "mmas", "astar"):
            continue
        r = movingai_benchmark(
            path,
            limit=limit,
            algorithm=cfg["algorithm"],
            seed=int(seed),
            options=cfg["options"],
            termination=term,
        )
        r.pop("results", None)
        out["results"][cfg["label"]] = _clean(r)
    return out


def grid3d_run(maps: int, seed: int, walks: int = WALKS) -> dict[str, Any]:
    """Performance suite: default DE-MMACO, MMAS (equal walks) and A* on random 40×40×10 grids (20 %).

    Parameters
    ----------
    maps, seed : int
        Number of maps and seed.
    walks : int
        Walk budget.

    Returns
    -------
    dict
        ``size`` and ``results`` (label -> summary).
    """
    cfgs = [c for c in configurations(("own",)) if c["algorithm"] in ("de-mmaco", "mmas", "astar")]
    from dmeda_ctrl.planners.base import planner
    from dmeda_ctrl.planners.benchmark import grid3d_benchmark

    term = Termination(max_evaluations=int(walks))
    algos = [
        planner(c["algorithm"], c["options"], termination=None if c["algorithm"] == "astar" else term)
        for c in cfgs
    ]
    res = grid3d_benchmark(
        40, 40, 10, maps=maps, algorithms=algos, seed=int(seed), labels=[c["label"] for c in cfgs]
    )
    return {
        "size": [40, 40, 10],
        "maps": maps,
        "walks": int(walks),
        "results": {k: _clean(v) for k, v in res["results"].items()},
    }


def throughput_run(maps: int, seed: int) -> dict[str, Any]:
    """Ant walks per second of the compiled walk on 50×50 maps (25 %), detour heuristic.

    Parameters
    ----------
    maps, seed : int
        Number of maps and seed.

    Returns
    -------
    dict
        :func:`~dmeda_ctrl.planners.benchmark.walk_throughput`.
    """
    from dmeda_ctrl.planners.benchmark import walk_throughput

    return walk_throughput(50, 0.25, maps=maps, seed=int(seed))
