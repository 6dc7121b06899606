"""DE-MMACO's generation step, schedule, budget and failure paths, checked exactly.

Written for the mutation run of ``planners/demmaco.py`` (issue 17).  The DE step is checked
against DE/rand/1/bin written out here coordinate by coordinate (the textbook rule, drawing
from a copy of the same Generator in the order the planner documents: the three distinct
donors, the four uniforms U_j, then j_rand), with a stub fitness instead of an MMAS episode,
so every trial, every selection and the final population are compared exactly (1e-15).
The failure paths (an unreachable goal reported as ``nan``) use stubs that make an episode
fail at a chosen evaluation.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_planners_base import _open_problem
from test_planners_localsearch import _dilate
from test_planners_mmas import _random_problem, _stagnation_stop

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners import astar, demmaco
from dmeda_ctrl.planners.antwalk import Colony
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.demmaco import DEMMACOOptions
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.planners.localsearch import MAX_RADIUS
from dmeda_ctrl.planners.mmas import MMASOptions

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


# --------------------------------------------------------------------------- options
def test_bounds_may_reach_every_documented_limit():
    """The box may touch each limit: α in [1e-6, 10], β in [0, 20], ρ in [1e-6, 1 − 1e-6],
    q0 in [0, 1 − 1e-6].

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    box = ((1e-6, 10.0), (0.0, 20.0), (1e-6, 1.0 - 1e-6), (0.0, 1.0 - 1e-6))
    assert DEMMACOOptions(bounds=box).bounds == box


def test_bounds_are_stored_as_a_tuple_of_float_pairs():
    """Bounds given as lists of ints are normalised to ``((float, float), ...)``, so the
    frozen options stay hashable and compare equal to the same box given as floats.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    o = DEMMACOOptions(bounds=[[1, 2], [0, 5], [0.1, 0.4], [0, 0.5]])
    assert o.bounds == ((1.0, 2.0), (0.0, 5.0), (0.1, 0.4), (0.0, 0.5))
    assert type(o.bounds) is tuple and all(type(b) is tuple for b in o.bounds)
    assert all(type(v) is float for b in o.bounds for v in b)
    assert hash(o) == hash(DEMMACOOptions(bounds=((1.0, 2.0), (0.0, 5.0), (0.1, 0.4), (0.0, 0.5))))


def test_the_inner_mmas_settings_default_as_in_mmas():
    """The docstring: q, tau_ratio, deposit, heuristic, epsilon, local_search and the ls_*
    settings are "as in MMASOptions" — the same defaults, so DE-MMACO and MMAS compare with
    the same inner colony unless told otherwise.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    de, mmas = DEMMACOOptions(), MMASOptions()
    shared = ("q", "tau_ratio", "deposit", "heuristic", "epsilon", "local_search")
    shared += ("ls_window", "ls_radius", "ls_passes", "ls_ants")
    assert {k: getattr(de, k) for k in shared} == {k: getattr(mmas, k) for k in shared}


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


# -- From the mutation run of planners/mmas.py and planners/demmaco.py -----------------------------
# MMAS and DE-MMACO: option limits, re-initialisation, stagnation and the CR schedule.
#
# Written for the mutation runs of ``planners/mmas.py`` and ``planners/demmaco.py`` (issue
# 17).  The references are computed here independently of the planners: the corridor's
# pheromone by hand (the only path has length L = 11: τ_max = Q/(ρ L)), the stagnation
# counter recounted from the returned history, and the DE crossover checked on the recorded
# trials against the population they were built from.


