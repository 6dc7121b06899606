"""dmeda_ctrl.fmu.ode: a user's ``ode(x, u, p)`` becomes a ModelSpec with names, units and start
values; every problem is one line naming the argument."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.ode import model_spec


def _msd() -> ca.Function:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 2)
    return ca.Function(
        "msd", [x, u, p], [ca.vertcat(x[1], u - p[0] * x[0] - p[1] * x[1])], ["x", "u", "p"], ["xdot"]
    )


NAMES = {"states": ["pos", "vel"], "inputs": [("F", "N", "force", 0.0)], "parameters": ["k", "c"]}


def test_names_units_starts_and_the_evaluation_function():
    spec = model_spec(_msd(), **NAMES, start={"k": 2.0, "c": 0.5, "pos": 0.1}, units={"pos": "m"})
    assert [(v.name, v.start, v.unit) for v in spec.states] == [("pos", 0.1, "m"), ("vel", 0.0, "")]
    assert [(v.name, v.start) for v in spec.parameters] == [("k", 2.0), ("c", 0.5)]
    assert spec.inputs[0].description == "force" and spec.outputs == ()
    assert spec.description == "msd (exported by dmeda_ctrl)"
    xdot, y = spec.function(0.0, [0.1, 0.3], 1.0, [2.0, 0.5])  # eval(t, x, u, p)
    np.testing.assert_allclose(np.asarray(xdot).ravel(), [0.3, 1.0 - 0.2 - 0.15], rtol=1e-15)
    assert y.numel() == 0


def test_outputs_by_function_output_names():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 2)
    energy = ca.Function("y", [x, u, p], [0.5 * p[0] * x[0] ** 2, x[1]], ["x", "u", "p"], ["spring", "speed"])
    spec = model_spec(_msd(), **NAMES, outputs=energy, start={"k": 2.0, "c": 0.5})
    assert [v.name for v in spec.outputs] == ["spring", "speed"]
    _, y = spec.function(0.0, [0.5, -1.0], 0.0, [2.0, 0.5])
    np.testing.assert_allclose(np.asarray(y).ravel(), [0.25, -1.0], rtol=1e-15)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"states": ["pos"]}, "states: 1 names given for a model vector of 2 entries"),
        ({"states": "pos"}, "states: give a list of names or a Layout, not the string 'pos'"),
        ({"start": {}}, r"parameters: no default value for 'k'; give start=\{'k': \.\.\.\}"),
        ({"start": {"kk": 1.0, "k": 1.0, "c": 1.0}}, "start: unknown variable 'kk'; did you mean 'k'"),
        (
            {"units": {"pos": "m", "vell": "m/s"}, "start": {"k": 1.0, "c": 1.0}},
            "units: unknown variable 'vell'",
        ),
        (
            {"states": ["pos", "pos"], "start": {"k": 1.0, "c": 1.0}},
            "states: layout 'states': duplicate signal names pos",
        ),
    ],
)
def test_bad_names_are_one_line_naming_the_argument(changes, message):
    kwargs = {**NAMES, **changes}
    with pytest.raises(FMUInputError, match=message):
        model_spec(_msd(), **kwargs)


def test_an_ode_of_the_wrong_shape_is_refused():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 2)
    bad = ca.Function("bad", [x, u, p], [x[0]])
    with pytest.raises(
        FMUInputError,
        match=r"ode: must return one output xdot with 2 entries \(as many as x\), 'bad' returns \[1\]",
    ):
        model_spec(bad, states=["a", "b"], inputs=["F"], parameters=["k", "c"])
