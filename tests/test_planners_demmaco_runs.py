"""DE-MMACO's whole runs (``planners/demmaco.py``), recorded evaluation by evaluation.

Written for the mutation runs of ``planners/mmas.py`` and ``planners/demmaco.py`` (issue
17).  The references are computed here independently of the planner: every recorded trial
is DE/rand/1/bin of the population it was built from, with greedy selection; the F/CR
schedule spans the generations the walk budget allows (and stays at its end in a last,
partial generation); the CR schedule, the initial population and the initial pheromone
follow the options; the stagnation counter is recounted from the returned history.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_planners_demmaco import BOX
from test_planners_mmas import _random_problem, _stagnation_stop

from dmeda_ctrl.planners import demmaco
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map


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
