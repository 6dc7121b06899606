"""Path post-processing (``planners/postprocess.py``): loops, line of sight, shortcuts."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.postprocess import line_of_sight, rasterize, remove_loops, shortcut


def test_remove_loops():
    assert remove_loops([1, 2, 3, 2, 4, 5, 4, 6]).tolist() == [1, 2, 4, 6]
    assert remove_loops([7]).tolist() == [7]


def test_line_of_sight_follows_move_model():
    g = grid_map(np.array([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]]))
    assert line_of_sight(g, (0, 0), (3, 0))
    assert not line_of_sight(g, (0, 0), (2, 2))  # passes the blocked cell (1,1)
    # the diagonal (0,0)->(1,1) is blocked; (2,0)->(3,1) is legal
    assert not line_of_sight(g, (0, 0), (1, 1))
    assert line_of_sight(g, (2, 0), (3, 1))


def test_shortcut_and_rasterize_never_lengthen_2d_paths():
    rng = np.random.default_rng(0)
    solved = 0
    for k in range(10):
        blocked = rng.random((15, 15)) < 0.2
        blocked[0, 0] = blocked[-1, -1] = False
        g = grid_map(blocked)
        problem = PlanningProblem(g, (0, 0), (14, 14))
        res = planner("mmas", heuristic="local").solve(problem, seed=k)
        # a map is skipped only when it is disconnected (A* decides), never because MMAS failed
        assert res.found == planner("astar").solve(problem, seed=0).found, k
        if not res.found:
            continue
        solved += 1
        idx = g.indices(res.path)
        way = shortcut(g, idx)
        cells = rasterize(g, way)
        assert cells is not None
        assert g.is_valid_path(g.cells(cells))
        assert g.path_length(g.cells(cells)) <= res.length + 1e-9
        # each shortcut segment's grid length is the octile distance of its ends
        wc = g.cells(way)
        assert g.path_length(g.cells(cells)) == pytest.approx(
            sum(octile_distance(a, b) for a, b in zip(wc[:-1], wc[1:]))
        )
    assert solved >= 8  # the property was checked on most of the maps (9 of 10 are connected)


# --- Colony.improve's guard (if cells is None) ---
def test_a_shortcut_of_any_legal_walk_rasterises():
    """The invariant behind ``Colony.improve``'s guard ``if cells is None: return length``:
    the shortcut of a legal cell path keeps only waypoints it saw by line of sight, so the
    segments always rasterise.  Random legal walks (what an ant leaves, loops included) on
    random 2-D and 3-D maps, three look-aheads: never None, and the result is a legal path
    between the same ends.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.postprocess import rasterize, shortcut

    rng = np.random.default_rng(5)
    checked = 0
    for trial in range(90):
        shape = (
            (int(rng.integers(3, 8)),) * 3
            if trial % 3 == 0
            else tuple(int(v) for v in rng.integers(5, 30, 2))
        )
        grid = grid_map(rng.random(shape) < rng.uniform(0.05, 0.4))
        free = np.flatnonzero(~grid.blocked.reshape(-1))
        if free.size < 2:
            continue
        for _ in range(5):
            path = [int(rng.choice(free))]
            for _ in range(int(rng.integers(2, 80))):
                nb = grid.neighbours[path[-1]]
                nb = nb[nb >= 0]
                if nb.size == 0:
                    break
                path.append(int(rng.choice(nb)))
            if len(path) < 2:
                continue
            for lookahead in (1, 3, 12):
                cells = rasterize(grid, shortcut(grid, np.array(path), lookahead))
                assert cells is not None
                assert cells[0] == path[0] and cells[-1] == path[-1]
                steps = [set(grid.neighbours[a][grid.neighbours[a] >= 0].tolist()) for a in cells[:-1]]
                assert all(b in s for b, s in zip(cells[1:], steps))
                checked += 1
    assert checked > 1000
