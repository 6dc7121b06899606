"""Ant-walk heuristics (``planners/antwalk.py``, ``heuristic_log_eta``): exact tables on tiny grids.

The geometric tables (``local``, ``goal``, ``detour``) are recomputed here from the cell
coordinates, and the cost-to-go oracle's from an independent Dijkstra over the neighbour
table, cell by cell and direction by direction: impossible moves are -inf and nothing else
is infinite or NaN, and the oracle clamps the rounding of negative detours.  Found by
mutation testing.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from dmeda_ctrl.planners.antwalk import heuristic_log_eta
from dmeda_ctrl.planners.grid import grid_map, octile_distance


def _cells(shape):
    """(linear index, cell in (x, y[, z]) order) for a blocked array of *shape* ((H, W) or (D, H, W))."""
    ranges = [range(n) for n in shape[::-1]]  # x fastest
    for i, rev in enumerate(itertools.product(*ranges[::-1])):
        yield i, tuple(rev[::-1])


def _geometric(shape, goal_cell, mode, eps):
    dims = shape[::-1]  # (W, H[, D])
    dirs = list(itertools.product((-1, 0, 1), repeat=len(dims)))
    dirs = [d[::-1] for d in dirs if any(d)]
    out = np.empty((math.prod(shape), len(dirs)))
    for i, c in _cells(shape):
        hi = octile_distance(c, goal_cell)
        for k, d in enumerate(dirs):
            j = tuple(a + b for a, b in zip(c, d))
            if any(not 0 <= a < n for a, n in zip(j, dims)):
                out[i, k] = -np.inf
                continue
            step, hj = math.sqrt(sum(a * a for a in d)), octile_distance(j, goal_cell)
            out[i, k] = -math.log(
                {"local": step, "goal": step + hj, "detour": max(step + hj - hi, 0.0) + eps}[mode]
            )
    return out


@pytest.mark.parametrize("shape", [(3, 4), (2, 3, 4)])
@pytest.mark.parametrize("mode", ["local", "goal", "detour"])
def test_geometric_heuristics_by_hand(shape, mode):
    """Every entry of the geometric tables on a W != H (!= D) grid, obstacles ignored (1e-12).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    blocked = np.zeros(shape, dtype=bool)
    blocked.flat[5] = True  # not read by the geometric heuristics
    grid = grid_map(blocked)
    goal_cell = (1, 2) if len(shape) == 2 else (1, 2, 1)
    goal = grid.index(goal_cell)
    assert np.array_equal(np.asarray(grid.dirs), np.array(list(_dirs(len(shape)))))
    log_eta, field, reads = heuristic_log_eta(grid, goal, mode, epsilon=0.25)
    want = _geometric(shape, goal_cell, mode, 0.25)
    assert field is None and reads.shape == (grid.n_cells,) and not reads.any()
    assert np.array_equal(np.isinf(log_eta), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(log_eta[finite], want[finite], rtol=0, atol=1e-12)


def _dirs(ndim):
    for d in itertools.product((-1, 0, 1), repeat=ndim):
        if any(d):
            yield d[::-1]


def _dijkstra(grid, goal):
    """Independent cost-to-go: Dijkstra over the neighbour table (moves are symmetric)."""
    dist = np.full(grid.n_cells, np.inf)
    dist[goal] = 0.0
    todo = [(0.0, goal)]
    while todo:
        d, i = heapq.heappop(todo)
        if d > dist[i]:
            continue
        for k, j in enumerate(grid.neighbours[i]):
            if j >= 0 and d + grid.step_cost[k] < dist[j]:
                dist[j] = d + grid.step_cost[k]
                heapq.heappush(todo, (dist[j], int(j)))
    return dist


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4)])
def test_oracle_detour_heuristic_by_hand(shape):
    """cost-to-go oracle: log 1/(max(d + h_j - h_i, 0) + eps) with h from Dijkstra; -inf on
    blocked moves and on cells that cannot reach the goal; reads = the reachable cells.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    blocked = np.zeros(shape, dtype=bool)
    if len(shape) == 2:
        blocked[1, :] = True
        blocked[1, 3] = False  # a gap: detours around the wall
        blocked[2, 0:2] = True  # walls off the corner cell (x=0, y=3)
        blocked[3, 1] = True
        goal = grid_map(blocked).index((4, 0))
    else:
        blocked[:, 1, 0:3] = True  # a wall with a gap at x = 3
        goal = grid_map(blocked).index((0, 0, 1))
    grid = grid_map(blocked)
    log_eta, field, reads = heuristic_log_eta(grid, goal, "field", epsilon=0.3)
    h = _dijkstra(grid, goal)
    np.testing.assert_allclose(field, h, rtol=0, atol=1e-12)
    assert np.array_equal(reads, np.isfinite(h))
    if len(shape) == 2:
        assert np.isinf(h[grid.index((0, 3))]) and np.isfinite(h).sum() < grid.n_cells - 1
    want = np.full(grid.neighbours.shape, -np.inf)
    for i, k in np.ndindex(*want.shape):
        j = grid.neighbours[i, k]
        if j >= 0 and np.isfinite(h[i]) and np.isfinite(h[j]):
            want[i, k] = -math.log(max(grid.step_cost[k] + h[j] - h[i], 0.0) + 0.3)
    assert np.array_equal(np.isinf(log_eta), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(log_eta[finite], want[finite], rtol=0, atol=1e-12)
    assert (log_eta[finite] <= -math.log(0.3) + 1e-12).all()
    assert np.isclose(log_eta[finite].max(), -math.log(0.3))  # steps that lose no ground


# --- heuristic kernels (mutants #0-86) ---
def _impossible_geometric(grid):
    """Moves that leave the box, from the cell coordinates (the obstacles are not read)."""
    dims = np.array(grid.shape[::-1])  # (W, H[, D])
    want = np.zeros(grid.neighbours.shape, dtype=bool)
    for i, c in _cells(grid.shape):
        for k, d in enumerate(np.asarray(grid.dirs)):
            j = np.array(c) + d
            want[i, k] = bool(((j < 0) | (j >= dims)).any())
    return want


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4)])
@pytest.mark.parametrize("mode", ["local", "goal", "detour", "cost-to-go"])
def test_impossible_moves_are_minus_infinity_and_nothing_else_is_infinite_or_nan(shape, mode):
    """An impossible move has log η = -inf exactly (η = 0: the roulette never takes it), never
    +inf or NaN; every other entry is finite.  Geometric: off-map moves; oracle: blocked moves
    and moves from or into cells that cannot reach the goal (independent Dijkstra).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    blocked = np.zeros(shape, dtype=bool)
    blocked.flat[[3, 7, 8]] = True
    grid = grid_map(blocked)
    goal = grid.n_cells - 1
    log_eta = heuristic_log_eta(grid, goal, mode, epsilon=0.2)[0]
    if mode == "cost-to-go":
        h = _dijkstra(grid, goal)
        assert np.isinf(h).sum() >= 3  # the blocked cells at least
        nbr = grid.neighbours
        impossible = (nbr < 0) | ~np.isfinite(h)[:, None] | ~np.isfinite(h[np.maximum(nbr, 0)])
    else:
        impossible = _impossible_geometric(grid)
    assert impossible.any() and not impossible.all()
    assert np.array_equal(log_eta == -np.inf, impossible)
    assert np.isfinite(log_eta[~impossible]).all()


