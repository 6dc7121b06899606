"""dmeda_ctrl.fmu.spec: the FMI-independent model description — its value-reference layout
(mirrored by the C core) and the checks of names, start values and shapes."""

from __future__ import annotations

import math

import casadi as ca
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.spec import FMUVariable, ModelSpec


def _function(n_x: int = 2, n_u: int = 1, n_p: int = 1, n_y: int = 1) -> ca.Function:
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", n_x), ca.SX.sym("u", n_u), ca.SX.sym("p", n_p)
    return ca.Function("eval", [t, x, u, p], [ca.SX.zeros(n_x), ca.SX.zeros(n_y)])


def _spec(**changes) -> ModelSpec:
    parts = {
        "identifier": "osc",
        "description": "",
        "states": (FMUVariable("x", 1.0), FMUVariable("v", -2.0)),
        "inputs": (FMUVariable("f", 0.5),),
        "parameters": (FMUVariable("k", 3.0, minimum=0.0),),
        "outputs": (FMUVariable("y"),),
        "function": _function(),
    }
    return ModelSpec(**{**parts, **changes})


def test_value_references_follow_time_states_derivatives_inputs_parameters_outputs():
    spec = _spec()
    refs = {n: spec.value_reference(n) for n in ("time", "x", "v", "der(x)", "der(v)", "f", "k", "y")}
    assert refs == {"time": 0, "x": 1, "v": 2, "der(x)": 3, "der(v)": 4, "f": 5, "k": 6, "y": 7}
    assert spec.n_values == 8 and [v.name for v in spec.variables()] == ["x", "v", "f", "k", "y"]
    start = spec.start_vector()
    assert len(start) == 8 and (start[1], start[2], start[5], start[6]) == (1.0, -2.0, 0.5, 3.0)
    with pytest.raises(FMUInputError, match="no FMU variable called 'z' in osc"):
        spec.value_reference("z")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"identifier": "2osc"}, "identifier: FMU model identifier must be a C identifier, got '2osc'"),
        (
            {"inputs": (FMUVariable("a b"),)},
            r"inputs: illegal FMI variable name 'a b' \(use letters, digits and _",
        ),
        (
            {"inputs": (FMUVariable("time"),)},
            "inputs: the name 'time' is reserved for the independent variable",
        ),
        ({"inputs": (FMUVariable("x"),)}, "inputs: variable name 'x' is used also in states"),
        ({"states": (FMUVariable("x"), FMUVariable("x"))}, "states: variable name 'x' is used twice"),
        ({"inputs": (FMUVariable("f", math.inf),)}, r"inputs: start value of 'f' is not finite \(inf\)"),
        (
            {"parameters": (FMUVariable("k", -1.0, minimum=0.0),)},
            r"start value of 'k' \(-1\) lies outside its declared range \[0.0, None\]",
        ),
        ({"stop_time": 0.0}, "stop_time: the default experiment needs finite start < stop, got 0.0 .. 0.0"),
        (
            {"function": _function(n_x=3)},
            r"model function must take \(t\[1\], x\[2\], u\[1\], p\[1\]\), got inputs of sizes \[1, 3, 1, 1\]",
        ),
        ({"function": _function(n_y=2)}, r"model function must return \(xdot\[2\], y\[1\]\)"),
    ],
)
def test_bad_descriptions_are_refused_naming_the_group(changes, message):
    with pytest.raises(FMUInputError, match=message):
        _spec(**changes)
