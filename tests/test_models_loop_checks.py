"""models/loop_checks.py: the bounds and fixed-step checks of any loop's run."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.models.loop_checks import Probe, check_run, first_bad
from dmeda_ctrl.models.monitor import MonitorOptions


def _linear(lam: float) -> ca.Function:
    x, t, p, u = ca.SX.sym("x", 1), ca.SX.sym("t"), ca.SX.sym("p", 0), ca.SX.sym("u", 1)
    return ca.Function("rate", [x, t, p, u], [lam * x + u], ["x", "t", "p", "u"], ["xdot"])


def test_first_bad_finds_the_first_non_finite_or_unbounded_sample():
    states = np.array([[0.0, 1.0], [0.5, 2.0], [np.nan, 3.0], [9.0, np.inf]])
    assert first_bad(states[:2], np.array([1.0, 5.0]), ("a", "b")) is None
    assert first_bad(states, np.array([1.0, 5.0]), ("a", "b")) == (2, "state a is not finite")
    k, reason = first_bad(states, np.array([0.4, 5.0]), ("a", "b"))
    assert k == 1 and reason == "state a = 0.5 beyond the bound 0.4"


def test_probe_rk4_region_and_step_doubling():
    """λ = −1000: dt·λ = −2 is inside RK4's region (|R| = 1/3), −3 is outside (|R| = 1.375)."""
    ok = Probe(_linear(-1000.0), 2e-3, 1e-2)
    ok.check(0.0, np.array([1e-3]), np.zeros(0), np.zeros(1))
    assert ok.count == 1 and ok.max_dt_rho == pytest.approx(2.0)
    with pytest.raises(
        DivergenceError, match=r"fixed-step RK4 is unstable at dt = 0.003 s .*; try --dt 0.002"
    ):
        Probe(_linear(-1000.0), 3e-3, 1e-2).check(0.0, np.array([1.0]), np.zeros(0), np.zeros(1))
    with pytest.raises(DivergenceError, match="step-doubling error estimate"):
        Probe(_linear(-1000.0), 2e-3, 1e-6).check(0.0, np.array([1.0]), np.zeros(0), np.zeros(1))


def test_check_run_blames_the_loop_when_the_checks_passed():
    t = np.arange(5) * 1e-3
    states = np.array([[1.0], [2.0], [4.0], [8.0], [1e12]])
    with pytest.raises(
        DivergenceError,
        match=r"state x = 1e\+12 beyond the bound 1e\+08; the fixed-step checks "
        r"passed at \d points .*the loop itself looks unstable",
    ) as info:
        check_run(
            _linear(1.0), t, states, np.zeros(0), np.zeros(1), np.array([1e8]), ("x",), MonitorOptions()
        )
    assert info.value.t == pytest.approx(4e-3)
    probe = check_run(
        _linear(1.0), t, states[:4], np.zeros(0), np.zeros(1), np.array([1e8]), ("x",), MonitorOptions()
    )
    assert probe.count == 4 and probe.max_step_error < 1e-12
