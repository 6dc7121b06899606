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
from types import SimpleNamespace

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.localsearch import MAX_RADIUS
from dmeda_ctrl.planners.mmas import (
    MMASOptions,
    MMASPlanner,
    check_window,
    mmas_episode,
    mmas_iteration,
    new_colony,
)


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
    in 12 and 13, and the run stops after 13 iterations = 130 walks.  Exact to 1e-12.

    Written against a mutation-run survivor of planners/mmas.py.
    """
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
    iterations they are still above it, after 18 and 25 exactly on it (1e-12).

    Written against a mutation-run survivor of planners/mmas.py.
    """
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
    (docs, "Heuristics": 40 cells, Chebyshev distance 6).

    Written against a mutation-run survivor of planners/mmas.py.
    """
    o = MMASOptions()
    assert (o.ls_window, o.ls_radius) == (40, 6)
    assert MMASPlanner(o).options == o


# --------------------------------------------------------------------------- failures
def test_unreachable_goal_stops_after_the_first_failed_iteration():
    """A failed iteration (every ant fails: the goal is cut off) ends the run at once with
    no history, no info and the untouched initial pheromone τ0 = Q/(ρ h) (h = octile
    distance start–goal), however many iterations the termination allows.

    Written against a mutation-run survivor of planners/mmas.py.
    """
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
    counted: a walked-and-failed run reports one iteration, see above).

    Written against a mutation-run survivor of planners/mmas.py.
    """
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
    ``n_ants = 1`` walks one ant per iteration); the iteration cap is never the reason.

    Written against a mutation-run survivor of planners/mmas.py.
    """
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
    against optima near 30).

    Written against a mutation-run survivor of planners/mmas.py.
    """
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
    improvement (the :class:`~dmeda_ctrl.terminations.Termination` rule), else the cap."""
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
    stops earlier than the recount without a threshold (the case that tells them apart).

    Written against a mutation-run survivor of planners/mmas.py.
    """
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


# -- From the mutation run of planners/mmas.py and planners/demmaco.py -----------------------------
# MMAS and DE-MMACO: option limits, re-initialisation, stagnation and the CR schedule.
#
# Written for the mutation runs of ``planners/mmas.py`` and ``planners/demmaco.py`` (issue
# 17).  The references are computed here independently of the planners: the corridor's
# pheromone by hand (the only path has length L = 11: τ_max = Q/(ρ L)), the stagnation
# counter recounted from the returned history, and the DE crossover checked on the recorded
# trials against the population they were built from.


@pytest.mark.parametrize("name", ["mmas", "de-mmaco"])
def test_time_limit_counts_the_elapsed_time_of_the_run(name):
    """A generous time limit (1 h) must not stop a 3-iteration run early.

    Written against a mutation-run survivor of planners/mmas.py and planners/demmaco.py.
    """
    term = {"max_iterations": 3, "stagnation": None, "time_limit": 3600.0}
    extra = {"population": 4, "n_ants": 2, "episode_iterations": 1} if name == "de-mmaco" else {"n_ants": 2}
    res = planner(name, termination=term, **extra).solve(_random_problem(3, 10, 0.2), seed=0)
    assert res.iterations == 3


# --------------------------------------------------------------------------- options
@pytest.mark.parametrize(
    "change",
    [
        {"n_ants": 1},
        {"reinit_after": 1},
        {"rho": 1e-9},
        {"q0": 0.0},
        {"tau_ratio": 1.0 + 1e-9},
        {"ls_window": 2},
        {"ls_radius": 0},
        {"ls_radius": MAX_RADIUS},
        {"ls_ants": 1},
        {"ls_passes": 1},
    ],
)
def test_mmas_options_accept_their_documented_limits(change):
    """The limits stated in MMASOptions (ρ in (0, 1), q0 in [0, 1), a > 1, W >= 2,
    r in 0..8, at least one ant / pass) are accepted at their edges.

    Written against a mutation-run survivor of planners/mmas.py.
    """
    o = MMASOptions(**change)
    for key, value in change.items():
        assert getattr(o, key) == value


def test_mmas_options_refuse_rho_zero_and_normalise_names():
    """Written against a mutation-run survivor of planners/mmas.py."""
    with pytest.raises(ConfigError, match="rho"):
        MMASOptions(rho=0.0)
    assert MMASOptions(heuristic="field").heuristic == "cost-to-go"  # the documented alias
    assert MMASOptions(local_search=True).local_search == "window"
    assert MMASOptions(local_search=False).local_search == "none"
    # the documented defaults: detour heuristic with ε = 0.5, window search, iteration-best
    o = MMASOptions()
    assert (o.heuristic, o.epsilon, o.local_search, o.deposit) == ("detour", 0.5, "window", "iteration")


