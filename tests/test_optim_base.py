"""Continuous optimisers: improvement, bounds, exact budgets, determinism, DE-MMACO vs random search."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import OPTIMIZERS, Problem, Termination, minimize, optimizer, problem, termination
from dmeda_ctrl.optim.base import Run

ALGOS = ["de-mmaco", "acor", "pso", "ga", "pso-ga", "scipy-de", "cma-es"]


class _Recorder:
    """Wrap a problem's objective to record every evaluated point (independent of Run)."""

    def __init__(self, prob: Problem) -> None:
        self.points: list[np.ndarray] = []
        self.prob = prob

    def problem(self) -> Problem:
        inner = self.prob.objective

        def objective(X, rng):
            self.points.append(np.array(X, copy=True))
            return inner(X, rng)

        return Problem(
            name=self.prob.name,
            dim=self.prob.dim,
            lower=self.prob.lower,
            upper=self.prob.upper,
            objective=objective,
            noisy=self.prob.noisy,
            noiseless=self.prob.noiseless,
        )


def test_registry_has_every_algorithm():
    assert set(ALGOS) | {"random-search"} <= set(OPTIMIZERS)
    assert type(optimizer("iaco")) is type(optimizer("acor"))


@pytest.mark.parametrize("algo", ALGOS)
def test_improves_respects_bounds_and_spends_exact_budget(algo):
    rec = _Recorder(problem("sphere", 4))
    prob = rec.problem()
    budget = 1003  # not a multiple of any population size
    res = optimizer(algo).minimize(prob, Termination(max_evaluations=budget), seed=3)
    pts = np.vstack(rec.points)
    assert res.evaluations == budget == pts.shape[0]  # counted centrally and independently
    assert np.all(pts >= prob.lower) and np.all(pts <= prob.upper)
    first = problem("sphere", 4).evaluate(pts[:20], np.random.default_rng(0)).min()
    assert res.f_best < 0.01 * first  # real progress from the first batch
    assert np.all(np.diff(res.history[:, 2]) <= 0)  # best-so-far is monotone
    assert res.history[-1, 1] == budget
    assert np.all(res.x_best >= prob.lower) and np.all(res.x_best <= prob.upper)


@pytest.mark.parametrize("algo", ALGOS)
def test_same_seed_same_result_and_seeds_differ(algo):
    prob = problem("schwefel12", 5)
    a = optimizer(algo).minimize(prob, 600, seed=11)
    b = optimizer(algo).minimize(prob, 600, seed=11)
    c = optimizer(algo).minimize(prob, 600, seed=12)
    np.testing.assert_array_equal(a.x_best, b.x_best)
    assert a.f_best == b.f_best
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.x_best, c.x_best)


def test_termination_criteria():
    prob = problem("sphere", 3)
    r = optimizer("pso").minimize(prob, Termination(max_iterations=7), seed=0)
    assert r.iterations == 7 and r.stop_reason == "max_iterations"
    r = optimizer("de-mmaco", ants=10, archive=10).minimize(
        prob, Termination(max_evaluations=10**6, target=1e-3), seed=0
    )
    assert r.f_best <= 1e-3 and r.stop_reason == "target" and r.evaluations < 10**6
    r = optimizer("random-search").minimize(prob, Termination(max_evaluations=10**6, stagnation=5), seed=0)
    assert r.stop_reason == "stagnation"
    # stagnation_tol larger than any possible gain: only the first iteration counts as one
    huge = Termination(max_evaluations=10**6, stagnation=5, stagnation_tol=1e9)
    r = optimizer("pso").minimize(prob, huge, seed=0)
    assert r.stop_reason == "stagnation" and r.iterations == 6


def test_noisy_result_reports_noise_free_value():
    prob = problem("quartic", 5)
    r = optimizer("de-mmaco", ants=10, archive=10).minimize(prob, 500, seed=0)
    assert r.f_true == pytest.approx(prob.true_value(r.x_best))
    assert r.f_best >= r.f_true  # observed = noise-free part + U[0,1) noise >= 0


def test_plain_python_objective_via_minimize():
    calls = []

    def cost(x):
        calls.append(1)
        return float((x[0] - 0.3) ** 2 + (x[1] + 0.2) ** 2)

    for algo in ("pso-ga", "ga", "acor"):
        calls.clear()
        r = minimize(cost, [-1, -1], [1, 1], algorithm=algo, max_evaluations=800, seed=1)
        assert len(calls) == 800 == r.evaluations
        np.testing.assert_allclose(r.x_best, [0.3, -0.2], atol=0.05)


def test_unknown_algorithm_and_option():
    with pytest.raises(ConfigError, match="did you mean 'de-mmaco'"):
        optimizer("de-mmac")
    with pytest.raises(ConfigError, match="did you mean 'ants'"):
        optimizer("de-mmaco", antz=10)
    with pytest.raises(ConfigError, match="particles"):
        optimizer("pso", particles=1)
    with pytest.raises(ConfigError, match="did you mean 'max_evaluations'"):
        termination(100, max_evaluation=3)
    with pytest.raises(ConfigError, match="max_evaluations, max_iterations or time_limit"):
        Termination()


def test_out_of_bounds_proposal_is_an_error():
    run = Run(problem("sphere", 2), Termination(max_evaluations=10), np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="outside the bounds"):
        run.evaluate(np.array([[200.0, 0.0]]))


def test_budget_cut_returns_inf_beyond_budget():
    run = Run(problem("sphere", 2), Termination(max_evaluations=3), np.random.default_rng(0))
    f = run.evaluate(np.zeros((5, 2)))
    assert run.evaluations == 3
    np.testing.assert_array_equal(f, [0, 0, 0, np.inf, np.inf])
