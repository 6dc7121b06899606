"""models/fixed_step.py: the chunked RK4 simulator — its record against an independent NumPy RK4
of the same right-hand side, independent of the chunk length, its cache and its argument checks."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.fixed_step import fixed_step_simulator, initial_state, integrate, loop_digest
from dmeda_ctrl.models.integrators import rk4_numeric
from dmeda_ctrl.models.tracking_loop import closed_loop


def test_the_record_is_the_rk4_of_the_loops_right_hand_side():
    """40 steps of 5 ms: the compiled simulator against rk4_numeric on loop.f_noisy (no noise),
    1e-10 of the state's size; the first row is the initial state itself."""
    loop = closed_loop(reference="circle")
    dt, n = 5e-3, 41
    sim = fixed_step_simulator(loop, dt, compile=False, steps_per_chunk=16)
    x0, p = loop.x0(0.2), loop.p0
    rec = integrate(sim, initial_state(loop, sim, x0, p), p, n, loop.t0)
    assert rec["states"].shape == (n, loop.n_states)

    def rate(t, xx):
        return np.asarray(loop.f_noisy(xx, t, p, np.zeros(2))).ravel()

    x, mine = np.array(x0, dtype=float), [np.array(x0, dtype=float)]
    for k in range(n - 1):
        x = rk4_numeric(rate, loop.t0 + k * dt, x, dt)
        mine.append(x)
    np.testing.assert_array_equal(rec["states"][0], x0)
    np.testing.assert_allclose(rec["states"], np.array(mine), rtol=1e-10, atol=1e-10)


def test_the_chunk_length_does_not_change_the_numbers():
    loop = closed_loop(reference="line", disturbance_spec="square")
    x0, p = loop.x0(0.1), loop.p0
    runs = []
    for m in (7, 50):
        sim = fixed_step_simulator(loop, 2e-3, steps_per_chunk=m)
        assert sim.steps_per_chunk == m
        runs.append(integrate(sim, initial_state(loop, sim, x0, p), p, 120, loop.t0))
    for name in runs[0]:
        np.testing.assert_array_equal(runs[0][name], runs[1][name], err_msg=name)


def test_simulators_are_cached_by_content():
    a, b = closed_loop(reference="line"), closed_loop(reference="line")
    assert a is not b and loop_digest(a) == loop_digest(b) != loop_digest(closed_loop(reference="circle"))
    assert fixed_step_simulator(a, 2e-3, steps_per_chunk=30) is fixed_step_simulator(
        b, 2e-3, steps_per_chunk=30
    )
    assert fixed_step_simulator(a, 2e-3, steps_per_chunk=30) is not fixed_step_simulator(
        a, 1e-3, steps_per_chunk=30
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dt": 0}, "dt must be a finite number > 0, got 0"),
        ({"dt": float("nan")}, "dt must be a finite number > 0, got nan"),
        ({"delay_method": "euler"}, "delay_method must be one of shift, pade, got 'euler'"),
        ({"steps_per_chunk": 0}, "steps_per_chunk must be >= 1, got 0"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ModelError, match=message):
        fixed_step_simulator(closed_loop(reference="line"), **kwargs)