def test_check_window_is_deprecated_and_still_validates():
    """``check_window`` (the old shared check) warns and validates as the options do."""
    given = SimpleNamespace(local_search=True, ls_window=40, ls_radius=6, ls_passes=2, ls_ants=1)
    with pytest.warns(DeprecationWarning, match="LocalSearchOptions"):
        check_window(given)
    assert given.local_search == "window"  # normalised in place, as before
    given.ls_radius = MAX_RADIUS + 1
    with pytest.warns(DeprecationWarning), pytest.raises(ConfigError, match="ls_radius must be <="):
        check_window(given)


# --------------------------------------------------------------------------- MMAS run
@pytest.mark.parametrize("iterations", [2, 3, 4, 5])
def test_mmas_reinitialises_after_reinit_after_stagnant_iterations(iterations):
    """Corridor, reinit_after = 2: iteration 1 improves, 2 and 3 do not, so τ is reset to
    Q/(ρ L) = τ0 everywhere at the end of iteration 3, then evaporates again (off-path
    entries (1−ρ)^k τ0 after k more iterations; on-path entries stay at τ_max = τ0) and is
    reset again after iteration 5.  Exact to 1e-12.

    Written against a mutation-run survivor of planners/mmas.py.
    """
    problem = _corridor()
    o = MMASOptions(n_ants=2, rho=0.2, q=1.5, local_search="none", reinit_after=2)
    res = planner("mmas", o, termination={"max_iterations": iterations, "stagnation": None}).solve(
        problem, seed=5
    )
    assert res.iterations == iterations and res.length == pytest.approx(11.0, abs=1e-12)
    tau0 = 1.5 / (0.2 * 11.0)
    since_reset = {2: 2, 3: 0, 4: 1, 5: 0}[iterations]
    right = int(np.flatnonzero((problem.grid.dirs == [1, 0]).all(axis=1))[0])
    on = np.zeros(res.pheromone.shape, dtype=bool)
    on[np.arange(11), right] = True
    if since_reset == 0:
        np.testing.assert_allclose(res.pheromone, tau0, rtol=1e-12)
    else:
        np.testing.assert_allclose(res.pheromone[on], tau0, rtol=1e-12)
        np.testing.assert_allclose(res.pheromone[~on], 0.8**since_reset * tau0, rtol=1e-12)


def _stagnation_stop(history: list[float], stagnation: int, max_iterations: int) -> int:
    """Length of the history a run must return: up to the first iteration with *stagnation*
    consecutive iterations without improvement (a decrease of more than 1e-12, however
    small), else *max_iterations*."""
    since = 0
    for it in range(1, len(history)):
        since = 0 if history[it] < history[it - 1] - 1e-12 else since + 1
        if since >= stagnation:
            return it + 1
    return max_iterations


def test_mmas_stagnation_restarts_at_every_small_improvement():
    """Improvements smaller than one cell (√2 − 1 ≈ 0.41 from a diagonal) reset the
    stagnation counter: the stop iteration recounted from the history must match, and the
    case occurs (some improvement after the first iteration is below 1).

    Written against a mutation-run survivor of planners/mmas.py.
    """
    small = []
    for seed in (0, 1, 2):
        problem = _random_problem(seed, 18, 0.25)
        o = MMASOptions(n_ants=3, local_search="none", q0=0.2, beta=1.0)
        res = planner("mmas", o, termination={"max_iterations": 60, "stagnation": 3}).solve(
            problem, seed=seed
        )
        assert res.found
        h = res.history
        assert len(h) == res.iterations == _stagnation_stop(h, 3, 60), seed
        small += [h[k - 1] - h[k] for k in range(1, len(h)) if 1e-12 < h[k - 1] - h[k] < 1.0]
    assert small


# -- From the mutation run of planners/mmas.py -----------------------------------------------------


# ------------------------------------------------------------------ MMAS
def _mmas(**kw):
    return planner("mmas", **kw)


def test_mmas_initial_pheromone_is_tau_max_of_the_octile_bound():
    """Written against a mutation-run survivor of planners/mmas.py."""
    from dmeda_ctrl.planners.mmas import new_colony

    grid = grid_map(np.zeros((6, 10), dtype=bool))
    o = _mmas(q=2.0).options
    far = new_colony(PlanningProblem(grid, (0, 0), (6, 3)), o, 4, 0.25, None)
    bound = 6 + 3 * (math.sqrt(2) - 1)
    np.testing.assert_allclose(far.tau, 2.0 / (0.25 * bound), rtol=1e-15)
    near = new_colony(PlanningProblem(grid, (0, 0), (1, 0)), o, 4, 0.25, None)
    np.testing.assert_allclose(near.tau, 2.0 / 0.25, rtol=1e-15)  # octile 1: the bound's floor
    warm = np.arange(grid.neighbours.size, dtype=float).reshape(grid.neighbours.shape)
    given = new_colony(PlanningProblem(grid, (0, 0), (6, 3)), o, 4, 0.25, warm)
    np.testing.assert_array_equal(given.tau, warm)
    assert given.tau is not warm


