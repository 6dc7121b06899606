"""DE-MMACO's generation step, schedule, budget and failure paths, checked exactly.

Written for the mutation run of ``planners/demmaco.py`` (issue 17).  The DE step is checked
against DE/rand/1/bin written out here coordinate by coordinate (the textbook rule, drawing
from a copy of the same Generator in the order the planner documents: the three distinct
donors, the four uniforms U_j, then j_rand), with a stub fitness instead of an MMAS episode,
so every trial, every selection and the final population are compared exactly (1e-15).
The failure paths (an unreachable goal reported as ``nan``) use stubs that make an episode
fail at a chosen evaluation.  The default planner reads only cells near the ants.  The
options are in ``test_planners_demmaco_options.py``, whole recorded runs in
``test_planners_demmaco_runs.py``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_planners_base import _open_problem
from test_planners_localsearch import _dilate

from dmeda_ctrl.planners import astar, demmaco
from dmeda_ctrl.planners.antwalk import Colony
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map

BOX = ((0.5, 3.0), (1.0, 6.0), (0.05, 0.5), (0.0, 0.9))
LO = np.array([b[0] for b in BOX])
HI = np.array([b[1] for b in BOX])
CENTRE = 0.5 * (LO + HI)


def _fitness(theta: np.ndarray) -> float:
    """A stub fitness with a unique minimum at the centre of the box."""
    return float(np.sum(((np.asarray(theta) - CENTRE) / (HI - LO)) ** 2))


def _de_reference(pop, fit, f, cr, rng, fitness):
    """DE/rand/1/bin with greedy selection, written out per coordinate (returns the trials,
    the new population and fitness)."""
    pop, fit = [list(map(float, p)) for p in pop], list(fit)
    n, d = len(pop), len(BOX)
    trials = []
    for i in range(n):
        others = [j for j in range(n) if j != i]
        r1, r2, r3 = (int(r) for r in rng.choice(others, size=3, replace=False))
        assert len({i, r1, r2, r3}) == 4
        u_draws = rng.random(d)
        j_rand = int(rng.integers(d))
        trial = []
        for j in range(d):
            v = pop[r1][j] + f * (pop[r2][j] - pop[r3][j])
            v = min(max(v, BOX[j][0]), BOX[j][1])
            trial.append(v if (u_draws[j] < cr or j == j_rand) else pop[i][j])
        value = fitness(trial)
        trials.append(trial)
        if not value > fit[i]:  # not worse: the trial replaces its target
            pop[i], fit[i] = trial, value
    return np.array(trials), np.array(pop), np.array(fit)


def _algo(**options):
    options = {"population": 6, "bounds": BOX, **options}
    term = options.pop("termination", {"max_iterations": 10, "stagnation": None})
    return planner("de-mmaco", termination=term, **options)


def _run_generation(algo, pop, fit, frac, seed, fitness=_fitness, colony=None):
    """Run ``_generation`` with a stub evaluation; returns (ok, trials, pop, fit)."""
    trials = []

    def evaluate(colony, theta, rng):
        trials.append(np.array(theta, dtype=float))
        return fitness(theta)

    algo._evaluate = evaluate
    pop, fit = pop.copy(), fit.copy()
    colony = colony if colony is not None else SimpleNamespace(walks=0)
    ok = algo._generation(colony, pop, fit, frac, np.random.default_rng(seed))
    return ok, np.array(trials), pop, fit


def _population(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + seed)
    return LO + rng.random((n, len(BOX))) * (HI - LO)


# --------------------------------------------------------------------------- the DE step
@pytest.mark.parametrize("frac", [0.0, 0.25, 0.5, 1.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_generation_is_de_rand_1_bin_with_the_linear_schedule(frac, seed):
    """Trials, selection and the population after one generation equal the reference with
    F = F_max − (F_max − F_min)·frac and CR = CR_min + (CR_max − CR_min)·frac.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    algo = _algo(population=7, f_max=0.9, f_min=0.4, cr_min=0.3, cr_max=0.9)
    pop = _population(7, seed)
    fit = np.array([_fitness(p) for p in pop])
    ok, trials, new_pop, new_fit = _run_generation(algo, pop, fit, frac, seed)
    f, cr = 0.9 - 0.5 * frac, 0.3 + 0.6 * frac
    ref_trials, ref_pop, ref_fit = _de_reference(pop, fit, f, cr, np.random.default_rng(seed), _fitness)
    assert ok is True
    np.testing.assert_allclose(trials, ref_trials, rtol=0, atol=1e-15)
    np.testing.assert_allclose(new_pop, ref_pop, rtol=0, atol=1e-15)
    np.testing.assert_allclose(new_fit, ref_fit, rtol=0, atol=1e-15)


