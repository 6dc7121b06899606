"""The plant (``models/plant.py``) against an independent NumPy model, and com_offset, the 12th
plant parameter, wired through the closed loop: the loop's
parameter vector carries it, the plant, the ESO's known input and the controllers' nominal
M̄ use it, and the error models stay consistent for d ≠ 0."""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.analysis.error_models import tracking_error_model
from dmeda_ctrl.config import Config, RobotParameters, default_config
from dmeda_ctrl.models.plant import PARAMETER_NAMES, plant_model
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.models.velocity import nominal_input_matrix


def _config(d: float) -> Config:
    return dataclasses.replace(default_config(), robot=RobotParameters(com_offset=d))


def test_parameter_vector_round_trip():
    params = RobotParameters(com_offset=0.12)
    vec = params.as_vector()
    assert len(vec) == len(PARAMETER_NAMES) == 12 and vec[-1] == 0.12
    assert RobotParameters.from_vector(vec) == params
    assert params.layout().signal("com_offset").unit == "m"


def test_closed_loop_carries_com_offset_and_tracks_with_it():
    """d = 0.15 m on the circle (10 s, RK4 at 1 ms): the loop's p0 holds d, the ESO still
    estimates the lumped disturbance (which now has the Coriolis terms) and the robot
    tracks as well as with d = 0 (position error < 2 cm after the first 2 s)."""
    d = 0.15
    loop = closed_loop(_config(d))
    i = loop.parameters.index("com_offset")
    assert loop.p0[i] == d
    res = simulate(loop, 10.0, dt=1e-3)
    base = simulate(closed_loop(default_config()), 10.0, dt=1e-3)
    late = res.t >= res.t[0] + 2.0
    err = res.position_error
    assert err[late].max() < 0.02
    assert res.metrics.disturbance_estimate_error_max < 0.1 * np.abs(res.xt).max()
    # d changes the plant (the test could fail): on the circle (v, ω) = (0.5, 0.25) the true
    # lumped disturbance on v gains d ω², and the ESO-compensated loop still tracks (the final
    # states agree with d = 0 to 1e-6: the compensation removes the Coriolis terms)
    assert res.xt[-1, 0] - base.xt[-1, 0] == pytest.approx(d * 0.25**2, rel=1e-3)
    assert np.abs(res.states[-1, :5] - base.states[-1, :5]).max() < 1e-6
    mbar, _ = nominal_input_matrix(_config(d))
    assert mbar[1, 1] == pytest.approx(0.8 + 20.0 * d * d, rel=1e-15)


def test_tunable_com_offset_equals_rebuilt_loop():
    """Setting com_offset in p of a d = 0 plant gives the plant of a d = 0.1 build."""
    x, u, w = np.array([0.1, 0.2, 0.3, 0.6, 0.4]), np.array([1.0, 0.5]), np.zeros(5)
    p = plant_model().p0.copy()
    p[PARAMETER_NAMES.index("com_offset")] = 0.1
    np.testing.assert_array_equal(
        plant_model().rhs(x, u, w, p), plant_model(RobotParameters(com_offset=0.1)).rhs(x, u, w)
    )


@pytest.mark.parametrize("omega_ref", [0.0, 0.25])
def test_error_model_with_com_offset_is_an_equilibrium(omega_ref):
    lin = tracking_error_model(_config(0.1), v_ref=0.5, omega_ref=omega_ref)  # raises if not an equilibrium
    assert np.abs(lin.residual).max() < 1e-8


def _tau(t):
    return np.array([0.4 * math.sin(1.3 * t) + 0.3, 0.25 * math.cos(0.7 * t) + 0.2 * math.sin(3.1 * t)])


def _w(t):
    return np.array([0.5 * math.sin(0.4 * t), -0.3, 0.2 * math.cos(t), 0.1 * math.sin(2 * t), 0.0])


def _numpy_plant(t, s, prm: RobotParameters):
    """The d = 0 closed form (docs/model.rst, "Robot model") in NumPy, independently of models/plant.py."""
    x, y, th, v, w = s
    tr, tl = _tau(t)
    fx, fy, fth, av, aw = _w(t)
    m, inertia, r, half = prm.mass, prm.inertia, prm.wheel_radius, prm.track_width / 2
    qd = np.array([v * math.cos(th), v * math.sin(th), w])
    fric = np.array(prm.friction) * np.tanh(qd / prm.friction_smoothing)
    ex, ey, eth = np.array(prm.disturbance) + np.array([fx, fy, fth])
    vdot = ((tr + tl) / r - math.cos(th) * (fric[0] + ex) - math.sin(th) * (fric[1] + ey)) / m + av
    wdot = (half * (tr - tl) / r - (fric[2] + eth)) / inertia + aw
    return [qd[0], qd[1], w, vdot, wdot]


def test_plant_matches_independent_solve_ivp_over_10_s():
    prm = RobotParameters()
    plant = plant_model(prm)
    s, t = ca.SX.sym("s", 5), ca.SX.sym("t")
    tau = ca.vertcat(0.4 * ca.sin(1.3 * t) + 0.3, 0.25 * ca.cos(0.7 * t) + 0.2 * ca.sin(3.1 * t))
    w = ca.vertcat(0.5 * ca.sin(0.4 * t), -0.3, 0.2 * ca.cos(t), 0.1 * ca.sin(2 * t), 0.0)
    ode = plant.f(s, tau, plant.p0, w)
    grid = list(np.linspace(0.5, 10.0, 20))
    integ = ca.integrator(
        "plant_check",
        "cvodes",
        {"x": s, "t": t, "ode": ode},
        0.0,
        grid,
        {"reltol": 1e-12, "abstol": 1e-12, "max_num_steps": 10**6},
    )
    x0 = [0.1, -0.2, 0.3, 0.05, -0.02]
    cas = np.asarray(integ(x0=x0)["xf"]).T
    ref = solve_ivp(
        _numpy_plant, (0.0, 10.0), x0, method="DOP853", t_eval=grid, rtol=1e-12, atol=1e-12, args=(prm,)
    ).y.T
    assert np.ptp(ref[:, 3]) > 0.1 and np.ptp(ref[:, 2]) > 0.1  # non-trivial motion
    np.testing.assert_allclose(cas, ref, rtol=1e-6, atol=1e-6)
