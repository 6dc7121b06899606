"""dmeda_ctrl.fmu.simulate: FMPy's input tables, start values checked before a run, result
columns and the divergence check of a result (the runs of exported FMUs themselves are in
test_fmu_export.py)."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError, FMUInputError
from dmeda_ctrl.fmu.simulate import check_result, check_start_values, input_table, result_columns
from dmeda_ctrl.fmu.values import VariableInfo


def _var(name, causality="parameter", initial="exact", kind="Float64", shape=(), lo=None, hi=None):
    return VariableInfo(name, 1, kind, causality, "tunable", initial, shape, None, lo, hi)


def test_input_table_broadcasts_constants_to_the_times():
    table = input_table([0.0, 0.5, 1.0], tau_r=[0.1, 0.2, 0.3], tau_l=2.0)
    assert table.dtype.names == ("time", "tau_r", "tau_l")
    np.testing.assert_array_equal(table["tau_l"], [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(table["tau_r"], [0.1, 0.2, 0.3])


def test_start_values_are_checked_by_name_settability_and_value():
    variables = {
        "mass": _var("mass", lo=0.0),
        "n": _var("n", kind="Int32"),
        "gains": _var("gains", shape=(3,)),
        "x": _var("x", causality="output", initial="calculated"),
    }
    got = check_start_values(variables, {"mass": "2.5", "n": "4", "gains": "1, 2 3"}, "plant.fmu")
    assert got == {"mass": 2.5, "n": 4, "gains": [1.0, 2.0, 3.0]}
    for starts, message in [
        ({"mas": 1.0}, r"plant.fmu: no variable named 'mas' \(did you mean 'mass'\?\)"),
        ({"x": 1.0}, r"plant.fmu: start value of 'x' cannot be set \(output, initial=calculated\)"),
        ({"mass": -1.0}, r"plant.fmu: start value of 'mass': -1 is below the declared minimum 0"),
        ({"gains": "1 2"}, r"start value of 'gains': needs 3 values \(shape \[3\]\), got 2"),
    ]:
        with pytest.raises(FMUInputError, match=message):
            check_start_values(variables, starts, "plant.fmu")


def test_the_first_non_finite_value_of_a_result_is_a_divergence():
    res = np.zeros(4, dtype=[("time", float), ("x", float), ("y", float, (2,))])
    res["time"] = [0.0, 0.1, 0.2, 0.3]
    assert list(result_columns(res)) == ["time", "x", "y[1]", "y[2]"]
    check_result(res, "plant.fmu")  # finite: no error
    res["y"][2, 1] = np.inf
    with pytest.raises(DivergenceError, match=r"plant.fmu: diverged at t = 0.2 s: y\[2\] is inf") as info:
        check_result(res, "plant.fmu")
    assert info.value.t == 0.2 and info.value.reason == "y[2] not finite"
    res["x"][3] = np.nan  # a later row of an earlier column: the earliest time is still reported
    with pytest.raises(DivergenceError, match=r"at t = 0.2 s: y\[2\] is inf"):
        check_result(res, "plant.fmu")
    res["x"][1] = np.nan  # now the earliest
    with pytest.raises(DivergenceError, match=r"at t = 0.1 s: x is nan"):
        check_result(res, "plant.fmu")