def test_schedules_are_distinguishable_in_the_reference():
    """The exact test above can tell the scheduled F and CR from nearby values: the same
    draws with another F or CR give other trials (guards the test against being vacuous).

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    pop = _population(7, 0)
    fit = np.array([_fitness(p) for p in pop])
    base, _, _ = _de_reference(pop, fit, 0.65, 0.6, np.random.default_rng(0), _fitness)
    for f, cr in ((0.4, 0.6), (0.9, 0.6), (0.65, 0.3), (0.65, 0.9), (0.65, 0.0)):
        other, _, _ = _de_reference(pop, fit, f, cr, np.random.default_rng(0), _fitness)
        assert np.abs(other - base).max() > 1e-3, (f, cr)


def test_mutants_are_clipped_to_the_box():
    """Donors at opposite corners with F = 2 push v far outside the box: every trial
    coordinate taken from the mutant lies on the box's boundary, and all inside it.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    algo = _algo(population=4, f_max=2.0, f_min=2.0, cr_min=1.0, cr_max=1.0)
    pop = np.array([LO, HI, LO, HI], dtype=float)
    fit = np.full(4, math.inf)
    ok, trials, _, _ = _run_generation(algo, pop, fit, 0.0, 3)
    assert ok is True and trials.shape == (4, 4)
    assert np.all(trials >= LO) and np.all(trials <= HI)
    on_bound = np.isclose(trials, LO, rtol=0, atol=0) | np.isclose(trials, HI, rtol=0, atol=0)
    assert on_bound.all()


def test_crossover_zero_takes_exactly_j_rand_from_the_mutant():
    """CR = 0: each trial equals its target except in exactly one coordinate (j_rand), which
    is the clipped mutant's (interior population: the mutant differs from the target).

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    algo = _algo(population=6, cr_min=0.0, cr_max=0.0)
    pop = CENTRE + 0.05 * (HI - LO) * np.random.default_rng(5).standard_normal((6, 4))
    fit = np.full(6, -1.0)  # nothing replaces: every trial is built from the original population
    ok, trials, new_pop, _ = _run_generation(algo, pop, fit, 0.3, 5)
    assert ok is True
    np.testing.assert_array_equal(new_pop, pop)
    changed = np.abs(trials - pop) > 1e-12
    assert changed.sum(axis=1).tolist() == [1] * 6


def test_a_trial_that_ties_its_target_replaces_it():
    """Greedy selection keeps a trial that is not worse: with every fitness equal, every
    target is replaced by its trial; with a better target, none is.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    pop = _population(5, 7)
    algo = _algo(population=5)
    ok, trials, new_pop, new_fit = _run_generation(algo, pop, np.ones(5), 0.5, 7, fitness=lambda t: 1.0)
    assert ok is True
    assert not np.allclose(trials, pop)
    np.testing.assert_array_equal(new_pop[4], trials[4])  # the last target: its own trial
    assert not np.array_equal(new_pop, pop)
    ok, trials, new_pop, new_fit = _run_generation(algo, pop, np.zeros(5), 0.5, 7, fitness=lambda t: 1.0)
    np.testing.assert_array_equal(new_pop, pop)
    np.testing.assert_array_equal(new_fit, np.zeros(5))


def test_generation_stops_at_the_first_failed_episode():
    """An episode returning nan (goal unreachable) ends the generation at once with False;
    the population is left as it was.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    pop = _population(6, 2)
    fit = np.array([_fitness(p) for p in pop])
    calls = []

    def fitness(theta):
        calls.append(1)
        return math.nan if len(calls) == 3 else -1.0

    algo = _algo(population=6)
    ok, trials, new_pop, new_fit = _run_generation(algo, pop, fit, 0.0, 2, fitness=fitness)
    assert ok is False and len(trials) == 3
    assert np.array_equal(new_pop[2:], pop[2:]) and not np.array_equal(new_pop[:2], pop[:2])


@pytest.mark.parametrize(
    "budget, spent, expected", [(None, 100, 6), (9, 0, 3), (10, 0, 4), (5, 5, 0), (6, 5, 1)]
)
def test_generation_evaluates_only_while_walks_are_left(budget, spent, expected):
    """Each stub evaluation spends 3 walks; no target is evaluated once ``colony.walks``
    has reached ``max_evaluations`` (from 0 walks a budget of 9 allows 3 evaluations, 10
    allows 4; a spent budget none; no budget: all six).

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    term = {"max_iterations": 5} if budget is None else {"max_evaluations": budget}
    algo = _algo(population=6, termination=term)
    colony = SimpleNamespace(walks=spent)
    pop = _population(6, 4)

    def fitness(theta):
        colony.walks += 3
        return 0.0

    ok, trials, _, _ = _run_generation(algo, pop, np.ones(6), 0.0, 4, fitness=fitness, colony=colony)
    assert ok is True and len(trials) == expected


