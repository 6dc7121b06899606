"""Zero-copy evaluation of CasADi Functions (models/evaluate.py)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.evaluate import BufferedFunction


def test_rebind_evaluates_another_function_on_the_same_arrays():
    x = ca.SX.sym("x", 2)
    fn = BufferedFunction(ca.Function("double", [x], [2 * x]))
    args, res = fn.args[0], fn.res[0]
    args[:] = [1.0, -3.0]
    fn.rebind(ca.Function("square", [x], [x**2]))
    assert fn.args[0] is args and fn.res[0] is res
    fn()
    np.testing.assert_array_equal(res, [1.0, 9.0])
    y = ca.SX.sym("y", 3)
    with pytest.raises(ModelError, match="rebind: wide has other input/output sizes than square"):
        fn.rebind(ca.Function("wide", [y], [y]))