@pytest.mark.parametrize(
    "change",
    [
        {"population": 4},
        {"n_ants": 1},
        {"episode_iterations": 1},
        {"bounds": ((1e-6, 10.0), (0.0, 20.0), (1e-6, 1.0 - 1e-6), (0.0, 1.0 - 1e-6))},
        {"bounds": ((1.0, 1.0), (2.0, 2.0), (0.2, 0.2), (0.5, 0.5))},  # a point box
        {"f_max": 2.0, "f_min": 1e-9},
        {"cr_min": 0.0, "cr_max": 1.0},
        {"cr_min": 1.0, "cr_max": 0.0},
        {"q": 1e-9},
        {"tau_ratio": 1.0 + 1e-9},
        {"epsilon": 1e-9},
        {"ls_radius": 0, "ls_window": 2, "ls_ants": 1, "ls_passes": 1},
    ],
)
def test_de_options_accept_their_documented_limits(change):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    o = DEMMACOOptions(**change)
    for key, value in change.items():
        if key == "bounds":
            assert o.bounds == tuple(tuple(float(v) for v in b) for b in value)
        else:
            assert getattr(o, key) == value


@pytest.mark.parametrize(
    "change, message",
    [
        ({"population": 3}, "population"),
        ({"n_ants": 0}, "n_ants"),
        ({"episode_iterations": 0}, "episode_iterations"),
        ({"bounds": 5}, r"bounds must be 4 \(low, high\) pairs, got 5"),
        ({"bounds": ((0.5, "x"),) * 4}, r"bounds must be 4 \(low, high\) pairs"),
        ({"bounds": BOX[:3]}, r"bounds must have 4 pairs for \('alpha', 'beta', 'rho', 'q0'\)"),
        ({"bounds": ((0.0, 3.0),) + BOX[1:]}, r"bounds of alpha must satisfy 1e-06 <= low"),
        ({"bounds": ((0.5, 10.5),) + BOX[1:]}, "bounds of alpha"),
        ({"bounds": (BOX[0], (-0.1, 6.0)) + BOX[2:]}, "bounds of beta"),
        ({"bounds": (BOX[0], (1.0, 20.5)) + BOX[2:]}, "bounds of beta"),
        ({"bounds": BOX[:2] + ((0.0, 0.5), BOX[3])}, "bounds of rho"),
        ({"bounds": BOX[:2] + ((0.1, 1.0), BOX[3])}, "bounds of rho"),
        ({"bounds": BOX[:3] + ((-0.1, 0.9),)}, "bounds of q0"),
        ({"bounds": BOX[:3] + ((0.0, 1.0),)}, "bounds of q0"),
        ({"bounds": ((3.0, 0.5),) + BOX[1:]}, r"bounds of alpha .* got \(3.0, 0.5\)"),
        ({"f_max": 0.0}, "f_max"),
        ({"f_min": 2.5}, "f_min"),
        ({"cr_min": -0.1}, "cr_min"),
        ({"cr_max": 1.1}, "cr_max"),
        ({"q": 0.0}, "q"),
        ({"tau_ratio": 1.0}, "tau_ratio"),
        ({"epsilon": 0.0}, "epsilon"),
        ({"deposit": "best"}, "deposit must be 'iteration' or 'global', got 'best'"),
        ({"ls_radius": MAX_RADIUS + 1}, "ls_radius must be <="),
    ],
)
def test_de_options_are_checked(change, message):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    with pytest.raises(ConfigError, match=message):
        DEMMACOOptions(**change)


def test_de_options_normalise_names_and_document_defaults():
    """Written against a mutation-run survivor of planners/demmaco.py."""
    assert DEMMACOOptions(heuristic="field").heuristic == "cost-to-go"
    assert DEMMACOOptions(local_search=False).local_search == "none"
    o = DEMMACOOptions()
    assert (o.heuristic, o.local_search, o.deposit) == ("detour", "window", "iteration")
    assert o.epsilon == MMASOptions().epsilon  # "as in MMASOptions"


