"""dmeda_ctrl.fmu.compare: the native reference solutions FMU runs are checked against — the
plant under a torque table against scipy's solve_ivp, the fixed-step iteration, the metric."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.fmu.compare import plant_solution, relative_difference, rk4_fixed
from dmeda_ctrl.models.plant import plant_model


def test_relative_difference_is_absolute_for_small_and_relative_for_large_values():
    assert relative_difference([1.0, 2.0], [1.0, 2.0]) == 0.0
    assert relative_difference([0.1], [0.0]) == pytest.approx(0.1, rel=1e-15)
    assert relative_difference([1001.0], [1000.0]) == pytest.approx(1.0 / 1001.0, rel=1e-15)
    with pytest.raises(ModelError, match=r"shapes differ: \(2,\) vs \(3,\)"):
        relative_difference([1.0, 2.0], [1.0, 2.0, 3.0])


def test_plant_solution_under_a_ramp_and_a_jump_equals_solve_ivp():
    """Torques ramp up over [0, 1] s, jump at 1.5 s (a repeated time stamp), then hold: the
    piecewise CVODES solution against DOP853 integrated piece by piece (rtol 1e-11) to 1e-8."""
    table_t = np.array([0.0, 1.0, 1.5, 1.5, 3.0])
    table_u = np.array([[0.0, 0.0], [0.4, -0.2], [0.4, -0.2], [-0.3, 0.1], [-0.3, 0.1]])
    times = np.linspace(0.0, 3.0, 31)
    ours = plant_solution(times, table_t, table_u)
    params = RobotParameters()
    plant = plant_model(params)
    pv, d0 = params.as_vector(), np.zeros(plant.disturbances.size)

    def torque(t, piece):
        if piece == 0:
            return table_u[0] + (table_u[1] - table_u[0]) * min(t, 1.0)
        return table_u[1] if piece == 1 else table_u[3]

    x, states, pieces = (
        np.zeros(plant.states.size),
        [np.zeros(plant.states.size)],
        [(0.0, 1.0), (1.0, 1.5), (1.5, 3.0)],
    )
    for k, (a, b) in enumerate(pieces):
        grid = times[(times > a) & (times <= b)]
        sol = solve_ivp(
            lambda t, xx, k=k: np.asarray(plant.f(xx, torque(t, k), pv, d0)).ravel(),
            (a, b),
            x,
            method="DOP853",
            t_eval=grid,
            rtol=1e-11,
            atol=1e-13,
        )
        states.extend(sol.y.T)
        x = sol.y[:, -1]
    np.testing.assert_allclose(ours, np.array(states), rtol=1e-8, atol=1e-9)
    assert np.abs(ours[-1]).max() > 1e-2  # the robot moved


def test_rk4_fixed_iterates_the_step_function():
    """x' = −k x + u with the step as (t, x, u, p, h) -> x_next: n steps of R(−k h) plus the
    forced part, against the closed form of the RK4 recursion."""
    t, x, u, p, h = (ca.SX.sym(n) for n in ("t", "x", "u", "p", "h"))

    def f(xx):
        return -p * xx + u

    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    step = ca.Function("step", [t, x, u, p, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    out = rk4_fixed(step, [1.0], 0.0, 0.1, 5, 0.5, 2.0)
    z = -2.0 * 0.1
    r = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    fixed = 0.5 / 2.0  # the equilibrium u/k is a fixed point of the recursion
    expected = fixed + (1.0 - fixed) * r ** np.arange(6)
    np.testing.assert_allclose(out[:, 0], expected, rtol=1e-14)
