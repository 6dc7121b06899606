"""``Termination.stagnation_tol`` in every planner: only improvements larger than the
threshold (on the best at the last counted improvement) reset the stagnation count."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.termination import Stagnation


def test_stagnation_counter_by_hand():
    s = Stagnation(0.5)
    # inf -> 10 counts; 9.8 and 9.6 are within 0.5 of the anchor 10; 9.4 is 0.6 below it
    assert [s.update(b) for b in (10.0, 9.8, 9.6, 9.4, 9.4, math.inf)] == [0, 1, 2, 0, 1, 2]
    assert s.anchor == 9.4
    assert Stagnation(0.0, best=3.0).update(3.0) == 1  # no change is no improvement
    assert Stagnation(0.0, best=3.0).update(2.999) == 0


def _entries(history: list[float], first: float, stagnation: int, tol: float, cap: int) -> int:
    """History entries a run must have: it stops after the first iteration that makes
    *stagnation* consecutive ones without an improvement larger than *tol* (else at *cap*)."""
    counter = Stagnation(max(tol, 1e-12), first)
    for k, best in enumerate(history, 1):
        if counter.update(best) >= stagnation:
            return k
    return cap


# weak settings (few ants, no local search), so that runs improve by sub-cell steps
_ANTS = {"n_ants": 3, "local_search": "none", "q0": 0.2, "beta": 1.0}


# (planner, options, offset): DE-MMACO's history starts with its initial population's best
@pytest.mark.parametrize(
    "name, options, offset",
    [
        ("mmas", _ANTS, 0),
        ("iaco", _ANTS, 0),
        ("psorrt", {"particles": 3, "local_search": "none"}, 0),
        ("de-mmaco", {"population": 4, "n_ants": 2, "local_search": "none"}, 1),
    ],
)
def test_every_planner_honours_stagnation_tol(name, options, offset):
    earlier = 0
    for size, seed in [(n, s) for n in (18, 24) for s in range(4)]:
        rng = np.random.default_rng(seed)
        blocked = rng.random((size, size)) < 0.25
        blocked[0, 0] = blocked[-1, -1] = False
        problem = PlanningProblem(grid_map(blocked), (0, 0), (size - 1, size - 1))
        term = {"max_iterations": 30, "stagnation": 2, "stagnation_tol": 1.0}
        res = planner(name, termination=term, **options).solve(problem, seed=seed)
        assert res.found, (name, size, seed)
        h = list(res.history)
        first = h[0] if offset else math.inf
        assert len(h) == _entries(h[offset:], first, 2, 1.0, 30) + offset, (name, size, seed)
        assert res.iterations == len(h) - offset
        free = planner(name, termination={**term, "stagnation_tol": 0.0}, **options).solve(problem, seed=seed)
        assert list(free.history[: len(h)]) == h  # same run: the threshold only moves the stop
        earlier += len(h) < len(free.history)
    assert earlier > 0, name  # some run tells the two rules apart