# --------------------------------------------------------------------------- DE schedule
def _record(monkeypatch, problem, termination, **options):
    """Run DE-MMACO recording, per generation, its fraction, the population it started from
    and each trial vector in target order."""
    algo = planner("de-mmaco", termination=termination, **options)
    real_eval, real_gen = demmaco.DEMMACOPlanner._evaluate, demmaco.DEMMACOPlanner._generation
    gens: list[dict] = []

    def evaluate(self, colony, theta, rng):
        if gens:
            gens[-1]["trials"].append(np.array(theta, dtype=float))
        return real_eval(self, colony, theta, rng)

    def generation(self, colony, pop, fit, frac, rng):
        gens.append({"frac": frac, "pop": pop.copy(), "trials": []})
        return real_gen(self, colony, pop, fit, frac, rng)

    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_evaluate", evaluate)
    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_generation", generation)
    res = algo.solve(problem, seed=1)
    return res, gens


def _changed(gen: dict) -> list[int]:
    """Number of coordinates in which each trial differs from its target."""
    return [int(np.sum(np.abs(t - gen["pop"][i]) > 1e-12)) for i, t in enumerate(gen["trials"])]


def test_de_crossover_rate_moves_from_cr_min_to_cr_max(monkeypatch):
    """CR_g = CR_min + (CR_max − CR_min) g/G with CR_min = 1, CR_max = 0 (a decreasing
    schedule is allowed): the first generation takes every coordinate from the mutant, the
    last only j_rand, so each of its trials differs from its target in at most one
    coordinate — and in exactly one for most of them (j_rand is always crossed).

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    res, gens = _record(
        monkeypatch,
        _random_problem(7, 12, 0.2),
        {"max_iterations": 3, "stagnation": None},
        population=8,
        n_ants=2,
        episode_iterations=1,
        cr_min=1.0,
        cr_max=0.0,
        local_search="none",
        bounds=BOX,
    )
    assert [g["frac"] for g in gens] == [0.0, 0.5, 1.0]
    first, last = _changed(gens[0]), _changed(gens[-1])
    assert len(first) == len(last) == 8
    assert max(last) <= 1 and sum(c == 1 for c in last) >= 6
    assert sum(c >= 2 for c in first) >= 6  # all four coordinates come from the mutant


def test_de_initial_population_spreads_over_the_box(monkeypatch):
    """The initial vectors are uniform in the box: inside it, and (12 of them) spread over
    most of every coordinate's range.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    res, gens = _record(
        monkeypatch,
        _random_problem(7, 12, 0.2),
        {"max_iterations": 1, "stagnation": None},
        population=12,
        n_ants=1,
        episode_iterations=1,
        local_search="none",
        bounds=BOX,
    )
    pop = gens[0]["pop"]
    lo, hi = np.array([b[0] for b in BOX]), np.array([b[1] for b in BOX])
    assert np.all(pop >= lo) and np.all(pop <= hi)
    assert np.all(pop.max(axis=0) - pop.min(axis=0) > 0.5 * (hi - lo))


