"""dmeda_ctrl.optim.ga: offspring by tournament, SBX and mutation; elitism; bad options."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import Termination, optimizer, problem
from dmeda_ctrl.optim.base import Run
from dmeda_ctrl.optim.ga import GAOptions, ga_offspring


def _run(budget: int = 1000) -> Run:
    return Run(problem("sphere", 3), Termination(max_evaluations=budget), np.random.default_rng(1))


def test_without_variation_the_children_are_tournament_winners():
    run = _run()
    Pop = run.uniform(20)
    f = np.sum(Pop**2, axis=1)
    # no crossover, no mutation, tournaments 50 times the population: every child is the best row
    o = GAOptions(population=20, tournament_size=1000, crossover_prob=0.0, mutation_prob=0.0)
    C = ga_offspring(Pop, f, 7, run, o)
    assert C.shape == (7, 3)
    np.testing.assert_array_equal(C, np.tile(Pop[np.argmin(f)], (7, 1)))
    # with variation: new points, inside the box
    kids = ga_offspring(Pop, f, 9, run, GAOptions(population=20, mutation_prob=1.0))
    assert kids.shape == (9, 3) and not any(np.all(kids == row, axis=1).any() for row in Pop)
    assert np.all(kids >= run.problem.lower) and np.all(kids <= run.problem.upper)


def test_the_elites_survive_every_generation():
    """With elites the best value of each generation never gets worse (a non-elitist GA's does)."""
    prob = problem("sphere", 3)
    res = optimizer("ga", population=10, elites=2).minimize(prob, Termination(max_iterations=30), seed=0)
    assert res.iterations == 30 and np.all(np.diff(res.history[:, 2]) <= 0)
    assert res.f_best < 0.05 * prob.evaluate(np.full((1, 3), 50.0), np.random.default_rng(0))[0]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"elites": 50}, "elites must be < population, got 50 >= 50"),
        ({"population": 1}, "population must be an integer >= 2, got 1"),
        ({"crossover_prob": 1.5}, r"crossover_prob must be in \[0.0, 1.0\], got 1.5"),
        ({"mutation_prob": -0.1}, r"mutation_prob must be in \[0.0, 1.0\], got -0.1"),
        ({"mutation_eta": 0}, "mutation_eta must be > 0, got 0"),
    ],
)
def test_bad_options(options, message):
    with pytest.raises(ConfigError, match=message):
        optimizer("ga", **options)
