"""planners/psorrt.py: the PSO-tuned RRT baseline — a valid path, the tuned parameters inside
their boxes, the exact RRT-run budget, bad options."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import PlanningProblem, Termination, planner
from dmeda_ctrl.planners.grid import grid_map


def _wall() -> PlanningProblem:
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[1:8, 4] = True
    return PlanningProblem(grid_map(blocked), (0, 4), (8, 4))


def test_a_valid_path_no_shorter_than_the_optimum_and_tuned_inside_the_boxes():
    problem = _wall()
    optimum = astar_search(problem.grid, problem.start_index, problem.goal_index).length
    result = planner("pso-rrt", goal_bias_range=(0.1, 0.3), step_range=(2.0, 4.0)).solve(problem, seed=0)
    assert result.found and problem.grid.is_valid_path(result.path)
    assert result.length >= optimum - 1e-12
    assert result.length == pytest.approx(problem.grid.path_length(result.path), abs=1e-12)
    assert 0.1 <= result.info["goal_bias"] <= 0.3 and 2.0 <= result.info["step"] <= 4.0


def test_the_rrt_run_budget_is_met_exactly_and_runs_repeat():
    """10 RRT runs of 4 particles: two PSO iterations, then 2 runs."""
    make = planner("pso-rrt", particles=4, termination=Termination(max_evaluations=10))
    a, b = make.solve(_wall(), seed=3), make.solve(_wall(), seed=3)
    assert a.info["rrt_runs"] == a.info["walks"] == 10 and a.info["history_walks"] == [4, 8, 10]
    assert a.path == b.path and a.info["goal_bias"] == b.info["goal_bias"]


def test_an_unreachable_goal_is_not_found_not_an_error():
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[:, 4] = True
    result = planner("pso-rrt", max_samples=200).solve(
        PlanningProblem(grid_map(blocked), (0, 0), (8, 8)), seed=0
    )
    assert not result.found and len(result.path) == 0


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"heuristic": "detour"}, r"PSO-RRT has no heuristic option \(use 'none'\), got 'detour'"),
        ({"goal_bias_range": (0.5, 0.2)}, r"goal_bias_range\[1\] must be in \[0.5, 1.0\], got 0.2"),
        ({"step_range": (0, 2)}, r"step_range\[0\] must be > 0, got 0.0"),
        ({"particles": 0}, "particles must be an integer >= 1, got 0"),
        ({"w": -1}, "w must be >= 0, got -1"),
    ],
)
def test_bad_options(options, message):
    with pytest.raises(ConfigError, match=message):
        planner("pso-rrt", **options)