def test_de_stagnation_restarts_at_every_small_improvement():
    """As for MMAS: the generation count recounted from the history (improvement: a
    decrease of more than 1e-12, however small) must match, and a sub-cell improvement
    occurs in these runs (weak heuristic, little greed: slow progress).

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    small = []
    for seed in (24, 25):
        res = planner(
            "de-mmaco",
            population=4,
            n_ants=2,
            episode_iterations=1,
            local_search="none",
            bounds=((0.5, 3.0), (0.5, 2.0), (0.05, 0.5), (0.0, 0.3)),
            termination={"max_iterations": 40, "stagnation": 3},
        ).solve(_random_problem(seed, 24, 0.25), seed=0)
        assert res.found
        h = res.history  # h[0]: after the initial population
        assert len(h) == res.iterations + 1 == _stagnation_stop(h, 3, 41), seed
        small += [h[k - 1] - h[k] for k in range(1, len(h)) if 1e-12 < h[k - 1] - h[k] < 1.0]
    assert small


# -- From the mutation run of planners/demmaco.py --------------------------------------------------


# ------------------------------------------------------------------ DE-MMACO
def _record_de(monkeypatch, problem, seed=0, termination=None, **options):
    """Run DE-MMACO recording every evaluation: (generation, target, θ, the population and
    fitness at that moment, the factor-schedule fraction) and each generation's end state."""
    from dmeda_ctrl.planners import demmaco

    algo = planner("de-mmaco", termination=termination, **options)
    real_eval, real_gen = demmaco.DEMMACOPlanner._evaluate, demmaco.DEMMACOPlanner._generation
    state: dict = {"gen": 0, "pop": None, "fit": None, "frac": None, "i": 0}
    evals, gens = [], []

    def evaluate(self, colony, theta, rng):
        value = real_eval(self, colony, theta, rng)
        pop = None if state["pop"] is None else state["pop"].copy()
        fit = None if state["fit"] is None else state["fit"].copy()
        evals.append(
            (state["gen"], np.array(theta, dtype=float), pop, fit, state["frac"], value, colony.walks)
        )
        return value

    def generation(self, colony, pop, fit, frac, rng):
        state.update(gen=state["gen"] + 1, pop=pop, fit=fit, frac=frac)
        ok = real_gen(self, colony, pop, fit, frac, rng)
        gens.append((frac, pop.copy(), fit.copy()))
        return ok

    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_evaluate", evaluate)
    monkeypatch.setattr(demmaco.DEMMACOPlanner, "_generation", generation)
    return algo, algo.solve(problem, seed=seed), evals, gens


def _de_problem():
    rng = np.random.default_rng(7)
    blocked = rng.random((12, 12)) < 0.2
    blocked[0, 0] = blocked[11, 11] = False
    return PlanningProblem(grid_map(blocked), (0, 0), (11, 11))


