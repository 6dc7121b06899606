"""com_offset, the 12th plant parameter, is wired through the closed loop: the loop's
parameter vector carries it, the plant, the ESO's known input and the controllers' nominal
M̄ use it, and the error models stay consistent for d ≠ 0."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dmeda_ctrl.analysis.error_models import tracking_error_model
from dmeda_ctrl.config import Config, RobotParameters, default_config
from dmeda_ctrl.models.closed_loop import closed_loop
from dmeda_ctrl.models.plant import PARAMETER_NAMES, plant_model
from dmeda_ctrl.models.simulate import simulate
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
