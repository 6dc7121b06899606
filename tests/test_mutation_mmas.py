"""MMAS (``planners/mmas.py``): the default run by hand, failed and oracle-unreachable runs,
the last walks of a budget and the local search of the iteration's best ants.

Written for the mutation run of ``planners/mmas.py`` (issue 17), against the survivors of
the existing MMAS tests.  References are computed here, not by the planner: on a 1 x 12
corridor the only path has length L = 11 (also its octile bound), so the pheromone starts
at τ0 = Q/(ρ L) = τ_max, on-path entries stay at τ_max and every other entry evaporates to
(1 − ρ)^k τ0 (floored at τ_max/a) k iterations after the last (re-)initialisation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.mmas import MMASOptions, MMASPlanner, mmas_iteration, new_colony


def _corridor(n: int = 12) -> PlanningProblem:
    """A 1 x n corridor: the only path is the n − 1 steps to the right."""
    return PlanningProblem(grid_map(np.zeros((1, n), dtype=bool)), (0, 0), (n - 1, 0))


def _on_path(problem: PlanningProblem, shape: tuple[int, ...]) -> np.ndarray:
    """Mask of the corridor path's edges (cell s, direction "right") in the pheromone."""
    right = int(np.flatnonzero((problem.grid.dirs == [1, 0]).all(axis=1))[0])
    on = np.zeros(shape, dtype=bool)
    on[np.arange(problem.grid.n_cells - 1), right] = True
    return on


def _split() -> PlanningProblem:
    """A 9 x 9 map split by a full wall: the goal cannot be reached."""
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[:, 4] = True
    return PlanningProblem(grid_map(blocked), (0, 0), (8, 8))


# --------------------------------------------------------------------------- defaults
def test_default_mmas_run_on_a_corridor_by_hand():
    """``planner("mmas")`` as shipped (10 ants, ρ = 0.2, Q = 1, re-initialisation after 10
    and a stop after 12 stagnant iterations): iteration 1 finds L = 11, iterations 2..13 do
    not improve, τ is reset to τ0 at the end of iteration 11 (10 stagnant ones), evaporates
    in 12 and 13, and the run stops after 13 iterations = 130 walks.  Exact to 1e-12."""
    problem = _corridor()
    res = planner("mmas").solve(problem, seed=0)
    assert res.found and res.length == pytest.approx(11.0, abs=1e-12)
    assert res.iterations == 13 and res.history == [11.0] * 13
    assert res.info["walks"] == 130 and res.info["history_walks"] == list(range(10, 131, 10))
    tau0 = 1.0 / (0.2 * 11.0)
    on = _on_path(problem, res.pheromone.shape)
    np.testing.assert_allclose(res.pheromone[on], tau0, rtol=1e-12)
    np.testing.assert_allclose(res.pheromone[~on], 0.8**2 * tau0, rtol=1e-12)


def test_default_tau_ratio_floors_the_off_path_pheromone_at_tau_max_over_50():
    """Without re-initialisation the off-path entries fall as 0.8^k τ0 until they meet the
    floor τ_max/a of the default a = 50 (0.8^17 = 0.0225 > 1/50 > 0.8^18 = 0.0180): after 17
    iterations they are still above it, after 18 and 25 exactly on it (1e-12)."""
    problem = _corridor()
    tau0 = 1.0 / (0.2 * 11.0)
    for iterations, want in ((17, 0.8**17 * tau0), (18, tau0 / 50.0), (25, tau0 / 50.0)):
        res = planner(
            "mmas",
            reinit_after=1000,
            local_search="none",
            termination={"max_iterations": iterations, "stagnation": None},
        ).solve(problem, seed=1)
        on = _on_path(problem, res.pheromone.shape)
        np.testing.assert_allclose(res.pheromone[on], tau0, rtol=1e-12)
        np.testing.assert_allclose(res.pheromone[~on], want, rtol=1e-12)


def test_default_local_search_window_is_the_documented_one():
    """The documented window search: segments of at most W = 40 cells, corridor radius 6
    (docs, "Heuristics": 40 cells, Chebyshev distance 6)."""
    o = MMASOptions()
    assert (o.ls_window, o.ls_radius) == (40, 6)
    assert MMASPlanner(o).options == o


# --------------------------------------------------------------------------- failures
def test_unreachable_goal_stops_after_the_first_failed_iteration():
    """A failed iteration (every ant fails: the goal is cut off) ends the run at once with
    no history, no info and the untouched initial pheromone τ0 = Q/(ρ h) (h = octile
    distance start–goal), however many iterations the termination allows."""
    problem = _split()
    p = planner(
        "mmas",
        n_ants=3,
        q=1.5,
        local_search="none",
        termination={"max_iterations": 10, "stagnation": None},
    )
    res = p.solve(problem, seed=0)
    assert res.found is False and res.path == [] and math.isinf(res.length)
    assert res.iterations == 1 and res.history == [] and res.info == {}
    tau0 = 1.5 / (0.2 * octile_distance((0, 0), (8, 8)))
    np.testing.assert_allclose(res.pheromone, tau0, rtol=1e-12)


def test_oracle_unreachable_goal_returns_before_any_walk():
    """With the oracle heuristic the exact cost-to-go shows the goal unreachable before the
    first walk: zero iterations, empty path, the initial pheromone (walks would have been
    counted: a walked-and-failed run reports one iteration, see above)."""
    problem = _split()
    p = planner("mmas", heuristic="cost-to-go", n_ants=3, termination={"max_iterations": 10})
    res = p.solve(problem, seed=0)
    assert res.found is False and res.path == [] and math.isinf(res.length)
    assert res.iterations == 0 and res.history == [] and res.info == {}
    tau0 = 1.0 / (0.2 * octile_distance((0, 0), (8, 8)))
    np.testing.assert_allclose(res.pheromone, tau0, rtol=1e-12)


