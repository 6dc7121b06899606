"""models/adrc_parts.py: the plant's inputs and the controller cut out of an ADRC loop."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import layout
from dmeda_ctrl.models.adrc import adrc_controller
from dmeda_ctrl.models.adrc_parts import control_index, controller_alone, plant_inputs


def _loop():
    """A mass-spring-damper with inputs (load, F): the controller drives the second one."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 1)
    ode = ca.Function(
        "msd", [x, u, p], [ca.vertcat(x[1], u[0] + p[0] * u[1] - 2 * x[0])], ["x", "u", "p"], ["xdot"]
    )
    return adrc_controller(
        ode,
        "pos",
        1.0,
        2.0,
        12.0,
        control_input="F",
        states=layout("x", [("pos", "m"), ("vel", "m/s")]),
        inputs=layout("u", [("load", "N"), ("F", "N", "force")]),
        parameters=layout("p", [("gain", "", "", 1.5)]),
    )


def test_plant_inputs_put_the_control_input_back_in_place():
    loop = _loop()
    assert loop.inputs.names == ("pos_ref", "load") and control_index(loop) == 1
    lay = plant_inputs(loop)
    assert lay.names == ("load", "F") and lay.units == ("N", "N")


def test_controller_alone_equals_the_loop_at_random_points():
    """ESO rates and command of the cut-out controller = the loop's rows (exact, 1e-12)."""
    loop = _loop()
    part = controller_alone(loop)
    assert part.states.names == ("eso_z1", "eso_z2", "eso_z3") and part.inputs.names == ("pos", "pos_ref")
    assert part.output_layout.names == ("F",) and part.parameters.size == 0
    a, b = loop.states.groups["eso"]
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, u = rng.normal(size=loop.states.size), rng.normal(size=2)
        p = loop.parameters.defaults
        z, y = x[a:b], x[loop.states.index("pos")]
        rates = np.asarray(part.ode(z, [y, u[0]], []), dtype=float).ravel()
        np.testing.assert_allclose(rates, np.asarray(loop.f(x, u, p)).ravel()[a:b], rtol=1e-12, atol=1e-12)
        command = float(part.outputs(z, [y, u[0]], []))
        assert command == pytest.approx(float(loop.outputs(x, u, p)[1]), rel=1e-12, abs=1e-12)
    np.testing.assert_array_equal(part.x0, loop.x0()[a:b])


def test_controller_alone_needs_an_adrc_loop():
    with pytest.raises(ModelError, match="exists for an ADRC loop"):
        controller_alone(object())
