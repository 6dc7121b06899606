"""planners/iaco.py: the IACO baseline finds the optimum around a wall, spends its walk budget
exactly, keeps its evaporation rate in bounds, and refuses bad options."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import PlanningProblem, Termination, planner
from dmeda_ctrl.planners.grid import grid_map


def _wall() -> PlanningProblem:
    """A 9 x 9 map with a wall across its middle column, open at both ends."""
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[1:8, 4] = True
    return PlanningProblem(grid_map(blocked), (0, 4), (8, 4))


def test_iaco_finds_the_astar_optimum_around_a_wall():
    problem = _wall()
    optimum = astar_search(problem.grid, problem.start_index, problem.goal_index).length
    result = planner("iaco").solve(problem, seed=0)
    assert result.found and problem.grid.is_valid_path(result.path)
    assert result.length == pytest.approx(optimum, abs=1e-12)
    assert (
        0.1 <= result.info["final_rho"] <= 0.5 and 0.1 <= result.info["mean_rho"] <= 0.5
    )  # [rho_min, rho_max]


def test_the_walk_budget_is_met_exactly():
    """52 walks of 7-ant iterations: seven full iterations, then 3 walks."""
    result = planner("iaco", n_ants=7, termination=Termination(max_evaluations=52)).solve(_wall(), seed=0)
    assert result.info["walks"] == 52
    assert result.info["history_walks"] == [7, 14, 21, 28, 35, 42, 49, 52]


def test_without_decay_the_evaporation_rate_stays_at_rho_max():
    result = planner("iaco", rho_decay=1.0, rho_max=0.3, rho_min=0.1).solve(_wall(), seed=1)
    assert result.info["final_rho"] == 0.3 and result.info["mean_rho"] == pytest.approx(0.3, abs=1e-15)


def test_same_seed_same_path():
    a, b = (planner("iaco").solve(_wall(), seed=5) for _ in range(2))
    assert a.path == b.path and a.info["trace_best"] == b.info["trace_best"]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"q0": 1.0}, r"q0 must be in \[0.0, 1.0\), got 1.0"),
        ({"rho_min": 0.6}, r"rho_min must be in \(0.0, 0.5\], got 0.6"),
        ({"tau_floor": 0}, r"tau_floor must be in \(0.0, 1.0\], got 0"),
        ({"n_ants": 0}, "n_ants must be an integer >= 1, got 0"),
        ({"rho_decay": 1.5}, r"rho_decay must be in \(0.0, 1.0\], got 1.5"),
        ({"local_search": "windw"}, "did you mean 'window'"),
    ],
)
def test_bad_options(options, message):
    with pytest.raises(ConfigError, match=message):
        planner("iaco", **options)
