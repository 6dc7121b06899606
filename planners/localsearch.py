"""Bounded-window local search for ant paths: exact re-planning of short path segments.

The window
----------
A path ``p_0 … p_m`` is cut into overlapping segments ``p_i … p_j`` with ``j − i ≤ W``
(``window``, path cells) and stride ``⌈W/2⌉``.  Each segment is re-planned by an exact A*
(octile heuristic towards ``p_j``) that may only use the cells within Chebyshev distance
``r`` (``radius`` ≤ :data:`MAX_RADIUS` = 8) of the segment's own cells ``p_i … p_j`` *and*
within ``r`` of the path the search was given (so later passes over a changed path never
drift further away).  A later pass re-plans only the windows that contain a cell changed
by the previous pass.  When
the re-planned segment is shorter it replaces the old one (loops are removed at once, so
the path stays simple).  Passes over the path repeat until one changes nothing or
``max_passes`` are done.

So the local search reads the map only inside the union of the windows: every cell whose
neighbour row it reads is within Chebyshev distance ``r`` of a cell of the path it was
given (for an ant, a cell the ant visited).
:class:`LocalSearch` records those cells in its ``reads`` array, so a caller can check that
the default planner uses no whole-map information.

The result is never longer than the input (a segment is replaced only by a strictly
shorter one) and is a legal cell path (every move is a move of the grid's neighbour table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import require_int, require_positive

from ._numba import njit
from .astar import _heur
from .base import check_heuristic, check_local_search
from .grid import GridMap

__all__ = [
    "MAX_RADIUS",
    "LocalSearch",
    "LocalSearchOptions",
    "HeuristicOptions",
    "improve_path",
    "path_cost_dirs",
]

#: Largest corridor radius (cells) the bounded-window local search may use.
MAX_RADIUS = 8


@njit(cache=True, inline="always")
def _step_cost(a, b, w, h, ndim):
    """Euclidean length of the unit move a -> b (cells are neighbours)."""
    n = 0
    if a % w != b % w:
        n += 1
    if ndim == 2:
        if a // w != b // w:
            n += 1
    else:
        if (a // w) % h != (b // w) % h:
            n += 1
        if a // (w * h) != b // (w * h):
            n += 1
    return math.sqrt(n)


@njit(cache=True)
def _mark_corridor(path, i, j, w, h, d, ndim, radius, allowed, ast):
    """Stamp every in-map cell within Chebyshev distance *radius* of path[i..j]."""
    zr = radius if ndim == 3 else 0
    for s in range(i, j + 1):
        c = path[s]
        x = c % w
        y = (c // w) % h
        z = c // (w * h) if ndim == 3 else 0
        for dz in range(-zr, zr + 1):
            zz = z + dz
            if zz < 0 or zz >= d:
                continue
            for dy in range(-radius, radius + 1):
                yy = y + dy
                if yy < 0 or yy >= h:
                    continue
                base = (zz * h + yy) * w
                for dx in range(-radius, radius + 1):
                    xx = x + dx
                    if 0 <= xx < w:
                        allowed[base + xx] = ast


@njit(cache=True)
def _heap_push(keys, nodes, size, key, node):
    k = size
    keys[k] = key
    nodes[k] = node
    while k > 0:
        p = (k - 1) // 2
        if keys[p] <= keys[k]:
            break
        keys[p], keys[k] = keys[k], keys[p]
        nodes[p], nodes[k] = nodes[k], nodes[p]
        k = p
    return size + 1


@njit(cache=True)
def _heap_pop(keys, nodes, size):
    node = nodes[0]
    size -= 1
    keys[0] = keys[size]
    nodes[0] = nodes[size]
    k = 0
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if keys[k] <= keys[c]:
            break
        keys[k], keys[c] = keys[c], keys[k]
        nodes[k], nodes[c] = nodes[c], nodes[k]
        k = c
    return node, size


@njit(cache=True)
def _corridor_astar(
    nbr, cost, w, h, ndim, src, dst, allowed, ast, zone, zst, g, gst, parent, closed, sst, keys, nodes, reads
):
    """A* src -> dst on the cells stamped *ast* in *allowed* and *zst* in *zone*; g(dst) or inf."""
    gst[src] = sst
    g[src] = 0.0
    parent[src] = -1
    size = _heap_push(keys, nodes, 0, _heur(src, dst, w, h, ndim), src)
    cap = keys.shape[0]
    n_dirs = nbr.shape[1]
    while size > 0:
        node, size = _heap_pop(keys, nodes, size)
        if closed[node] == sst:
            continue
        closed[node] = sst
        if node == dst:
            return g[dst]
        reads[node] = 1
        gn = g[node]
        for k in range(n_dirs):
            nb = nbr[node, k]
            if nb < 0 or allowed[nb] != ast or zone[nb] != zst or closed[nb] == sst:
                continue
            cand = gn + cost[k]
            if gst[nb] != sst or cand < g[nb] - 1e-12:
                gst[nb] = sst
                g[nb] = cand
                parent[nb] = node
                if size < cap:
                    size = _heap_push(keys, nodes, size, cand + _heur(nb, dst, w, h, ndim), nb)
    return np.inf


@njit(cache=True)
def _splice(pbuf, m, i, j, dst, parent, qbuf, where, wst, lst):
    """pbuf[:i] + (re-planned segment ending in dst) + pbuf[j+1:m], loops removed; returns new m."""
    # segment, reversed, from the parent chain
    seg_len = 0
    c = dst
    while c >= 0:
        qbuf[seg_len] = c
        seg_len += 1
        c = parent[c]
    total = 0
    out = np.empty(i + seg_len + (m - j - 1), np.int64)
    for s in range(i):
        out[total] = pbuf[s]
        total += 1
    for s in range(seg_len - 1, -1, -1):
        out[total] = qbuf[s]
        total += 1
    for s in range(j + 1, m):
        out[total] = pbuf[s]
        total += 1
    k = 0
    for s in range(total):
        c = out[s]
        if wst[c] == lst and where[c] < k and pbuf[where[c]] == c:
            k = where[c] + 1  # a loop: cut back to the first visit of c
            continue
        pbuf[k] = c
        where[c] = k
        wst[c] = lst
        k += 1
    return k


@njit(cache=True)
def _replan_window(
    nbr, cost, w, h, d, ndim, pbuf, m, i, j, radius, bufs_i, g, keys, nodes, qbuf, state, reads
):
    """Re-plan pbuf[i..j] inside its corridor and the zone; returns (new m, whether it changed)."""
    allowed, gst, parent, closed, where, wst, zone, chg = (
        bufs_i[0],
        bufs_i[1],
        bufs_i[2],
        bufs_i[3],
        bufs_i[4],
        bufs_i[5],
        bufs_i[6],
        bufs_i[7],
    )
    old = 0.0
    for s in range(i, j):
        old += _step_cost(pbuf[s], pbuf[s + 1], w, h, ndim)
    state[0] += 1
    _mark_corridor(pbuf, i, j, w, h, d, ndim, radius, allowed, state[0])
    state[1] += 1
    src, dst = pbuf[i], pbuf[j]
    new = _corridor_astar(
        nbr, cost, w, h, ndim, src, dst, allowed, state[0], zone, state[3], g, gst, parent, closed, state[1],
        keys, nodes, reads,
    )  # fmt: skip
    if new >= old - 1e-9:
        return m, False
    state[2] += 1
    c = dst
    while c >= 0:
        chg[c] = state[4]
        c = parent[c]
    return _splice(pbuf, m, i, j, dst, parent, qbuf, where, wst, state[2]), True


@njit(cache=True)
def _dirty(pbuf, i, j, chg, pass_id):
    """Whether pbuf[i..j] holds a cell changed by pass *pass_id*."""
    for s in range(i, j + 1):  # noqa: SIM110 (numba: no generator expressions)
        if chg[pbuf[s]] == pass_id:
            return True
    return False


@njit(cache=True)
def _improve(
    nbr, cost, w, h, d, ndim, pbuf, m, window, radius, max_passes, bufs_i, g, keys, nodes, qbuf, state, reads
):
    """Window passes over pbuf[:m] (in place); returns the new length in cells.

    The zone (stamp state[3] in bufs_i[6]) holds the cells within *radius* of the input
    path; re-planned segments never leave it, so every read stays within *radius* of a
    cell of the path the caller gave.  A later pass re-plans only windows holding a cell
    changed by the previous pass (stamps state[4] in bufs_i[7]).
    """
    stride = max(1, (window + 1) // 2)
    state[3] += 1
    _mark_corridor(pbuf, 0, m - 1, w, h, d, ndim, radius, bufs_i[6], state[3])
    for p in range(max_passes):
        changed = False
        state[4] += 1
        i = 0
        while i < m - 1:
            j = min(i + window, m - 1)
            if j - i >= 2 and (p == 0 or _dirty(pbuf, i, j, bufs_i[7], state[4] - 1)):
                m, hit = _replan_window(
                    nbr,
                    cost,
                    w,
                    h,
                    d,
                    ndim,
                    pbuf,
                    m,
                    i,
                    j,
                    radius,
                    bufs_i,
                    g,
                    keys,
                    nodes,
                    qbuf,
                    state,
                    reads,
                )
                changed = changed or hit
            if j >= m - 1:
                break
            i += stride
        if not changed:
            break
    return m


@njit(cache=True)
def path_cost_dirs(cells, lookup, w, h, ndim, dirs_out):
    """Length of a legal cell path and its direction slots (``dirs_out[:m-1]``), compiled.

    ``lookup`` maps the code Σ (d_i + 1)·3^i of a unit step to its slot
    (:func:`~dmeda_ctrl.planners.postprocess.direction_lookup`).
    """
    total = 0.0
    for s in range(cells.shape[0] - 1):
        a = cells[s]
        b = cells[s + 1]
        dx = b % w - a % w
        if ndim == 2:
            dy = b // w - a // w
            dz = 0
        else:
            dy = (b // w) % h - (a // w) % h
            dz = b // (w * h) - a // (w * h)
        code = (dx + 1) + 3 * (dy + 1) + (9 * (dz + 1) if ndim == 3 else 0)
        dirs_out[s] = lookup[code]
        total += math.sqrt(abs(dx) + abs(dy) + abs(dz))
    return total


class LocalSearch:
    """Reusable buffers of the bounded-window local search on one grid.

    Parameters
    ----------
    grid : GridMap
        The map.
    window : int
        W: largest span of a re-planned segment, in path cells (>= 2).
    radius : int
        r: corridor radius (Chebyshev, cells) around the segment, 0 <= r <= 8.
    max_passes : int
        Passes over the path at most (a pass that changes nothing stops earlier).

    Attributes
    ----------
    reads : numpy.ndarray of uint8
        1 for every cell whose neighbour row the search has read (instrumentation).
    calls : int
        Number of :meth:`improve` calls.
    """

    def __init__(self, grid: GridMap, window: int = 40, radius: int = 6, max_passes: int = 2) -> None:
        self.grid = grid
        self.window = int(window)
        self.radius = int(radius)
        self.max_passes = int(max_passes)
        n = grid.n_cells
        self.bufs_i = np.zeros((8, n), dtype=np.int64)
        self.g = np.zeros(n)
        span = 2 * self.radius + 1
        corridor = min(n, (self.window + 1) * span**grid.ndim)
        cap = corridor * grid.n_dirs + 1
        self.keys = np.zeros(cap)
        self.nodes = np.zeros(cap, dtype=np.int64)
        self.qbuf = np.zeros(n + 1, dtype=np.int64)
        self.pbuf = np.zeros(n + 1, dtype=np.int64)
        self.state = np.zeros(5, dtype=np.int64)
        self.reads = np.zeros(n, dtype=np.uint8)
        self.calls = 0
        size = grid.size
        self._dims = (int(size[0]), int(size[1]), int(size[2]) if grid.ndim == 3 else 1, grid.ndim)

    def improve(self, path: np.ndarray) -> np.ndarray:
        """The improved copy of the linear-index cell path *path* (never longer).

        Parameters
        ----------
        path : numpy.ndarray of int
            A simple legal cell path (linear indices).

        Returns
        -------
        numpy.ndarray of int64
            The improved simple path with the same end cells.
        """
        self.calls += 1
        m = int(path.shape[0])
        if m < 3:
            return np.asarray(path, dtype=np.int64).copy()
        self.pbuf[:m] = path
        w, h, d, ndim = self._dims
        m = _improve(
            self.grid.neighbours,
            self.grid.step_cost,
            w,
            h,
            d,
            ndim,
            self.pbuf,
            m,
            self.window,
            self.radius,
            self.max_passes,
            self.bufs_i,
            self.g,
            self.keys,
            self.nodes,
            self.qbuf,
            self.state,
            self.reads,
        )
        return self.pbuf[:m].copy()


def improve_path(
    grid: GridMap, path: np.ndarray, window: int = 40, radius: int = 6, max_passes: int = 2
) -> np.ndarray:
    """One-shot :meth:`LocalSearch.improve` of *path* (see the module docstring).

    Parameters
    ----------
    grid : GridMap
        The map.
    path : numpy.ndarray of int
        A simple legal cell path (linear indices).
    window, radius, max_passes : int
        As in :class:`LocalSearch`.

    Returns
    -------
    numpy.ndarray of int64
        A simple legal path with the same end cells, never longer than *path*.

    See Also
    --------
    LocalSearch : the same with buffers kept for many paths.
    LocalSearchOptions : how the planners set window, radius and passes.
    """
    return LocalSearch(grid, window, radius, max_passes).improve(np.asarray(path, dtype=np.int64))


@dataclass(frozen=True)
class LocalSearchOptions:
    """Options of the local search that improves a planner's best paths of each iteration.

    The options of every planner with a local search inherit these fields, so
    ``planner("pso-rrt", ls_window=20)`` and ``-o ls_window=20`` on the command line set
    them by the same names for every planner.

    Attributes
    ----------
    local_search : str, default "window"
        ``window`` (the bounded-window search of :class:`LocalSearch`), ``shortcut`` (the
        line-of-sight shortcut of :func:`~dmeda_ctrl.planners.postprocess.shortcut`) or
        ``none``; ``True``/``False`` mean ``window``/``none``.
    ls_window : int, default 40
        Window W of the window search, in path cells (>= 2).
    ls_radius : int, default 6
        Corridor radius r of the window search, in cells (0 to :data:`MAX_RADIUS`).
    ls_passes : int, default 2
        Passes of the window search over the path at most (>= 1).
    ls_ants : int, default 1
        Best paths of each iteration that the local search improves (>= 1): the best ants
        of a colony, the best particles' paths of PSO-RRT.

    Raises
    ------
    ConfigError
        An unknown local search or a value out of the ranges above.

    See Also
    --------
    HeuristicOptions : these fields and the ant planners' heuristic.
    """

    local_search: str = "window"
    ls_window: int = 40
    ls_radius: int = 6
    ls_passes: int = 2
    ls_ants: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "local_search", check_local_search(self.local_search))
        require_int("ls_window", self.ls_window, 2)
        require_int("ls_radius", self.ls_radius, 0)
        if self.ls_radius > MAX_RADIUS:
            raise ConfigError(
                f"ls_radius must be <= {MAX_RADIUS} (a bounded window around the path), got {self.ls_radius}"
            )
        require_int("ls_ants", self.ls_ants, 1)
        require_int("ls_passes", self.ls_passes, 1)


@dataclass(frozen=True)
class HeuristicOptions(LocalSearchOptions):
    """Options of the ant planners' heuristic η, with those of their local search.

    The options of MMAS, DE-MMACO and IACO inherit these fields (and those of
    :class:`LocalSearchOptions`), so the three colonies read the same information unless
    told otherwise.

    Attributes
    ----------
    heuristic : str, default "detour"
        ``detour`` (the octile detour of the step), ``goal`` (octile distance to the goal),
        ``local`` (the paper's 1/d) or the oracle ``cost-to-go`` (alias ``field``; guided by
        an exact whole-map search); see :data:`~dmeda_ctrl.planners.base.HEURISTICS`.
    epsilon : float, default 0.5
        ε of the ``detour`` and oracle heuristics (η = 1/(detour + ε)), > 0.

    Raises
    ------
    ConfigError
        An unknown heuristic (with "did you mean") or ε <= 0.

    See Also
    --------
    LocalSearchOptions : the inherited local-search fields.
    """

    heuristic: str = "detour"
    epsilon: float = 0.5

    def __post_init__(self) -> None:
        require_positive("epsilon", self.epsilon)
        object.__setattr__(self, "heuristic", check_heuristic(self.heuristic))
        super().__post_init__()