@pytest.mark.parametrize("shape", [(40, 50), (8, 9, 10)])
def test_oracle_clamps_the_rounding_of_negative_detours(shape):
    """On open maps the float cost-to-go rounds some detours d + h_j - h_i to about -1e-14
    (equal-length routes summed in another order).  The documented max(., 0) clamp makes
    log η <= -log eps hold exactly (no tolerance), with equality on those steps; every entry
    matches an independent Dijkstra to 1e-12.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    grid = grid_map(np.zeros(shape, dtype=bool))
    eps = 0.3
    log_eta, field, _ = heuristic_log_eta(grid, 0, "field", epsilon=eps)
    nbr = grid.neighbours
    i, k = np.nonzero(nbr >= 0)
    j = nbr[i, k]
    detour = grid.step_cost[k] + field[j] - field[i]
    assert (detour < 0).any() and detour.min() > -1e-12  # the premise: rounding, not a bug
    assert (log_eta[i, k] <= -math.log(eps)).all()
    assert (log_eta[i, k][detour <= 0] == -math.log(eps)).all()
    h = _dijkstra(grid, 0)
    want = [-math.log(max(grid.step_cost[b] + h[c] - h[a], 0.0) + eps) for a, b, c in zip(i, k, j)]
    np.testing.assert_allclose(log_eta[i, k], want, rtol=0, atol=1e-12)
    assert (log_eta[nbr < 0] == -np.inf).all()
