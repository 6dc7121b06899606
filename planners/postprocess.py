"""Path post-processing: loop removal, line of sight, shortcutting, rasterisation, lengths.

Line of sight is defined *with the move model*: the segment a→b is rasterised into
``n = max_i |b_i − a_i|`` unit steps (N-D Bresenham/DDA, each step changes every coordinate
by 0 or ±1), and the segment is visible iff every one of those steps is an allowed move
of the grid (free cells, no corner cutting).  Consequences: a shortcut path can always be
turned back into a legal cell path (:func:`rasterize`), and in 2D the grid length of a
rasterised segment equals the octile distance of its ends, so shortcutting never makes
the grid length longer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._numba import njit
from .grid import GridMap

__all__ = [
    "remove_loops",
    "path_length_indices",
    "line_of_sight",
    "shortcut",
    "rasterize",
    "euclidean_length",
    "direction_lookup",
]


def direction_lookup(grid: GridMap) -> np.ndarray:
    """Map the code ``Σ (d_i + 1)·3^i`` of a unit step d (coordinate order) to its direction slot.

    Parameters
    ----------
    grid : GridMap
        The map.

    Returns
    -------
    np.ndarray
        ``(3**ndim,)`` array: code -> slot (-1 for the zero step).
    """
    lookup = np.full(3**grid.ndim, -1, dtype=np.int64)
    for k, d in enumerate(grid.dirs):
        code = sum((int(v) + 1) * 3**i for i, v in enumerate(d))
        lookup[code] = k
    return lookup


@njit(cache=True, inline="always")
def _coords(i, w, h, ndim, out):
    out[0] = i % w
    if ndim == 2:
        out[1] = i // w
        out[2] = 0
    else:
        out[1] = (i // w) % h
        out[2] = i // (w * h)


@njit(cache=True, inline="always")
def _round_off(d, t, n):
    if d >= 0:
        return (2 * d * t + n) // (2 * n)
    return -((2 * (-d) * t + n) // (2 * n))


@njit(cache=True)
def _segment(nbr, lookup, w, h, ndim, a, b, out, pos):
    """Walk the rasterised segment a->b; write cells (excluding a) to out[pos:] if out given.

    Returns the number of cells written (>= 0) or -1 if a step is not an allowed move.
    """
    ca = np.empty(3, np.int64)
    cb = np.empty(3, np.int64)
    _coords(a, w, h, ndim, ca)
    _coords(b, w, h, ndim, cb)
    n = 0
    for i in range(ndim):
        di = abs(cb[i] - ca[i])
        if di > n:
            n = di
    prev = np.zeros(3, np.int64)
    cur = a
    for t in range(1, n + 1):
        code = 0
        mult = 1
        for i in range(ndim):
            o = _round_off(cb[i] - ca[i], t, n)
            code += (o - prev[i] + 1) * mult
            prev[i] = o
            mult *= 3
        k = lookup[code]
        if k < 0:
            return -1
        nb = nbr[cur, k]
        if nb < 0:
            return -1
        cur = nb
        if out.shape[0] > 0:
            out[pos + t - 1] = cur
    return n


@njit(cache=True)
def _shortcut(nbr, lookup, w, h, ndim, path, lookahead):
    m = path.shape[0]
    keep = np.empty(m, np.int64)
    dummy = np.empty(0, np.int64)
    count = 0
    i = 0
    keep[count] = i
    count += 1
    while i < m - 1:
        best = i + 1
        fails = 0
        j = i + 2
        while j < m and fails <= lookahead:
            if _segment(nbr, lookup, w, h, ndim, path[i], path[j], dummy, 0) >= 0:
                best = j
                fails = 0
            else:
                fails += 1
            j += 1
        keep[count] = best
        count += 1
        i = best
    out = np.empty(count, np.int64)
    for c in range(count):
        out[c] = path[keep[c]]
    return out


@njit(cache=True)
def _rasterize(nbr, lookup, w, h, ndim, way, total):
    out = np.empty(total + 1, np.int64)
    out[0] = way[0]
    pos = 1
    for s in range(way.shape[0] - 1):
        got = _segment(nbr, lookup, w, h, ndim, way[s], way[s + 1], out, pos)
        if got < 0:
            return out[:0]
        pos += got
    return out[:pos]


def _dims(grid: GridMap) -> tuple[int, int, int]:
    return int(grid.size[0]), int(grid.size[1]), grid.ndim


def remove_loops(path: Sequence[int] | np.ndarray) -> np.ndarray:
    """Cut every cycle out of a linear-index path (keep the first visit, jump to the last).

    For each cell, the part of the path between its first and last occurrence is removed,
    so the result visits no cell twice and stays a chain of the original moves.

    Parameters
    ----------
    path : Sequence[int] | np.ndarray
        Linear-index cell path.

    Returns
    -------
    np.ndarray
        A new ``int64`` array with the same end cells and no cell twice.
    """
    arr = np.asarray(path, dtype=np.int64)
    last = {int(c): i for i, c in enumerate(arr)}
    out: list[int] = []
    i = 0
    while i < arr.size:
        c = int(arr[i])
        out.append(c)
        i = last[c] + 1
    return np.array(out, dtype=np.int64)


def path_length_indices(grid: GridMap, path: Sequence[int] | np.ndarray) -> float:
    """Sum of the Euclidean step lengths of a linear-index path (steps assumed legal).

    Parameters
    ----------
    grid : GridMap
        The map.
    path : Sequence[int] | np.ndarray
        Linear-index cell path.

    Returns
    -------
    float
        Total Euclidean length of the steps.
    """
    arr = np.asarray(path, dtype=np.int64)
    if arr.size < 2:
        return 0.0
    coords = np.stack(np.unravel_index(arr, grid.shape), axis=1)
    steps = np.diff(coords, axis=0)
    return float(np.sqrt((steps**2).sum(axis=1)).sum())


def line_of_sight(grid: GridMap, a: Sequence[int], b: Sequence[int]) -> bool:
    """Whether the rasterised segment between cells *a* and *b* is a legal chain of moves.

    Parameters
    ----------
    grid : GridMap
        The map.
    a : Sequence[int]
        First cell (x, y[, z]).
    b : Sequence[int]
        Second cell (x, y[, z]).

    Returns
    -------
    bool
        True when both cells are free and the rasterised segment is a chain of allowed
        moves (so it cuts no obstacle corner).
    """
    if not (grid.is_free(a) and grid.is_free(b)):
        return False
    w, h, nd = _dims(grid)
    return (
        _segment(
            grid.neighbours,
            direction_lookup(grid),
            w,
            h,
            nd,
            grid.index(a),
            grid.index(b),
            np.empty(0, np.int64),
            0,
        )
        >= 0
    )


def shortcut(grid: GridMap, path: Sequence[int] | np.ndarray, lookahead: int = 12) -> np.ndarray:
    """Greedy line-of-sight shortcut of a linear-index path; returns the kept waypoints.

    From the current waypoint the scan moves forward along the path and keeps the farthest
    visible cell, giving up after *lookahead* consecutive invisible cells.

    Parameters
    ----------
    grid : GridMap
        The map.
    path : Sequence[int] | np.ndarray
        Linear-index cell path.
    lookahead : int
        Invisible cells tolerated before the scan stops.

    Returns
    -------
    np.ndarray
        Linear indices of the kept waypoints.
    """
    arr = np.asarray(path, dtype=np.int64)
    if arr.size <= 2:
        return arr.copy()
    w, h, nd = _dims(grid)
    return _shortcut(grid.neighbours, direction_lookup(grid), w, h, nd, arr, int(lookahead))


def rasterize(grid: GridMap, waypoints: Sequence[int] | np.ndarray) -> np.ndarray | None:
    """Cell path (linear indices) through *waypoints* along rasterised segments; ``None`` if blocked.

    Parameters
    ----------
    grid : GridMap
        The map.
    waypoints : Sequence[int] | np.ndarray
        Linear indices of the waypoints.

    Returns
    -------
    np.ndarray | None
        The cell path, or None if a segment is blocked.
    """
    way = np.asarray(waypoints, dtype=np.int64)
    if way.size == 0:
        return None
    coords = np.stack(np.unravel_index(way, grid.shape), axis=1)
    total = int(np.abs(np.diff(coords, axis=0)).max(axis=1).sum()) if way.size > 1 else 0
    w, h, nd = _dims(grid)
    out = _rasterize(grid.neighbours, direction_lookup(grid), w, h, nd, way, total)
    return out if out.size else None


def euclidean_length(cells: Sequence[Sequence[float]]) -> float:
    """Polyline length of a sequence of points.

    Parameters
    ----------
    cells : Sequence[Sequence[float]]
        Points.

    Returns
    -------
    float
        Sum of the distances between consecutive points (0 for fewer than two).
    """
    return float(sum(math.dist(a, b) for a, b in zip(cells[:-1], cells[1:])))
