"""Test functions of the continuous benchmark: known values, bounds, noise, registry errors."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim.problems import PROBLEMS, custom_problem, problem

RNG = np.random.default_rng(0)


@pytest.mark.parametrize("d", [1, 2, 5, 30])
def test_schwefel12_ones_is_sum_of_squares_including_last_term(d):
    # (sum_{j<=i} 1)^2 = i^2, summed over i = 1..D; opfunu drops i = D
    f = problem("schwefel12", d).evaluate(np.ones((1, d)), RNG)[0]
    assert f == pytest.approx(sum(i * i for i in range(1, d + 1)), rel=1e-14)
    assert f - sum(i * i for i in range(1, d)) == pytest.approx(d * d)


def test_schwefel12_independent_double_loop():
    x = RNG.uniform(-100, 100, (4, 7))
    ref = [sum(sum(row[: i + 1]) ** 2 for i in range(7)) for row in x]
    np.testing.assert_allclose(problem("schwefel12", 7).evaluate(x, RNG), ref, rtol=1e-12)


def test_quartic_noise_is_uniform_and_noiseless_part_known():
    p = problem("quartic", 4)
    assert p.noisy
    x = np.ones((1, 4))
    assert p.true_value(x[0]) == pytest.approx(1 + 2 + 3 + 4)
    vals = p.evaluate(np.zeros((4000, 4)), np.random.default_rng(1))
    assert vals.min() >= 0.0 and vals.max() < 1.0
    assert vals.mean() == pytest.approx(0.5, abs=0.03)  # U[0,1): mean 1/2, sd 0.29/sqrt(4000)
    a = p.evaluate(np.zeros((5, 4)), np.random.default_rng(7))
    b = p.evaluate(np.zeros((5, 4)), np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)  # noise drawn from the given Generator


def test_bent_cigar_and_discus_values():
    x = np.array([[2.0, 3.0, -1.0]])
    assert problem("bent_cigar", 3).evaluate(x, RNG)[0] == pytest.approx(4 + 1e6 * 10)
    assert problem("discus", 3).evaluate(x, RNG)[0] == pytest.approx(4e6 + 10)


@pytest.mark.parametrize(
    "name, point",
    [
        ("sphere", 0.0),
        ("rastrigin", 0.0),
        ("rosenbrock", 1.0),
        ("ackley", 0.0),
        ("schwefel12", 0.0),
        ("quartic", 0.0),
        ("bent_cigar", 0.0),
        ("discus", 0.0),
    ],
)
def test_optimum_is_zero(name, point):
    p = problem(name, 6)
    assert p.true_value(np.full(6, point)) == pytest.approx(0.0, abs=1e-12)


def test_bounds_of_paper_functions():
    assert np.all(problem("schwefel12", 3).lower == -100) and np.all(problem("schwefel12", 3).upper == 100)
    assert np.all(problem("quartic", 3).upper == 1.28)
    assert problem("discus", 3).upper[0] == 100


def test_unknown_function_suggests():
    with pytest.raises(ConfigError, match="did you mean 'schwefel12'"):
        problem("schwefel", 3)


@pytest.mark.parametrize("dim", [0, -1, 2.5, True])
def test_bad_dimension(dim):
    with pytest.raises(ConfigError, match="dim"):
        problem("sphere", dim)


def test_registry_complete():
    assert {"schwefel12", "quartic", "bent_cigar", "discus"} <= set(PROBLEMS)


def test_custom_problem_scalar_objective():
    p = custom_problem(lambda x: float(np.sum((x - 1) ** 2)), [-2, -2], [2, 2])
    np.testing.assert_allclose(p.evaluate(np.array([[1.0, 1.0], [0.0, 0.0]]), RNG), [0.0, 2.0])
    with pytest.raises(ConfigError, match="lower bound"):
        custom_problem(lambda x: 0.0, [1.0], [0.0])