@pytest.mark.parametrize("reinit_after", [1, 100])
def test_mmas_pheromone_on_a_corridor_by_hand(reinit_after):
    """τ0 = Q/(ρ·11) = τ_max. On-path edges: min((1−ρ)τ + Q/11, τ_max) = τ_max; every other
    entry evaporates to (1−ρ)³ τ0 after three iterations (still above τ_min = τ_max/50), unless
    a stagnant iteration re-initialises everything to Q/(ρ L_best) = τ0.

    Written against a mutation-run survivor of planners/mmas.py.
    """
    problem = _corridor()
    p = _mmas(n_ants=2, rho=0.2, q=1.5, local_search="none", reinit_after=reinit_after)
    p = planner("mmas", p.options, termination={"max_iterations": 3, "stagnation": None})
    res = p.solve(problem, seed=3)
    assert res.found and res.length == pytest.approx(11.0, abs=1e-12) and res.iterations == 3
    tau0 = 1.5 / (0.2 * 11.0)
    tau = res.pheromone
    grid = problem.grid
    right = int(np.flatnonzero((grid.dirs == [1, 0]).all(axis=1))[0])
    on = np.zeros(tau.shape, dtype=bool)
    on[np.arange(11), right] = True
    if reinit_after == 1:  # every iteration is stagnant after the first
        np.testing.assert_allclose(tau, tau0, rtol=1e-15)
    else:
        np.testing.assert_allclose(tau[on], tau0, rtol=1e-15)
        np.testing.assert_allclose(tau[~on], 0.8**3 * tau0, rtol=1e-12)
    assert res.info["walks"] == 6 and res.info["history_walks"] == [2, 4, 6]
    assert res.info["trace_walks"] == [2, 4, 6] and res.info["trace_best"] == [11.0] * 3
    assert res.info["local_search_calls"] == 0 and res.history == [11.0] * 3


def test_mmas_stagnation_counts_iterations_without_improvement():
    """Written against a mutation-run survivor of planners/mmas.py."""
    p = planner(
        "mmas",
        _mmas(n_ants=2, local_search="none").options,
        termination={"max_iterations": 50, "stagnation": 2},
    )
    res = p.solve(_corridor(), seed=0)
    assert res.iterations == 3  # best found in the first, then two without improvement


def test_mmas_walk_budget_is_met_exactly_in_the_last_iteration():
    """Written against a mutation-run survivor of planners/mmas.py."""
    p = planner("mmas", _mmas(n_ants=4).options, termination={"max_evaluations": 10, "stagnation": None})
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[2:8, 4] = True
    res = p.solve(PlanningProblem(grid_map(blocked), (0, 4), (8, 4)), seed=1)
    assert res.info["walks"] == 10 and res.info["history_walks"] == [4, 8, 10] and res.iterations == 3


def test_mmas_update_deposits_for_the_global_or_the_iteration_best():
    """One iteration by hand: τ ← clip((1−ρ)τ + Q/L on the depositing ant's edges,
    [τ_max/a, τ_max]) with τ_max = Q/(ρ L_best); the depositing ant is the global best with
    ``deposit="global"`` and the iteration's best ant otherwise (1e-12 relative).

    Written against a mutation-run survivor of planners/mmas.py.
    """
    from dmeda_ctrl.planners.mmas import mmas_iteration, new_colony

    rng = np.random.default_rng(4)
    blocked = rng.random((14, 14)) < 0.25
    blocked[0, 0] = blocked[13, 13] = False
    problem = PlanningProblem(grid_map(blocked), (0, 0), (13, 13))
    for deposit in ("global", "iteration"):
        o = _mmas(deposit=deposit, n_ants=4, local_search="none", q=2.0, tau_ratio=7.0).options
        colony = new_colony(problem, o, 4, o.rho, None)
        differ = 0
        for _ in range(10):
            before = colony.tau.copy()
            got = mmas_iteration(colony, 4, (o.alpha, o.beta, o.rho, o.q0), o, rng)
            a = int(np.argmin(colony.lengths[:4]))
            assert got == colony.lengths[a] >= colony.best_length - 1e-12
            if deposit == "global":
                path, dirs, length = colony.best_path, colony.best_dirs, colony.best_length
            else:
                path, dirs, length = colony.ant(a)
            differ += length > colony.best_length + 1e-9
            tau_max = o.q / (o.rho * colony.best_length)
            want = (1 - o.rho) * before
            for s in range(path.size - 1):
                want[path[s], dirs[s]] += o.q / length
            np.testing.assert_allclose(colony.tau, np.clip(want, tau_max / 7.0, tau_max), rtol=1e-12)
        if deposit == "iteration":
            assert differ > 0  # the case that tells the two rules apart occurred


