"""dmeda_ctrl.terminations: the one stopping rule of planners and optimisers."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.terminations import Stagnation, Termination, termination

_LIMIT = st.none() | st.integers(1, 50)


@settings(deadline=None)  # timing is not what is tested (shared, loaded machines)
@given(
    st.tuples(_LIMIT, _LIMIT, st.none() | st.floats(-10, 10), _LIMIT, st.none() | st.floats(0, 100)),
    st.tuples(
        st.integers(0, 60), st.integers(0, 60), st.integers(0, 60), st.floats(0, 120), st.floats(-20, 20)
    ),
)
def test_reason_is_the_first_criterion_that_holds(limits, state):
    max_eval, max_iter, target, stagnation, time_limit = limits
    if max_eval is None and max_iter is None and time_limit is None:
        max_iter = 1
    term = Termination(max_eval, max_iter, target, stagnation, 0.0, time_limit)
    iterations, evaluations, stagnant, elapsed, best = state
    # the criteria written out independently, in the documented order
    holds = [
        ("max_evaluations", max_eval is not None and evaluations >= max_eval),
        ("max_iterations", max_iter is not None and iterations >= max_iter),
        ("target", target is not None and best <= target),
        ("stagnation", stagnation is not None and stagnant >= stagnation),
        ("time_limit", time_limit is not None and elapsed >= time_limit),
    ]
    expected = next((name for name, ok in holds if ok), None)
    assert term.reason(iterations, evaluations, stagnant, elapsed, best) == expected
    assert term.done(iterations, stagnant, elapsed, evaluations, best) == (expected is not None)


def test_defaults_never_stop_on_target_or_stagnation():
    term = Termination(max_iterations=3)
    assert term.reason(2, evaluations=10**9, stagnant=10**9, best=-math.inf) is None
    assert term.reason(3) == "max_iterations"


def test_keyword_factory():
    t = termination(100, target=1e-3, stagnation=5)
    assert (t.max_evaluations, t.target, t.stagnation) == (100, 1e-3, 5)
    with pytest.raises(
        ConfigError, match="unknown option 'stagnaton' in termination; did you mean 'stagnation'"
    ):
        termination(100, stagnaton=5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "termination needs max_evaluations, max_iterations or time_limit"),
        ({"target": 1.0}, "termination needs max_evaluations"),
        ({"max_evaluations": 0}, "termination max_evaluations must be an integer >= 1, got 0"),
        ({"max_iterations": 2.5}, "termination max_iterations must be an integer, got 2.5"),
        ({"max_iterations": True}, "termination max_iterations must be an integer, got True"),
        ({"max_iterations": 5, "stagnation": -1}, "termination stagnation must be an integer >= 1"),
        ({"max_iterations": 5, "target": float("nan")}, "termination target must be finite"),
        ({"max_iterations": 5, "stagnation_tol": -0.1}, "termination stagnation_tol must be >= 0"),
        ({"time_limit": -1.0}, "termination time_limit must be >= 0"),
    ],
)
def test_invalid_rules_are_refused(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Termination(**kwargs)


def test_stagnation_counter_by_hand():
    s = Stagnation(0.5)
    # inf -> 10 counts; 9.8 and 9.6 are within 0.5 of the anchor 10; 9.4 is 0.6 below it
    assert [s.update(b) for b in (10.0, 9.8, 9.6, 9.4, 9.4, math.inf)] == [0, 1, 2, 0, 1, 2]
    assert s.anchor == 9.4
    assert Stagnation(0.0, best=3.0).update(3.0) == 1  # no change is no improvement
    assert Stagnation(0.0, best=3.0).update(2.999) == 0
