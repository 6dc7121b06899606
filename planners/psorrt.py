"""PSO-RRT baseline: RRT on the grid whose goal bias and step size are tuned by PSO, then shortcut.

RRT (compiled, :func:`rrt_tree`): tree nodes are free cells; a sample is the goal with
probability ``goal_bias``, otherwise a uniformly drawn free cell; the nearest tree node
(Euclidean) is extended towards it by at most ``step`` unit moves, each to the legal
neighbour closest to the sample (a grid steering function that slides along walls; a
straight-line extension stalls on 25 % random grids); when a node is within ``step`` of
the goal and sees it (line of sight of :mod:`~dmeda_ctrl.planners.postprocess`) the goal is
connected.  The tree path is shortcut by line of sight and rasterised back into a legal
cell path.

PSO (global-best topology, inertia ``w``, coefficients ``c1``/``c2``) moves ``particles``
points in the (goal bias, step) box; each particle's fitness is the grid length of the
path of one RRT run with its parameters (fresh seed per run, ``inf`` if the RRT failed
within ``max_samples``).  The best path over all runs is returned.

Budget and local search: ``termination.max_evaluations`` counts RRT path constructions
and is met exactly; the ``ls_ants`` shortest paths of each PSO iteration are improved by
the same local search as the ant planners (``local_search``, default the bounded-window
search of :mod:`~dmeda_ctrl.planners.localsearch`).  Note that the RRT samples free cells
of the whole map: unlike the ant planners it reads the map everywhere.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import (
    require_in_range,
    require_int,
    require_nonnegative,
    require_positive,
)

from ._numba import njit
from .base import Planner, PlanningProblem, RawPlan, Termination, stagnation_counter
from .localsearch import LocalSearch, LocalSearchOptions
from .postprocess import (
    _coords,
    _segment,
    direction_lookup,
    path_length_indices,
    rasterize,
    remove_loops,
    shortcut,
)

__all__ = ["PSORRTOptions", "PSORRTPlanner", "rrt_tree"]


@njit(cache=True)
def _nearest(xyz, count, tx, ty, tz):
    """Index and squared distance of the tree node nearest to (tx, ty, tz)."""
    best, bd = -1, np.inf
    for i in range(count):
        d = (xyz[i, 0] - tx) ** 2 + (xyz[i, 1] - ty) ** 2 + (xyz[i, 2] - tz) ** 2
        if d < bd:
            bd, best = d, i
    return best, bd


@njit(cache=True)
def _closest_move(nbr, cur, in_tree, w, h, ndim, tx, ty, tz, bound, c):
    """The legal, not-in-tree neighbour of *cur* closest to the target (closer than *bound*), or -1."""
    nb_best, nd_best = -1, bound
    for k in range(nbr.shape[1]):
        nb = nbr[cur, k]
        if nb < 0 or in_tree[nb]:
            continue
        _coords(nb, w, h, ndim, c)
        d = (c[0] - tx) ** 2 + (c[1] - ty) ** 2 + (c[2] - tz) ** 2
        if d < nd_best:
            nd_best, nb_best = d, nb
    return nb_best, nd_best


@njit(cache=True)
def rrt_tree(
    nbr,
    lookup,
    w,
    h,
    ndim,
    free_cells,
    start,
    goal,
    goal_bias,
    step,
    max_samples,
    seed,
    nodes,
    parent,
    in_tree,
):
    """Grow a grid RRT; returns the node count if the goal was reached (goal = last node), else -count.

    Tree edges are unit moves: an extension walks from the nearest node towards the sample
    for at most ``round(step)`` moves, each to the legal, not-yet-in-tree neighbour closest
    to the sample, stopping when no move gets closer (steering that slides along walls).
    Every visited cell becomes a node.  A node within ``step`` of the goal with line of
    sight is connected by the rasterised segment.
    """
    np.random.seed(seed)
    cap = nodes.shape[0]
    xyz = np.zeros((cap, 3))
    c = np.empty(3, np.int64)
    g = np.empty(3, np.int64)
    seg = np.empty(max(w, h, in_tree.shape[0] // (w * h)) + 8, np.int64)
    _coords(goal, w, h, ndim, g)
    nodes[0] = start
    parent[0] = -1
    _coords(start, w, h, ndim, c)
    xyz[0, 0], xyz[0, 1], xyz[0, 2] = c[0], c[1], c[2]
    in_tree[start] = 1
    count = 1
    n_moves = max(1, int(round(step)))
    for _ in range(max_samples):
        if np.random.random() < goal_bias:
            target = goal
        else:
            target = free_cells[np.random.randint(free_cells.shape[0])]
        _coords(target, w, h, ndim, c)
        tx, ty, tz = c[0], c[1], c[2]
        best, bd = _nearest(xyz, count, tx, ty, tz)
        node = best
        cur = nodes[best]
        for _m in range(n_moves):
            nb_best, nd_best = _closest_move(nbr, cur, in_tree, w, h, ndim, tx, ty, tz, bd, c)
            if nb_best < 0 or count >= cap - seg.shape[0]:
                break
            nodes[count] = nb_best
            parent[count] = node
            _coords(nb_best, w, h, ndim, c)
            xyz[count, 0], xyz[count, 1], xyz[count, 2] = c[0], c[1], c[2]
            in_tree[nb_best] = 1
            node = count
            count += 1
            cur = nb_best
            bd = nd_best
            if cur == goal:
                return count
        if node == best:
            continue
        dg = (xyz[node, 0] - g[0]) ** 2 + (xyz[node, 1] - g[1]) ** 2 + (xyz[node, 2] - g[2]) ** 2
        if dg <= step * step:
            got = _segment(nbr, lookup, w, h, ndim, cur, goal, seg, 0)
            if got > 0:
                for s in range(got):
                    nodes[count] = seg[s]
                    parent[count] = count - 1 if s > 0 else node
                    count += 1
                return count
    return -count


@dataclass(frozen=True)
class PSORRTOptions(LocalSearchOptions):
    """Options of :class:`PSORRTPlanner` (the method is in the module docstring).

    The local-search options (``local_search``, ``ls_window``, ``ls_radius``,
    ``ls_passes``, ``ls_ants``) are those of
    :class:`~dmeda_ctrl.planners.localsearch.LocalSearchOptions`, with its defaults;
    ``ls_ants`` counts the shortest RRT paths of a PSO iteration.

    Attributes
    ----------
    particles : int, default 6
        PSO particles, each one point of the (goal bias, step) box.
    goal_bias_range : tuple of float, default (0.02, 0.5)
        Box of the goal bias (probability that a sample is the goal).
    step_range : tuple of float, default (2.0, 12.0)
        Box of the RRT step (unit moves per extension).
    max_samples : int, default 3000
        Samples of one RRT run before it fails.
    w : float, default 0.7
        PSO inertia.
    c1 : float, default 1.5
        PSO cognitive coefficient.
    c2 : float, default 1.5
        PSO social coefficient.
    heuristic : str, default "none"
        PSO-RRT has no heuristic: ``"none"`` only.

    Raises
    ------
    ConfigError
        A value out of the ranges above or of those of ``LocalSearchOptions``.
    """

    particles: int = 6
    goal_bias_range: tuple = (0.02, 0.5)
    step_range: tuple = (2.0, 12.0)
    max_samples: int = 3000
    w: float = 0.7
    c1: float = 1.5
    c2: float = 1.5
    heuristic: str = "none"

    def __post_init__(self) -> None:
        super().__post_init__()
        require_int("particles", self.particles, 1)
        require_int("max_samples", self.max_samples, 1)
        lo, hi = (float(v) for v in self.goal_bias_range)
        require_in_range("goal_bias_range[0]", lo, 0.0, 1.0)
        require_in_range("goal_bias_range[1]", hi, lo, 1.0)
        slo, shi = (float(v) for v in self.step_range)
        require_positive("step_range[0]", slo)
        require_in_range("step_range[1]", shi, slo, math.inf)
        object.__setattr__(self, "goal_bias_range", (lo, hi))
        object.__setattr__(self, "step_range", (slo, shi))
        require_nonnegative("w", self.w)
        require_nonnegative("c1", self.c1)
        require_nonnegative("c2", self.c2)
        if self.heuristic != "none":
            raise ConfigError(f"PSO-RRT has no heuristic option (use 'none'), got {self.heuristic!r}")


class PSORRTPlanner(Planner):
    """PSO-tuned RRT with line-of-sight shortcutting (baseline of the paper).

    Default termination: ``Termination(max_evaluations=36, stagnation=3)`` (36 RRT paths, or
    3 PSO iterations without a shorter path).

    See Also
    --------
    PSORRTOptions : its options.
    rrt_tree : one RRT run.
    dmeda_ctrl.planners.base.planner : builds any planner by name (``"pso-rrt"``).

    Examples
    --------
    On an open map the shortcut RRT path is the diagonal:

    >>> import numpy as np
    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map
    >>> from dmeda_ctrl.planners.psorrt import PSORRTPlanner
    >>> problem = PlanningProblem(grid_map(np.zeros((6, 6))), (0, 0), (5, 5))
    >>> result = PSORRTPlanner(particles=4).solve(problem, seed=0)
    >>> result.found, round(result.length, 3)     # 5√2
    (True, 7.071)
    >>> 0.02 <= result.info["goal_bias"] <= 0.5    # the tuned bias, inside goal_bias_range
    True
    """

    name = "pso-rrt"
    Options = PSORRTOptions
    default_termination = Termination(max_evaluations=36, stagnation=3)

    def _rrt_path(
        self, problem: PlanningProblem, bias: float, step: float, rng: np.random.Generator, bufs: tuple
    ) -> np.ndarray | None:
        grid = problem.grid
        nodes, parent, free_cells, lookup = bufs[:4]
        in_tree = np.zeros(grid.n_cells, dtype=np.uint8)
        w, h = int(grid.size[0]), int(grid.size[1])
        count = rrt_tree(
            grid.neighbours,
            lookup,
            w,
            h,
            grid.ndim,
            free_cells,
            problem.start_index,
            problem.goal_index,
            float(bias),
            float(step),
            self.options.max_samples,
            int(rng.integers(0, 2**31 - 1)),
            nodes,
            parent,
            in_tree,
        )
        if count <= 0:
            return None
        chain = [count - 1]
        while parent[chain[-1]] >= 0:
            chain.append(int(parent[chain[-1]]))
        cells = remove_loops(nodes[np.array(chain[::-1])])
        short = rasterize(grid, shortcut(grid, cells))
        return short if short is not None else cells

    def _paths(
        self, problem: PlanningProblem, x: np.ndarray, n: int, rng: np.random.Generator, bufs: tuple
    ) -> tuple[list[np.ndarray | None], np.ndarray]:
        """RRT paths of the first *n* particles (best ``ls_ants`` improved) and their lengths."""
        o, grid = self.options, problem.grid
        paths = [self._rrt_path(problem, x[i, 0], x[i, 1], rng, bufs) for i in range(n)]
        lengths = np.array([path_length_indices(grid, p) if p is not None else math.inf for p in paths])
        ls = bufs[4]
        if ls is not None or o.local_search == "shortcut":
            for i in np.argsort(lengths, kind="stable")[: o.ls_ants]:
                p = paths[i]
                if p is None:
                    continue
                better = ls.improve(p) if ls is not None else rasterize(grid, shortcut(grid, p))
                if better is not None:
                    better = remove_loops(better)
                    new = path_length_indices(grid, better)
                    if new < lengths[i]:
                        paths[i], lengths[i] = better, new
        return paths, lengths

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:
        o, term = self.options, self.termination
        grid = problem.grid
        t0 = time.perf_counter()
        free_cells = np.flatnonzero(~grid.blocked.ravel()).astype(np.int64)
        cap = grid.n_cells + 8 * sum(grid.size) + 64
        ls = LocalSearch(grid, o.ls_window, o.ls_radius, o.ls_passes) if o.local_search == "window" else None
        bufs = (
            np.zeros(cap, dtype=np.int64),
            np.zeros(cap, dtype=np.int64),
            free_cells,
            direction_lookup(grid),
            ls,
        )
        lo = np.array([o.goal_bias_range[0], o.step_range[0]])
        hi = np.array([o.goal_bias_range[1], o.step_range[1]])
        span = np.maximum(hi - lo, 1e-12)
        x = lo + rng.random((o.particles, 2)) * span
        v = (rng.random((o.particles, 2)) - 0.5) * span * 0.5
        pbest, pfit = x.copy(), np.full(o.particles, np.inf)
        best_path, best_len = None, math.inf
        gbest = x[0].copy()
        history: list[float] = []
        walks: list[int] = []
        since, it, runs = 0, 0, 0
        stagnation = stagnation_counter(term)
        while True:
            it += 1
            n = o.particles if term.max_evaluations is None else min(o.particles, term.max_evaluations - runs)
            paths, lengths = self._paths(problem, x, n, rng, bufs)
            runs += n
            for i in range(n):
                if lengths[i] < pfit[i]:
                    pfit[i], pbest[i] = lengths[i], x[i].copy()
                if lengths[i] < best_len:
                    best_len, best_path, gbest = float(lengths[i]), paths[i], x[i].copy()
            history.append(best_len)
            walks.append(runs)
            since = stagnation.update(best_len)
            if term.done(it, since, time.perf_counter() - t0, runs, best_len):
                break
            r1, r2 = rng.random((o.particles, 2)), rng.random((o.particles, 2))
            v = np.clip(o.w * v + o.c1 * r1 * (pbest - x) + o.c2 * r2 * (gbest - x), -0.5 * span, 0.5 * span)
            x = np.clip(x + v, lo, hi)
        info = {
            "goal_bias": float(gbest[0]),
            "step": float(gbest[1]),
            "rrt_runs": runs,
            "walks": runs,
            "history_walks": walks,
            "trace_walks": walks,
            "trace_best": history,
            "local_search_calls": ls.calls if ls is not None else 0,
        }
        path = best_path if best_path is not None else np.zeros(0, dtype=np.int64)
        return RawPlan(path, iterations=it, history=history, info=info)