def test_mmas_iteration_deposits_for_the_improved_ant():
    """With local search the iteration returns the best length *after* improving the ants.

    Written against a mutation-run survivor of planners/mmas.py.
    """
    from dmeda_ctrl.planners.mmas import mmas_episode, mmas_iteration, new_colony

    rng = np.random.default_rng(2)
    blocked = rng.random((16, 16)) < 0.2
    blocked[0, 0] = blocked[15, 15] = False
    problem = PlanningProblem(grid_map(blocked), (0, 0), (15, 15))
    o = _mmas(n_ants=6, ls_ants=6, q0=0.0, beta=0.5).options
    colony = new_colony(problem, o, 6, o.rho, None)
    for _ in range(3):
        got = mmas_iteration(colony, 6, (o.alpha, o.beta, o.rho, o.q0), o, rng)
        assert got == float(np.min(colony.lengths[:6]))
    # an exhausted budget sends no walk and returns inf
    assert mmas_episode(colony, 5, 6, (o.alpha, o.beta, o.rho, o.q0), o, rng, budget=colony.walks) == math.inf
    walls = np.zeros((5, 5), dtype=bool)
    walls[:, 2] = True
    shut = new_colony(PlanningProblem(grid_map(walls), (0, 0), (4, 4)), o, 6, o.rho, None)
    assert math.isnan(mmas_episode(shut, 3, 6, (o.alpha, o.beta, o.rho, o.q0), o, rng))
    assert shut.walks == 6  # stopped after the first, failed, iteration


@pytest.mark.parametrize(
    "change, message",
    [
        ({"n_ants": 0}, "n_ants"),
        ({"reinit_after": 0}, "reinit_after"),
        ({"alpha": 0.0}, "alpha"),
        ({"beta": -1.0}, "beta"),
        ({"rho": 1.0}, "rho"),
        ({"q0": 1.0}, "q0"),
        ({"q": 0.0}, "q"),
        ({"tau_ratio": 1.0}, "tau_ratio"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"deposit": "best"}, "deposit must be 'iteration' or 'global', got 'best'"),
        ({"ls_window": 1}, "ls_window"),
        ({"ls_radius": -1}, "ls_radius"),
        ({"ls_radius": 9}, "ls_radius must be <= 8"),
        ({"ls_ants": 0}, "ls_ants"),
        ({"ls_passes": 0}, "ls_passes"),
    ],
)
def test_mmas_options_are_checked(change, message):
    """Written against a mutation-run survivor of planners/mmas.py."""
    with pytest.raises(ConfigError, match=message):
        _mmas(**change)


# -- A long episode --------------------------------------------------------------------------------


def test_long_mmas_episode_reaches_tau_min_with_the_expected_contrast():
    rng = np.random.default_rng(0)
    blocked = rng.random((12, 12)) < 0.15
    blocked[0, 0] = blocked[-1, -1] = False
    grid = grid_map(blocked)
    problem = PlanningProblem(grid, (0, 0), (11, 11))
    if not astar_search(grid, 0, grid.n_cells - 1).found:  # pragma: no cover - seed fixed
        pytest.skip("map not connected")
    o = planner("mmas", deposit="global", tau_ratio=20.0, rho=0.2).options
    colony = new_colony(problem, o, 5, o.rho, None)
    mmas_episode(colony, 80, 5, (o.alpha, o.beta, o.rho, o.q0), o, np.random.default_rng(1))
    tau_max = o.q / (o.rho * colony.best_length)
    tau_min = tau_max / o.tau_ratio
    # (1 − 0.2)^80 ≈ 2e-8: every edge off the best path has decayed to the clamp τ_min
    assert colony.tau.min() == pytest.approx(tau_min, rel=1e-9)
    assert np.mean(np.isclose(colony.tau, tau_min, rtol=1e-9)) > 0.9
    bp, bd = colony.best_path, colony.best_dirs
    np.testing.assert_allclose(colony.tau[bp[:-1], bd[:-1]], tau_max, rtol=1e-9)
    assert colony.tau.max() / colony.tau.min() == pytest.approx(o.tau_ratio, rel=1e-9)