@pytest.mark.parametrize("cr", [0.0, 1.0])
def test_de_rand_1_bin_trials_and_greedy_selection(monkeypatch, cr):
    """Every trial is DE/rand/1/bin of the population it was built from: with CR = 1 the
    mutant clip(θ_r1 + F (θ_r2 − θ_r3)) of some distinct r1, r2, r3 ≠ i, with CR = 0 the
    target with one coordinate (j_rand) taken from such a mutant; F_g follows the linear
    schedule; a trial replaces its target iff it is not worse (1e-12).

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    box = ((0.5, 3.0), (1.0, 6.0), (0.05, 0.5), (0.0, 0.9))
    algo, res, evals, gens = _record_de(
        monkeypatch, _de_problem(), termination={"max_iterations": 3, "stagnation": None},
        population=5, n_ants=2, episode_iterations=1, cr_min=cr, cr_max=cr, f_max=0.9, f_min=0.3,
        local_search="none", bounds=box,
    )  # fmt: skip
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    initial = [e for e in evals if e[0] == 0]
    assert len(initial) == 5 and all(((lo <= e[1]) & (e[1] <= hi)).all() for e in initial)
    trials = [e for e in evals if e[0] > 0]
    assert len(trials) == 15 and [g[0] for g in gens] == [0.0, 0.5, 1.0]
    for k, (gen, theta, pop, fit, frac, value, _) in enumerate(trials):
        i = k % 5
        f = 0.9 - 0.6 * frac
        others = [j for j in range(5) if j != i]
        mutants = [
            np.clip(pop[a] + f * (pop[b] - pop[c]), lo, hi)
            for a in others for b in others for c in others if len({a, b, c}) == 3
        ]  # fmt: skip
        if cr == 1.0:
            assert any(np.allclose(theta, m, rtol=0, atol=1e-12) for m in mutants), k
        else:
            differ = np.flatnonzero(np.abs(theta - pop[i]) > 1e-12)
            assert differ.size <= 1
            assert any(np.allclose(theta[differ], m[differ], rtol=0, atol=1e-12) for m in mutants)
        after = gens[gen - 1][1] if i == 4 else trials[k + 1][2]  # the population after this target
        after_fit = gens[gen - 1][2] if i == 4 else trials[k + 1][3]
        if value <= fit[i]:
            np.testing.assert_array_equal(after[i], theta)
            assert after_fit[i] == value
        else:
            np.testing.assert_array_equal(after[i], pop[i])
            assert after_fit[i] == fit[i]
    assert res.info["generations"] == 3 and res.iterations == 3
    best = int(np.argmin(gens[-1][2]))
    assert res.info["best_parameters"] == dict(zip(("alpha", "beta", "rho", "q0"), gens[-1][1][best]))


def test_de_schedule_spans_the_generations_the_walk_budget_allows(monkeypatch):
    """No max_iterations: G = budget // (walks per generation) − 1, so the fractions run
    0, 1/(G−1), ..., 1 and the last generation uses F_min; the budget is met exactly.

    Written against a mutation-run survivor of planners/demmaco.py.
    """
    # 5 vectors x 2 ants x 2 iterations = 20 walks per generation; 200 walks -> G = 9
    algo, res, evals, gens = _record_de(
        monkeypatch, _de_problem(), termination={"max_evaluations": 200, "stagnation": None},
        population=5, n_ants=2, episode_iterations=2, local_search="none",
    )  # fmt: skip
    assert [g[0] for g in gens] == pytest.approx([k / 8 for k in range(9)], abs=1e-15)
    assert res.info["walks"] == 200 and evals[-1][6] == 200
    assert res.info["history_walks"] == [20 * (k + 1) for k in range(10)]
    assert len(res.history) == 10 and res.history == sorted(res.history, reverse=True)
    # a budget that is not a whole number of generations: the last one stops early
    algo, res, evals, gens = _record_de(
        monkeypatch, _de_problem(), termination={"max_evaluations": 130, "stagnation": None},
        population=5, n_ants=2, episode_iterations=2, local_search="none",
    )  # fmt: skip
    assert res.info["walks"] == 130 and len(evals) == 5 + 28  # the 28th trial gets 2 of its 4 walks
    # G = 130 // 20 - 1 = 5; the sixth, partial generation stays at the schedule's end (F_min,
    # CR_max) instead of extrapolating past it (it used 1.25: F = 0.275 < F_min)
    assert [g[0] for g in gens] == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0, 1.0], abs=1e-15)


def test_de_initial_pheromone_uses_the_middle_of_the_rho_box(monkeypatch):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    from dmeda_ctrl.planners import demmaco

    seen = []
    real = demmaco.new_colony

    def spy(problem, options, max_ants, rho, pheromone):
        seen.append(rho)
        return real(problem, options, max_ants, rho, pheromone)

    monkeypatch.setattr(demmaco, "new_colony", spy)
    box = ((0.5, 3.0), (1.0, 6.0), (0.1, 0.3), (0.0, 0.9))
    planner("de-mmaco", bounds=box, termination={"max_iterations": 1}).solve(_de_problem(), seed=0)
    assert seen == [pytest.approx(0.2, abs=1e-15)]


def test_de_generations_without_a_budget_and_stagnation(monkeypatch):
    """Written against a mutation-run survivor of planners/demmaco.py."""
    from dmeda_ctrl.planners.demmaco import DEMMACOPlanner

    assert planner("de-mmaco", termination={"time_limit": 5.0})._generations() == 20
    assert planner("de-mmaco", termination={"max_iterations": 7})._generations() == 7
    # a tiny budget still gives G = 1 (6 vectors x 6 ants x 2 iterations = 72 > 50 walks)
    assert planner("de-mmaco", termination={"max_evaluations": 50})._generations() == 1
    assert isinstance(planner("de-mmaco"), DEMMACOPlanner)
    corridor = PlanningProblem(grid_map(np.zeros((1, 10), dtype=bool)), (0, 0), (9, 0))
    res = planner("de-mmaco", population=4, termination={"max_iterations": 50, "stagnation": 2}).solve(
        corridor, seed=0
    )
    assert res.iterations == 2 and res.length == pytest.approx(9.0, abs=1e-12)  # nothing to improve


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