# --------------------------------------------------------------------------- the run
def _problem(n: int = 10) -> PlanningProblem:
    rng = np.random.default_rng(3)
    blocked = rng.random((n, n)) < 0.2
    blocked[0, 0] = blocked[n - 1, n - 1] = False
    return PlanningProblem(grid_map(blocked), (0, 0), (n - 1, n - 1))


def test_a_failed_initial_evaluation_returns_no_path_after_zero_generations(monkeypatch):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    calls = []

    def evaluate(self, colony, theta, rng):
        calls.append(1)
        return math.nan if len(calls) == 2 else 20.0

    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_evaluate", evaluate)
    res = _algo(population=5, n_ants=2, episode_iterations=1).solve(_problem(), seed=0)
    assert res.found is False and res.iterations == 0 and len(calls) == 2


def test_a_failed_generation_returns_no_path_and_its_number(monkeypatch):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    gens = []
    real = demmaco.DEMMACOPlanner._generation

    def generation(self, colony, pop, fit, frac, rng):
        gens.append(frac)
        return False if len(gens) == 3 else real(self, colony, pop, fit, frac, rng)

    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_generation", generation)
    res = _algo(population=4, n_ants=2, episode_iterations=1, local_search="none").solve(_problem(), seed=0)
    assert res.found is False and res.path == [] and res.iterations == 3
    assert len(res.history) == 3  # the initial population and the two finished generations


def test_an_unreachable_goal_known_to_the_oracle_spends_no_walk(monkeypatch):
    """With the cost-to-go oracle the colony knows before walking that the goal is cut off:
    no ant walks, no generation runs, no path.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    colonies = []
    real = demmaco.new_colony

    def spy(*args):
        colonies.append(real(*args))
        return colonies[-1]

    monkeypatch.setattr(demmaco, "new_colony", spy)
    blocked = np.zeros((6, 6), dtype=bool)
    blocked[:, 3] = True  # a wall splits the map
    problem = PlanningProblem(grid_map(blocked), (0, 0), (5, 5))
    res = _algo(population=4, n_ants=2, heuristic="cost-to-go").solve(problem, seed=0)
    assert res.found is False and res.iterations == 0 and res.history == []
    assert len(colonies) == 1 and colonies[0].unreachable and colonies[0].walks == 0


def test_a_two_generation_schedule_ends_at_its_last_value(monkeypatch):
    """G = 2: the fractions are 0 then 1 (F_max then F_min), not 0 then 1/2.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    fracs = []
    real = demmaco.DEMMACOPlanner._generation

    def generation(self, colony, pop, fit, frac, rng):
        fracs.append(frac)
        return real(self, colony, pop, fit, frac, rng)

    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_generation", generation)
    term = {"max_iterations": 2, "stagnation": None}
    _algo(population=4, n_ants=2, episode_iterations=1, local_search="none", termination=term).solve(
        _problem(), seed=0
    )
    assert fracs == [0.0, 1.0]


# -- The default planner uses no whole-map information ---------------------------------------------


# --------------------------------------------------------------------------- information
def test_default_demmaco_reads_only_cells_near_the_ants(monkeypatch):
    """Every cell the heuristic or the local search reads is within the window of a cell an
    ant visited; the total is a small part of the map (a hidden whole-map search fails this)."""
    colonies: list[Colony] = []
    real = demmaco.new_colony

    def spy(*args, **kwargs):
        colonies.append(real(*args, **kwargs))
        return colonies[-1]

    monkeypatch.setattr(demmaco, "new_colony", spy)
    problem = _open_problem()
    algo = planner("de-mmaco")
    assert algo.options.heuristic == "detour" and algo.options.local_search == "window"
    res = algo.solve(problem, seed=0)
    assert res.found and len(colonies) == 1
    colony, grid = colonies[0], problem.grid
    reads = colony.read_cells()
    assert not reads["heuristic"].any(), "the default heuristic must read no map cell"
    assert reads["local_search"].any(), "the local search ran"
    visited = reads["walk"].copy()
    visited[problem.goal_index] = True  # the walk stops on the goal without reading its row
    window = _dilate(visited, grid.shape, algo.options.ls_radius)
    outside = reads["local_search"] & ~window
    assert not outside.any(), f"{outside.sum()} cells read outside the window of the ants' cells"
    everything = reads["walk"] | reads["heuristic"] | reads["local_search"]
    reachable = np.isfinite(astar.cost_to_go(grid, problem.goal_index)).sum()
    assert everything.sum() < 0.25 * reachable
    assert res.info["cells_read"] == {k: int(v.sum()) for k, v in reads.items()}
