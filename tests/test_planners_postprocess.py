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
