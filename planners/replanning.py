"""Dynamic replanning among moving obstacles (Table 2 "replanning success", :ref:`model-planners`).

Simulation, one time step at a time (all randomness from one seeded Generator):

1. every moving obstacle (a single cell) moves to a uniformly chosen free neighbour cell
   (static map, no other obstacle, not the robot's cell, not the goal) or stays with
   probability ``stay_probability``;
2. if the robot's remaining path is blocked — an obstacle occupies one of its cells or a
   side cell a diagonal step needs (no corner cutting) — the robot replans from its
   current cell on the static map plus the obstacles' current cells.  Colony planners are
   warm-started with the pheromone of their previous plan (``warm_start``); A* simply
   replans (the baseline);
3. the robot moves one step along its path if the next cell is free, otherwise waits.

The run succeeds when the goal is reached within ``max_steps``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError

from .base import PlanningProblem, PlanResult, Termination, make_rng, planner
from .grid import GridMap, octile_distance

__all__ = ["ReplanningResult", "replan_dynamic", "step_cells"]


@dataclass(frozen=True)
class ReplanningResult:
    """Outcome of :func:`replan_dynamic`.

    Attributes
    ----------
    success : bool
        Goal reached within the step budget.
    replans : int
        Number of re-plans after the initial plan.
    steps, waits : int
        Time steps simulated; steps the robot waited.
    length : float
        Length of the travelled cell path (sum of step lengths).
    path : list of tuple
        Cells the robot occupied, in order.
    planning_time_ms : float
        Total planning time (initial plan + re-plans).
    algorithm, heuristic : str
        The planner used.
    """

    success: bool
    replans: int
    steps: int
    waits: int
    length: float
    path: list
    planning_time_ms: float
    algorithm: str
    heuristic: str
    obstacles: list = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (without the obstacle trace).

        Returns
        -------
        dict[str, Any]
            The fields but ``obstacles``, cells as lists.
        """
        return {
            "success": self.success,
            "replans": self.replans,
            "steps": self.steps,
            "waits": self.waits,
            "length": self.length,
            "path": [list(c) for c in self.path],
            "planning_time_ms": self.planning_time_ms,
            "algorithm": self.algorithm,
            "heuristic": self.heuristic,
        }


def step_cells(a: Sequence[int], b: Sequence[int]) -> list[tuple[int, ...]]:
    """Cells that must be free for the move a -> b: b and every side cell of a diagonal move.

    Parameters
    ----------
    a : Sequence[int]
        From cell.
    b : Sequence[int]
        To cell.

    Returns
    -------
    list[tuple[int, ...]]
        *b* first, then the side cells (none for a straight move).
    """
    d = [int(q) - int(p) for p, q in zip(a, b)]
    nz = [i for i, v in enumerate(d) if v]
    out = [tuple(int(v) for v in b)]
    for r in range(1, len(nz)):
        for comb in itertools.combinations(nz, r):
            out.append(tuple(int(a[i]) + (d[i] if i in comb else 0) for i in range(len(d))))
    return out


def _blocked(path: list, occupied: set) -> bool:
    return any(c in occupied for a, b in zip(path[:-1], path[1:]) for c in step_cells(a, b))


def _initial_obstacles(
    grid: GridMap, start: tuple[int, ...], goal: tuple[int, ...], n: int, rng: np.random.Generator
) -> list:
    """*n* distinct free cells, neither the start nor the goal (ConfigError if they do not fit)."""
    free = [c for c in grid.cells(np.flatnonzero(~grid.blocked.ravel())) if c not in (start, goal)]
    if len(free) < n:
        raise ConfigError(f"{n} moving obstacles do not fit in {len(free)} free cells")
    return [free[i] for i in rng.choice(len(free), size=n, replace=False)] if n else []


def _move_obstacles(
    grid: GridMap,
    obstacles: list,
    pos: tuple[int, ...],
    goal: tuple[int, ...],
    rng: np.random.Generator,
    stay: float,
) -> None:
    """One random step of every obstacle (in place), never onto the robot, the goal or another obstacle."""
    occupied_now = set(obstacles)
    for i, o in enumerate(obstacles):
        if rng.random() < stay:
            continue
        row = grid.neighbours[grid.index(o)]
        moves = [c for c in grid.cells(row[row >= 0]) if c not in occupied_now and c != pos and c != goal]
        if moves:
            new = moves[int(rng.integers(len(moves)))]
            occupied_now.discard(o)
            occupied_now.add(new)
            obstacles[i] = new


def _follow(
    grid: GridMap,
    start: tuple[int, ...],
    goal: tuple[int, ...],
    obstacles: list,
    plan: Any,
    rng: np.random.Generator,
    stay: float,
    max_steps: int,
) -> tuple[list, int, int, int, list, float]:
    """Drive from *start* along planned routes; returns (travelled, replans, waits, steps, trace, ms)."""
    res = plan(start, None)
    time_ms = res.time_ms
    pheromone = res.pheromone
    route = list(res.path) if res.found else []
    pos = start
    travelled = [start]
    replans = waits = steps = 0
    trace = [list(obstacles)]
    while pos != goal and steps < max_steps:
        steps += 1
        _move_obstacles(grid, obstacles, pos, goal, rng, stay)
        trace.append(list(obstacles))
        occupied = set(obstacles)
        if not route or _blocked(route, occupied):
            replans += 1
            res = plan(pos, pheromone)
            time_ms += res.time_ms
            if res.pheromone is not None:
                pheromone = res.pheromone
            route = list(res.path) if res.found else []
        if len(route) >= 2 and not any(c in occupied for c in step_cells(route[0], route[1])):
            route = route[1:]
            pos = route[0]
            travelled.append(pos)
        else:
            waits += 1
    return travelled, replans, waits, steps, trace, time_ms


