"""models/integrators.py: the one RK4 step — its amplification on ẋ = λx (closed form), the
symbolic and numeric steps agreeing, and the last stage inside the step."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.models.integrators import END_FRACTION, rk4_expr, rk4_numeric, rk4_step


@pytest.mark.parametrize(("lam", "h"), [(-2.0, 0.1), (-50.0, 0.05), (1.5 + 3j, 0.2)])
def test_one_step_on_a_linear_ode_is_the_rk4_amplification(lam, h):
    """x₁ = R(hλ) x₀ with R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (to rounding)."""
    z = h * lam
    amplification = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    x1 = rk4_expr(lambda x, _t: lam * x, np.array([1.0 + 0j, -2.0 + 0j]), 0.3, h)
    np.testing.assert_allclose(x1, amplification * np.array([1.0, -2.0]), rtol=1e-14)


def test_the_casadi_function_and_the_numpy_step_agree():
    """ẋ = (x₁, −sin x₀ + p cos t): rk4_step (fixed dt and dt as input) equals rk4_numeric."""
    x, t, p = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p")
    f = ca.Function(
        "f", [x, t, p], [ca.vertcat(x[1], -ca.sin(x[0]) + p * ca.cos(t))], ["x", "t", "p"], ["xdot"]
    )
    fixed, free = rk4_step(f, 0.05), rk4_step(f)
    assert fixed.name_in() == ["x", "t", "p"] and free.name_in() == ["x", "t", "p", "h"]
    x0 = np.array([0.4, -0.1])
    numeric = rk4_numeric(lambda tt, xx: np.array([xx[1], -np.sin(xx[0]) + 0.7 * np.cos(tt)]), 1.2, x0, 0.05)
    np.testing.assert_allclose(np.asarray(fixed(x0, 1.2, 0.7)).ravel(), numeric, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(np.asarray(free(x0, 1.2, 0.7, 0.05)).ravel(), numeric, rtol=1e-14, atol=1e-16)


def test_an_input_switching_on_the_next_grid_point_acts_from_the_next_step():
    """ẋ = 1 for t ≥ h: the last stage is at t + (1 − 1e-9) h, before the switch, so the step
    from 0 to h does not see it; the step from h does (x grows by exactly h)."""
    assert END_FRACTION == 1.0 - 1e-9
    h = 0.1

    def rate(_t, _x):
        return np.array([1.0 if _t >= h else 0.0])

    assert rk4_numeric(rate, 0.0, np.zeros(1), h)[0] == 0.0
    assert rk4_numeric(rate, h, np.zeros(1), h)[0] == pytest.approx(h, abs=1e-15)