# --------------------------------------------------------------------------- budget
@pytest.mark.parametrize(
    "n_ants, budget, walks",
    [(3, 7, [3, 6, 7]), (1, 3, [1, 2, 3]), (4, 4, [4])],
)
def test_walk_budget_sends_a_last_batch_of_one_walk(n_ants, budget, walks):
    """The last iteration sends exactly the walks that remain, also a single one (and
    ``n_ants = 1`` walks one ant per iteration); the iteration cap is never the reason."""
    p = planner(
        "mmas",
        n_ants=n_ants,
        local_search="none",
        termination={"max_evaluations": budget, "max_iterations": 10, "stagnation": None},
    )
    res = p.solve(_corridor(), seed=2)
    assert res.info["walks"] == budget and res.info["history_walks"] == walks
    assert res.info["trace_walks"] == walks and res.iterations == len(walks)
    assert res.length == pytest.approx(11.0, abs=1e-12)


# --------------------------------------------------------------------------- local search
def _random_problem(seed: int, n: int, density: float) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    blocked = rng.random((n, n)) < density
    blocked[0, 0] = blocked[n - 1, n - 1] = False
    return PlanningProblem(grid_map(blocked), (0, 0), (n - 1, n - 1))


@pytest.mark.parametrize("ls_ants, change", [(1, {}), (2, {"ls_ants": 2})])
def test_iteration_improves_exactly_its_ls_ants_best_walks(ls_ants, change):
    """One iteration with the window search against a twin colony that only walks (same
    seed, so the same walks): the ``ls_ants`` shortest walks (by default only the
    iteration's best one) may only get shorter, never below the A* optimum, the other walks
    keep their lengths, the result is the minimum after the search, and on these maps the
    search does shorten the walks it improves (weak heuristic, no greed: detours of 55-95
    against optima near 30)."""
    o = MMASOptions(n_ants=6, q0=0.0, beta=0.5, local_search="window", **change)
    params = (o.alpha, o.beta, o.rho, o.q0)
    shortened = 0
    for seed in (1, 2, 3):
        problem = _random_problem(seed, 20, 0.2)
        optimum = astar_search(problem.grid, problem.start_index, problem.goal_index).length
        assert math.isfinite(optimum)
        colony = new_colony(problem, o, 6, o.rho, None)
        twin = new_colony(problem, o, 6, o.rho, None)
        got = mmas_iteration(colony, 6, params, o, np.random.default_rng(seed))
        assert twin.walk(6, o.alpha, o.beta, o.q0, np.random.default_rng(seed)) >= 0
        raw = twin.lengths[:6].copy()
        after = colony.lengths[:6]
        best = np.argsort(raw, kind="stable")[:ls_ants]
        rest = np.setdiff1d(np.arange(6), best)
        np.testing.assert_array_equal(after[rest], raw[rest])
        assert np.all(after[best] <= raw[best] + 1e-12)
        assert np.all(after >= optimum - 1e-9)
        assert got == float(after.min()) <= float(raw.min()) + 1e-12
        assert colony.best_length == pytest.approx(got, abs=1e-12)
        shortened += int(np.sum(after[best] < raw[best] - 1e-9))
    assert shortened > 0


# --------------------------------------------------------------------------- stagnation_tol
def _stop_with_tol(history: list[float], stagnation: int, tol: float, max_iterations: int) -> int:
    """Iterations a run must last: the first with *stagnation* consecutive iterations in which
    the best length has not improved by more than *tol* on the best at the last counted
    improvement (the :class:`~dmeda_ctrl.termination.Termination` rule), else the cap."""
    anchor, since = history[0], 0
    for it in range(1, len(history)):
        if anchor - history[it] > max(tol, 1e-12):
            anchor, since = history[it], 0
        else:
            since += 1
        if since >= stagnation:
            return it + 1
    return max_iterations


def test_stagnation_counts_only_improvements_larger_than_stagnation_tol():
    """``Termination.stagnation_tol`` = 1 cell: sub-cell improvements (a diagonal shortcut
    saves 2 − √2 ≈ 0.59) no longer reset the stagnation counter, so the run's length is
    the one recounted from its history with that threshold, and in some of these runs it
    stops earlier than the recount without a threshold (the case that tells them apart)."""
    earlier = 0
    for seed in (0, 1, 2, 3):
        rng = np.random.default_rng(seed)
        blocked = rng.random((18, 18)) < 0.25
        blocked[0, 0] = blocked[17, 17] = False
        problem = PlanningProblem(grid_map(blocked), (0, 0), (17, 17))
        term = {"max_iterations": 60, "stagnation": 3, "stagnation_tol": 1.0}
        o = {"n_ants": 3, "local_search": "none", "q0": 0.2, "beta": 1.0}
        res = planner("mmas", termination=term, **o).solve(problem, seed=seed)
        assert res.found
        h = res.history
        assert len(h) == res.iterations == _stop_with_tol(h, 3, 1.0, 60), seed
        free = planner("mmas", termination={**term, "stagnation_tol": 0.0}, **o).solve(problem, seed=seed)
        assert free.history[: len(h)] == h  # same walks: the threshold only moves the stop
        earlier += len(h) < len(free.history)
    assert earlier > 0
