"""models/operating_point.py: the equilibrium of an ADRC loop from its plant point, trimmed by
Gauss-Newton against the closed form of a bilinear plant, and the refusals."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.adrc import adrc_controller
from dmeda_ctrl.models.operating_point import EQUILIBRIUM_TOL, is_adrc_loop, operating_point
from dmeda_ctrl.models.user_model import named_model

A = 1.0


def _bilinear():
    """x' = −a x + x u + u: holding x0 takes u0 = a x0 / (1 + x0)."""
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("a")
    f = ca.Function("ode", [x, u, p], [-p * x + x * u + u], ["x", "u", "p"], ["xdot"])
    model = named_model({"ode": f, "states": ["x"], "inputs": ["u"], "parameters": [("a", "", "", A)]})
    loop = adrc_controller(
        model.f, "x", 1.0, 2.0, states=model.states, inputs=model.inputs, parameters=model.parameters
    )
    return model, loop


@pytest.mark.parametrize("x0", [1.0, 0.3, -0.4])
def test_trim_finds_the_constant_input_of_the_closed_form(x0):
    """The ESO's disturbance estimate is −b0·u0 with b0 = 1 and u0 = a x0 / (1 + x0); the
    set-point is the output's value; the residual is below the equilibrium tolerance."""
    model, loop = _bilinear()
    assert is_adrc_loop(loop) and loop.states.names == ("x", "eso_z1", "eso_z2")
    x, u, p, residual = operating_point(loop, model, {"x": x0}, {}, True, "bilinear")
    u0 = A * x0 / (1.0 + x0)
    np.testing.assert_allclose(x, [x0, x0, -u0], rtol=1e-12, atol=1e-14)
    assert u.tolist() == [x0] and p.tolist() == [A]
    assert residual <= EQUILIBRIUM_TOL and np.abs(np.asarray(loop.f(x, u, p))).max() <= 1e-12


def test_the_origin_is_an_equilibrium_without_trim():
    model, loop = _bilinear()
    x, u, _, residual = operating_point(loop, model, {}, {}, False, "bilinear")
    assert x.tolist() == [0.0, 0.0, 0.0] and u.tolist() == [0.0] and residual == 0.0


@pytest.mark.parametrize(
    ("x0", "u0", "trim", "message"),
    [
        (
            {"x": 1.0},
            {},
            False,
            r"bilinear: the operating point is not an equilibrium: dx/dt = -1; pass --trim",
        ),
        ({"eso_z1": 1.0}, {}, False, r"--x0 eso_z1: an observer state; it starts on the plant's output"),
        ({}, {"x_ref": 1.0}, False, r"--u0 x_ref: the set-point is the value of x at x0"),
        ({"xx": 1.0}, {}, True, r"--x0: unknown plant state 'xx'; did you mean 'x'\?"),
    ],
)
def test_refusals_name_the_problem(x0, u0, trim, message):
    model, loop = _bilinear()
    with pytest.raises(ModelError, match=message):
        operating_point(loop, model, x0, u0, trim, "bilinear")
