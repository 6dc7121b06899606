"""A* (octile heuristic) and Dijkstra on a :class:`~dmeda_ctrl.planners.grid.GridMap`, compiled with numba.

The search uses an indexed binary heap with decrease-key (capacity = number of cells),
so memory is O(cells) and no stale entries accumulate.  Ties in f are broken towards the
larger g (deeper node), which expands fewer nodes on open maps.  The 2D heuristic is the
octile distance, the 3D one its 26-neighbour analogue (:func:`~dmeda_ctrl.planners.grid.octile_distance`);
both are consistent, so the first expansion of the goal is optimal.

:func:`cost_to_go` runs one backward Dijkstra from the goal over the whole component (the
graph is symmetric) and is the exact cost-to-go field of the ``field`` ant heuristic.
"""

from __future__ import annotations

import math

import numpy as np

from dmeda_ctrl.errors import ConfigError

from ._numba import njit
from .grid import GridMap

__all__ = ["astar_search", "cost_to_go", "octile_field", "SearchResult", "AStarOptions", "AStarPlanner"]

SQ2M1 = math.sqrt(2.0) - 1.0
SQ3MSQ2 = math.sqrt(3.0) - math.sqrt(2.0)


@njit(cache=True, inline="always")
def _heur(i, goal, w, h, ndim):
    if goal < 0:
        return 0.0
    dx = abs(i % w - goal % w)
    if ndim == 2:
        dy = abs(i // w - goal // w)
        if dx > dy:
            return dx + SQ2M1 * dy
        return dy + SQ2M1 * dx
    dy = abs((i // w) % h - (goal // w) % h)
    dz = abs(i // (w * h) - goal // (w * h))
    a, b, c = dx, dy, dz  # sort descending a >= b >= c
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    return a + SQ2M1 * b + SQ3MSQ2 * c


@njit(cache=True, inline="always")
def _less(a, b, f, g):
    fa = f[a]
    fb = f[b]
    if fa < fb - 1e-12:
        return True
    if fa > fb + 1e-12:
        return False
    return g[a] > g[b]


@njit(cache=True)
def _sift_up(heap, pos, k, f, g):
    node = heap[k]
    while k > 0:
        parent = (k - 1) >> 1
        other = heap[parent]
        if _less(node, other, f, g):
            heap[k] = other
            pos[other] = k
            k = parent
        else:
            break
    heap[k] = node
    pos[node] = k


@njit(cache=True)
def _sift_down(heap, pos, k, size, f, g):
    node = heap[k]
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _less(heap[right], heap[child], f, g):
            child = right
        other = heap[child]
        if _less(other, node, f, g):
            heap[k] = other
            pos[other] = k
            k = child
        else:
            break
    heap[k] = node
    pos[node] = k


@njit(cache=True)
def _search(nbr, cost, w, h, ndim, start, goal, use_h, g, f, parent, pos, heap, closed):
    """Generic best-first search; returns the number of expanded nodes.

    ``goal < 0`` runs a full Dijkstra from *start*.  Arrays are caller-allocated
    (g = inf, parent = -1, pos = -1, closed = 0 on entry).
    """
    n_dirs = nbr.shape[1]
    g[start] = 0.0
    f[start] = _heur(start, goal, w, h, ndim) if use_h else 0.0
    heap[0] = start
    pos[start] = 0
    size = 1
    expanded = 0
    while size > 0:
        node = heap[0]
        size -= 1
        pos[node] = -1
        if size > 0:
            heap[0] = heap[size]
            pos[heap[0]] = 0
            _sift_down(heap, pos, 0, size, f, g)
        closed[node] = 1
        expanded += 1
        if node == goal:
            break
        gn = g[node]
        for k in range(n_dirs):
            nb = nbr[node, k]
            if nb < 0 or closed[nb]:
                continue
            cand = gn + cost[k]
            if cand < g[nb] - 1e-12:
                g[nb] = cand
                parent[nb] = node
                f[nb] = cand + (_heur(nb, goal, w, h, ndim) if use_h else 0.0)
                if pos[nb] < 0:
                    heap[size] = nb
                    pos[nb] = size
                    size += 1
                _sift_up(heap, pos, pos[nb], f, g)
    return expanded


class SearchResult:
    """Raw outcome of :func:`astar_search`: linear-index path (empty if unreachable), length, expansions."""

    __slots__ = ("path", "length", "expanded")

    def __init__(self, path: np.ndarray, length: float, expanded: int) -> None:
        self.path = path
        self.length = length
        self.expanded = expanded

    @property
    def found(self) -> bool:
        """Whether a path exists."""
        return self.path.size > 0


def _buffers(n: int):
    return (
        np.full(n, np.inf),
        np.full(n, np.inf),
        np.full(n, -1, dtype=np.int64),
        np.full(n, -1, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.uint8),
    )


def _dims(grid: GridMap) -> tuple[int, int, int]:
    size = grid.size
    return int(size[0]), int(size[1]), grid.ndim


def astar_search(grid: GridMap, start: int, goal: int, heuristic: bool = True) -> SearchResult:
    """A* between linear indices *start* and *goal* (both assumed free).

    Parameters
    ----------
    grid : GridMap
        The map.
    start, goal : int
        Linear cell indices.
    heuristic : bool
        Octile heuristic (A*) or none (Dijkstra with early exit).

    Returns
    -------
    SearchResult
        ``path`` (linear indices, empty if the goal is unreachable), its ``length``
        (``inf`` then) and ``expanded``, the number of cells expanded.

    See Also
    --------
    cost_to_go : the distance of every cell to a goal.
    AStarPlanner : the same search behind the :class:`~dmeda_ctrl.planners.base.Planner`
        interface (cell coordinates, smoothing, timing).
    dmeda_ctrl.planners.grid.octile_distance : the heuristic.

    Examples
    --------
    >>> from dmeda_ctrl.planners import astar_search, grid_map
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> result = astar_search(grid, grid.index((0, 0)), grid.index((3, 2)))
    >>> result.found, result.length
    (True, 5.0)
    >>> grid.cells(result.path)
    [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2)]
    """
    n = grid.n_cells
    g, f, parent, pos, heap, closed = _buffers(n)
    w, h, ndim = _dims(grid)
    expanded = _search(
        grid.neighbours,
        grid.step_cost,
        w,
        h,
        ndim,
        int(start),
        int(goal),
        heuristic,
        g,
        f,
        parent,
        pos,
        heap,
        closed,
    )
    if not np.isfinite(g[goal]):
        return SearchResult(np.zeros(0, dtype=np.int64), math.inf, int(expanded))
    path = [int(goal)]
    while path[-1] != start:
        path.append(int(parent[path[-1]]))
    return SearchResult(np.array(path[::-1], dtype=np.int64), float(g[goal]), int(expanded))


def cost_to_go(grid: GridMap, goal: int) -> np.ndarray:
    """Exact shortest distance from every cell to *goal* (``inf`` where unreachable).

    Parameters
    ----------
    grid : GridMap
        The map.
    goal : int
        Linear index of the goal.

    Returns
    -------
    np.ndarray
        ``(n_cells,)`` shortest path lengths to the goal by linear index (``inf`` for
        obstacles and cells cut off from it).

    See Also
    --------
    astar_search : one shortest path.
    octile_field : the same without obstacles (a lower bound).

    Examples
    --------
    >>> from dmeda_ctrl.planners import cost_to_go, grid_map
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> cost_to_go(grid, grid.index((3, 2))).reshape(grid.shape)
    array([[ 5.,  4.,  3.,  2.],
           [ 4., inf, inf,  1.],
           [ 3.,  2.,  1.,  0.]])
    """
    n = grid.n_cells
    g, f, parent, pos, heap, closed = _buffers(n)
    w, h, ndim = _dims(grid)
    _search(
        grid.neighbours, grid.step_cost, w, h, ndim, int(goal), -1, False, g, f, parent, pos, heap, closed
    )
    return g


def octile_field(grid: GridMap, goal: int) -> np.ndarray:
    """Octile (3D: 26-neighbour analogue) distance from every cell to *goal*, ignoring obstacles.

    Parameters
    ----------
    grid : GridMap
        The map.
    goal : int
        Linear index of the goal.

    Returns
    -------
    np.ndarray
        ``(n_cells,)`` octile distances to the goal by linear index, a lower bound on
        :func:`cost_to_go`.
    """
    coords = np.stack(np.unravel_index(np.arange(grid.n_cells), grid.shape)[::-1], axis=1)
    target = np.array(grid.cell(goal))
    d = -np.sort(-np.abs(coords - target), axis=1).astype(float)
    if grid.ndim == 2:
        return d[:, 0] + SQ2M1 * d[:, 1]
    return d[:, 0] + SQ2M1 * d[:, 1] + SQ3MSQ2 * d[:, 2]


# --------------------------------------------------------------------------- planner interface
from dataclasses import dataclass  # noqa: E402

from .base import Planner, PlanningProblem, RawPlan, Termination  # noqa: E402


@dataclass(frozen=True)
class AStarOptions:
    """Options of :class:`AStarPlanner`.

    Attributes
    ----------
    heuristic : str, default "octile"
        ``"octile"`` (A*) or ``"none"`` (Dijkstra).
    """

    heuristic: str = "octile"

    def __post_init__(self) -> None:
        if self.heuristic not in ("octile", "none"):
            raise ConfigError(f"A* heuristic must be 'octile' or 'none' (Dijkstra), got {self.heuristic!r}")


class AStarPlanner(Planner):
    """A* with the octile heuristic: the optimum every other planner is compared with.

    Default termination: ``Termination(max_iterations=1, stagnation=None)`` (one search).

    See Also
    --------
    astar_search : the search on linear indices.
    dmeda_ctrl.planners.base.planner : builds any planner by name (``"astar"``).

    Examples
    --------
    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map
    >>> from dmeda_ctrl.planners.astar import AStarPlanner
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> result = AStarPlanner().solve(PlanningProblem(grid, (0, 0), (3, 2)))
    >>> result.length, result.path
    (5.0, [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2)])
    >>> result.smoothed_path                      # the line-of-sight shortcut
    [(0, 0), (3, 0), (3, 2)]
    >>> result.info["expanded"] <= grid.n_cells
    True
    """

    name = "astar"
    Options = AStarOptions
    default_termination = Termination(max_iterations=1, stagnation=None)

    def _solve(self, problem: PlanningProblem, rng, pheromone) -> RawPlan:
        res = astar_search(
            problem.grid,
            problem.start_index,
            problem.goal_index,
            heuristic=self.options.heuristic == "octile",
        )
        return RawPlan(res.path, iterations=1, history=[res.length], info={"expanded": res.expanded})