def replan_dynamic(
    grid: GridMap,
    start: Sequence[int],
    goal: Sequence[int],
    algorithm: str = "de-mmaco",
    n_obstacles: int = 5,
    seed: int | np.random.Generator | None = 0,
    max_steps: int | None = None,
    stay_probability: float = 0.2,
    warm_start: bool = True,
    options: Mapping[str, Any] | None = None,
    termination: Termination | None = None,
) -> ReplanningResult:
    """Follow a planned path while *n_obstacles* cells wander; replan when the path is blocked.

    Parameters
    ----------
    grid : GridMap
        Static map.
    start, goal : sequence of int
        Robot start and goal cells.
    algorithm : str
        Planner name (:data:`~dmeda_ctrl.planners.base.PLANNERS`).
    n_obstacles : int
        Number of moving single-cell obstacles.
    seed : int or Generator
        Seed of the obstacle motion and of the planner runs.
    max_steps : int, optional
        Step budget (default 4 × (octile distance + 10)).
    stay_probability : float
        Probability that an obstacle stays in place in a step.
    warm_start : bool
        Pass the previous pheromone to colony planners on a re-plan.
    options : mapping, optional
        Planner options.
    termination : Termination, optional
        Stopping rule of every (re-)plan.

    Returns
    -------
    ReplanningResult
        ``success=False`` when the goal was not reached within *max_steps* (not an
        exception); ``path`` is the way actually travelled, waits included.

    Raises
    ------
    ConfigError
        A negative *n_obstacles*, *stay_probability* outside [0, 1] or a bad planner
        name or option.
    MapError
        *start* or *goal* is not a free cell of *grid*.

    See Also
    --------
    dmeda_ctrl.planners.base.Planner.solve : one static plan.
    dmeda_ctrl.planners.benchmark.replanning_benchmark : success rates over many runs.

    Examples
    --------
    >>> import numpy as np
    >>> from dmeda_ctrl.planners import grid_map, replan_dynamic
    >>> result = replan_dynamic(grid_map(np.zeros((6, 6))), (0, 0), (5, 5), algorithm="astar",
    ...                         n_obstacles=2, seed=0)
    >>> result.success, result.path[0], result.path[-1]
    (True, (0, 0), (5, 5))
    >>> result.length >= 5 * 2 ** 0.5          # never shorter than the diagonal
    True
    """
    _check_motion(n_obstacles, stay_probability)
    rng = make_rng(seed)
    problem = PlanningProblem(grid, tuple(start), tuple(goal))
    start, goal = problem.start, problem.goal
    algo = planner(algorithm, dict(options or {}), termination=termination)
    max_steps = int(4 * (octile_distance(start, goal) + 10)) if max_steps is None else max_steps
    obstacles = _initial_obstacles(grid, start, goal, int(n_obstacles), rng)
    plan = _planning(algo, grid, goal, obstacles, rng, warm_start)
    run = _follow(grid, start, goal, obstacles, plan, rng, stay_probability, max_steps)
    return _result(algo, goal, *run)


def _check_motion(n_obstacles: int, stay_probability: float) -> None:
    """ConfigError unless *n_obstacles* is a count and *stay_probability* a probability."""
    if n_obstacles < 0 or int(n_obstacles) != n_obstacles:
        raise ConfigError(f"n_obstacles must be a non-negative integer, got {n_obstacles!r}")
    if not 0.0 <= stay_probability <= 1.0:
        raise ConfigError(f"stay_probability must be in [0, 1], got {stay_probability!r}")


def _planning(
    algo: Any,
    grid: GridMap,
    goal: tuple[int, ...],
    obstacles: list,
    rng: np.random.Generator,
    warm_start: bool,
) -> Callable[[tuple[int, ...], np.ndarray | None], PlanResult]:
    """``plan(from_cell, pheromone)``: a plan from *from_cell* around the obstacles where they
    are now (*obstacles* is moved in place), warm-started with *pheromone* if *warm_start*."""

    def plan(from_cell: tuple[int, ...], pheromone: np.ndarray | None) -> PlanResult:
        dyn = grid.with_blocked([o for o in obstacles if o != from_cell and o != goal]) if obstacles else grid
        return algo.solve(
            PlanningProblem(dyn, from_cell, goal), seed=rng, pheromone=pheromone if warm_start else None
        )

    return plan


def _result(
    algo: Any,
    goal: tuple[int, ...],
    travelled: list,
    replans: int,
    waits: int,
    steps: int,
    trace: list,
    time_ms: float,
) -> ReplanningResult:
    """The :class:`ReplanningResult` of a run of :func:`_follow`."""
    length = float(sum(math.dist(a, b) for a, b in zip(travelled[:-1], travelled[1:])))
    return ReplanningResult(
        success=travelled[-1] == goal,
        replans=replans,
        steps=steps,
        waits=waits,
        length=length,
        path=travelled,
        planning_time_ms=time_ms,
        algorithm=algo.name,
        heuristic=algo.heuristic,
        obstacles=trace,
    )
