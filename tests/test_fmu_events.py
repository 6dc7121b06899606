"""dmeda_ctrl.fmu.events: the master-side ME integrator locates state events — a bouncing ball
(a pure-Python ContinuousPart) against its closed-form impact times and trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.events import MEIntegrator, crossed, solver_reason
from dmeda_ctrl.fmu.ffi import EventInfo, FMUStop

G, H0, E = 9.81, 1.0, 0.5
T1 = math.sqrt(2 * H0 / G)  # first impact
T2 = T1 + 2 * E * G * T1 / G  # second impact: up and down at E·g·T1


class Ball:
    """h' = v, v' = −g; the indicator is h; an impact reverses v·E and lifts h off 0 (as the
    Reference FMUs' BouncingBall does), so the new start is inside the z > 0 domain."""

    n_states, n_indicators = 2, 1

    def __init__(self, terminate_at: int | None = None) -> None:
        self.t, self.x, self.impacts, self.terminate_at = 0.0, np.array([H0, 0.0]), [], terminate_at

    def states(self):
        return self.x.copy()

    def rate(self, t, x):
        return np.array([x[1], -G])

    def indicators(self, t, x):
        return np.array([x[0]])

    def commit(self, t, x):
        self.t, self.x = t, np.array(x, dtype=float)

    def completed_step(self):
        return False

    def handle_event(self):
        self.impacts.append(self.t)
        self.x = np.array([np.finfo(float).tiny, -E * self.x[1]])
        return EventInfo(len(self.impacts) == self.terminate_at, True, False, None)

    def nominals(self):
        return np.ones(2)


@pytest.mark.parametrize(("solver", "tol"), [("rk4", 1e-9), ("cvode", 1e-5)])
def test_impacts_and_trajectory_of_a_bouncing_ball(solver, tol):
    """RK4 is exact on this quadratic motion and bisects the crossing to 1e-12 s; CVODE finds
    the root to its tolerance (rtol 1e-6)."""
    ball = Ball()
    integrator = MEIntegrator(ball, 0.0, solver, max_step=1e-2, event_tolerance=1e-12)
    assert integrator.advance(1.0) == 1.0
    assert integrator.events == {"state": 2, "time": 0, "step": 0}
    np.testing.assert_allclose(ball.impacts, [T1, T2], rtol=0, atol=tol)
    v2, s = E * E * G * T1, 1.0 - T2  # after the second impact
    np.testing.assert_allclose(ball.x, [v2 * s - 0.5 * G * s * s, v2 - G * s], rtol=0, atol=10 * tol)


def test_a_terminate_request_stops_at_the_event():
    ball = Ball(terminate_at=1)
    integrator = MEIntegrator(ball, 0.0, "rk4", max_step=1e-2, name="ball")
    with pytest.raises(FMUStop) as info:
        integrator.advance(1.0)
    assert info.value.kind == "terminate" and info.value.t == pytest.approx(T1, abs=1e-9)


def test_crossings_solvers_and_messages():
    assert crossed(np.array([1.0, -1.0]), np.array([1.0, 0.5])) and not crossed(
        np.array([0.0]), np.array([-2.0])
    )
    assert not crossed(np.array([2.0]), np.array([1e-300]))  # still z > 0
    with pytest.raises(FMUInputError, match="ME solver must be one of rk4, cvode, got 'euler'"):
        MEIntegrator(Ball(), 0.0, "euler")
    text = "CVode failed with flag -4\n in module cvHandleFailure, function /build/sundials/cvode.c"
    assert solver_reason(RuntimeError(text)) == "CVode failed with flag -4"
