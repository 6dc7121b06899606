"""MMAS and DE-MMACO: option limits, re-initialisation, stagnation and the CR schedule.

Written for the mutation runs of ``planners/mmas.py`` and ``planners/demmaco.py`` (issue
17).  The references are computed here independently of the planners: the corridor's
pheromone by hand (the only path has length L = 11: τ_max = Q/(ρ L)), the stagnation
counter recounted from the returned history, and the DE crossover checked on the recorded
trials against the population they were built from.
"""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners import demmaco
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.demmaco import DEMMACOOptions
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.planners.localsearch import MAX_RADIUS
from dmeda_ctrl.planners.mmas import MMASOptions

BOX = ((0.5, 3.0), (1.0, 6.0), (0.05, 0.5), (0.0, 0.9))


def _corridor(n: int = 12) -> PlanningProblem:
    """A 1 x n corridor: the only path is the n − 1 steps to the right."""
    return PlanningProblem(grid_map(np.zeros((1, n), dtype=bool)), (0, 0), (n - 1, 0))


def _random_problem(seed: int, n: int, density: float) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    blocked = rng.random((n, n)) < density
    blocked[0, 0] = blocked[n - 1, n - 1] = False
    return PlanningProblem(grid_map(blocked), (0, 0), (n - 1, n - 1))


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
    r in 0..8, at least one ant / pass) are accepted at their edges."""
    o = MMASOptions(**change)
    for key, value in change.items():
        assert getattr(o, key) == value


def test_mmas_options_refuse_rho_zero_and_normalise_names():
    with pytest.raises(ConfigError, match="rho"):
        MMASOptions(rho=0.0)
    assert MMASOptions(heuristic="field").heuristic == "cost-to-go"  # the documented alias
    assert MMASOptions(local_search=True).local_search == "window"
    assert MMASOptions(local_search=False).local_search == "none"
    # the documented defaults: detour heuristic with ε = 0.5, window search, iteration-best
    o = MMASOptions()
    assert (o.heuristic, o.epsilon, o.local_search, o.deposit) == ("detour", 0.5, "window", "iteration")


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
    with pytest.raises(ConfigError, match=message):
        DEMMACOOptions(**change)


def test_de_options_normalise_names_and_document_defaults():
    assert DEMMACOOptions(heuristic="field").heuristic == "cost-to-go"
    assert DEMMACOOptions(local_search=False).local_search == "none"
    o = DEMMACOOptions()
    assert (o.heuristic, o.local_search, o.deposit) == ("detour", "window", "iteration")
    assert o.epsilon == MMASOptions().epsilon  # "as in MMASOptions"


# --------------------------------------------------------------------------- MMAS run
@pytest.mark.parametrize("iterations", [2, 3, 4, 5])
def test_mmas_reinitialises_after_reinit_after_stagnant_iterations(iterations):
    """Corridor, reinit_after = 2: iteration 1 improves, 2 and 3 do not, so τ is reset to
    Q/(ρ L) = τ0 everywhere at the end of iteration 3, then evaporates again (off-path
    entries (1−ρ)^k τ0 after k more iterations; on-path entries stay at τ_max = τ0) and is
    reset again after iteration 5.  Exact to 1e-12."""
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
    case occurs (some improvement after the first iteration is below 1)."""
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


@pytest.mark.parametrize("name", ["mmas", "de-mmaco"])
def test_time_limit_counts_the_elapsed_time_of_the_run(name):
    """A generous time limit (1 h) must not stop a 3-iteration run early."""
    term = {"max_iterations": 3, "stagnation": None, "time_limit": 3600.0}
    extra = {"population": 4, "n_ants": 2, "episode_iterations": 1} if name == "de-mmaco" else {"n_ants": 2}
    res = planner(name, termination=term, **extra).solve(_random_problem(3, 10, 0.2), seed=0)
    assert res.iterations == 3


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
    coordinate — and in exactly one for most of them (j_rand is always crossed)."""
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
    most of every coordinate's range."""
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
    occurs in these runs (weak heuristic, little greed: slow progress)."""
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
