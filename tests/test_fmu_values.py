"""dmeda_ctrl.fmu.values: FMU variables as the master sees them (read from a modelDescription
by FMPy), value checks by type, range and declared bounds, buffers and CSV columns."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from dmeda_ctrl.errors import FMUError, FMUInputError
from dmeda_ctrl.fmu.values import ValueBuffer, check_value, describe_variables, flat_columns, n_states

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="m"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="1" causality="output" variability="continuous" initial="exact">
      <Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="2" causality="local" variability="continuous">
      <Real derivative="1"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="3" causality="parameter" variability="tunable">
      <Real start="2" min="0" max="10"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="4" causality="parameter" variability="fixed">
      <Integer start="3"/></ScalarVariable>
    <ScalarVariable name="on" valueReference="5" causality="input" variability="discrete">
      <Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="6" causality="output" variability="constant" initial="exact">
      <Real start="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1"/><Unknown index="6"/></Outputs>
    <Derivatives><Unknown index="2"/></Derivatives>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture
def variables(tmp_path):
    path = tmp_path / "modelDescription.xml"
    path.write_text(MODEL_DESCRIPTION)
    md = read_model_description(str(path))
    found = describe_variables(md)
    assert n_states(md, found) == 1
    return found


def test_fmi2_types_starts_bounds_and_states(variables):
    """FMI 2 Real/Integer are Float64/Int32; the state is the variable behind der(x)."""
    x, k, n, on, c = (variables[name] for name in ("x", "k", "n", "on", "c"))
    assert (x.type, x.start, x.is_state, x.vr) == ("Float64", 0.5, True, 1)
    assert (k.type, k.start, k.min, k.max) == ("Float64", 2.0, 0.0, 10.0)
    assert (n.type, n.start) == ("Int32", 3) and (on.type, on.start) == ("Boolean", True)
    assert not variables["der(x)"].is_state and x.size == 1 and x.shape == ()
    # start values may be set on inputs, parameters and exact-initial variables, never constants
    assert [v.settable_start for v in (x, k, n, on, c, variables["der(x)"])] == [
        True,
        True,
        True,
        True,
        False,
        False,
    ]


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("k", 11, "k: 11 is above the declared maximum 10"),
        ("k", -1, "k: -1 is below the declared minimum 0"),
        ("k", "x", "k: expected a number, got 'x'"),
        ("k", float("inf"), "k: inf is not a finite number"),
        ("k", [1, 2], r"k: needs 1 values \(shape \[\]\), got 2"),
        ("n", 2.5, r"n: expected an integer \(Int32\), got 2.5"),
        ("n", 2**31, r"n: 2147483648 is outside the Int32 range \[-2147483648, 2147483647\]"),
        ("on", "maybe", r"on: expected a Boolean \(true/false/1/0\), got 'maybe'"),
    ],
)
def test_bad_values_name_the_variable_and_the_rule(variables, name, value, message):
    with pytest.raises(FMUInputError, match=message):
        check_value(variables[name], value, name)


def test_good_values_are_converted(variables):
    assert check_value(variables["n"], "7", "n") == 7 and check_value(variables["n"], 7.0, "n") == 7
    assert (
        check_value(variables["on"], "1", "on") is True and check_value(variables["on"], False, "on") is False
    )
    assert check_value(variables["k"], "10", "k") == 10.0  # the bound itself is allowed


def test_a_buffer_holds_one_type_with_offsets(variables):
    buf = ValueBuffer([variables["x"], variables["k"]])
    assert (buf.type, buf.n_vr, buf.n_values) == ("Float64", 2, 2) and list(buf.vr) == [1, 3]
    buf.view[:] = [1.5, 2.5]
    assert list(buf.values) == [1.5, 2.5] and buf.offsets == {"x": slice(0, 1), "k": slice(1, 2)}
    with pytest.raises(FMUError, match=r"one buffer holds one type, got \['Float64', 'Int32'\]"):
        ValueBuffer([variables["x"], variables["n"]])


def test_array_columns_are_named_with_one_based_indices():
    y = np.arange(12.0).reshape(2, 3, 2)
    cols = flat_columns([("t", np.array([0.0, 1.0])), ("y", y)])
    assert list(cols) == ["t", "y[1,1]", "y[1,2]", "y[2,1]", "y[2,2]", "y[3,1]", "y[3,2]"]
    np.testing.assert_array_equal(cols["y[3,1]"], y[:, 2, 0])
