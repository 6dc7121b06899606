"""Replanning (``planners/replanning.py``)."""

from __future__ import annotations

import numpy as np

from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map


def test_replanning_success_and_determinism():
    from dmeda_ctrl.planners.replanning import replan_dynamic, step_cells

    assert set(step_cells((0, 0), (1, 1))) == {(1, 1), (1, 0), (0, 1)}
    rng = np.random.default_rng(2)
    blocked = rng.random((15, 15)) < 0.15
    blocked[0, 0] = blocked[-1, -1] = False
    g = grid_map(blocked)
    for algo in ("astar", "de-mmaco", "mmas"):
        a = replan_dynamic(g, (0, 0), (14, 14), algorithm=algo, n_obstacles=8, seed=3)
        b = replan_dynamic(g, (0, 0), (14, 14), algorithm=algo, n_obstacles=8, seed=3)
        assert a.path == b.path and a.replans == b.replans
        assert a.success and a.path[-1] == (14, 14)
        assert g.is_valid_path(a.path)
        assert a.length >= planner("astar").solve(PlanningProblem(g, (0, 0), (14, 14))).length - 1e-9
