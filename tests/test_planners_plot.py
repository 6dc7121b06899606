"""Path plots (``planners/plot.py``)."""

from __future__ import annotations

import numpy as np

from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map


def test_plot_paths_2d_and_3d(tmp_path):
    from dmeda_ctrl.planners.plot import plot_paths, save_figure

    g = grid_map(np.zeros((6, 6)))
    res = planner("astar").solve(PlanningProblem(g, (0, 0), (5, 5)))
    fig = plot_paths(g, {"A*": res}, (0, 0), (5, 5), smoothed=True)
    assert save_figure(fig, tmp_path / "p.png").stat().st_size > 1000
    g3 = grid_map(np.zeros((3, 6, 6)))
    res3 = planner("astar").solve(PlanningProblem(g3, (0, 0, 0), (5, 5, 2)))
    assert len(plot_paths(g3, {"A*": res3}, (0, 0, 0), (5, 5, 2)).axes) == 2
