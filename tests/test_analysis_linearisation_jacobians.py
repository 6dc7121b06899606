"""Jacobians of named Functions (``analysis/linearisation_jacobians.py``): the central
differences of :func:`finite_difference_jacobians` read their relative step back, perturb one
entry at a time about the point and give empty columns for empty inputs, and
:func:`function_jacobians` matches a closed form (tests written against mutation-run
survivors of ``analysis/linearisation.py``, where the functions were defined; the
cross-checks of the exact linearisation against central differences stay in
``test_analysis_linearisation.py``)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.analysis.linearisation import linearise_function
from dmeda_ctrl.analysis.linearisation_jacobians import finite_difference_jacobians, function_jacobians
from dmeda_ctrl.errors import AnalysisError


def test_finite_difference_step_is_relative_to_the_point():
    """Kills the default ``step=1e-6`` changed, ``step * max(1, |x|)`` -> ``/`` and
    ``max(1.0, ...)`` -> ``max(2.0, ...)``: for ``ẋ = (x − c)³`` at ``x = c`` the central
    difference is exactly ``h²`` (``((h³) − (−h³)) / 2h``), so it reads the step back:
    ``h = 1e-6`` at ``c = 0`` and ``h = 1e-6 · 10`` at ``c = 10`` (rtol 1e-6).

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    for c, h in ((0.0, 1e-6), (0.5, 1e-6), (10.0, 1e-5), (-10.0, 1e-5)):
        x = ca.SX.sym("x")
        cubic = ca.Function("cubic", [x], [(x - c) ** 3], ["x"], ["xdot"])
        a, b = finite_difference_jacobians(cubic, {"x": c}, states="x", inputs=())
        np.testing.assert_allclose(a, [[h * h]], rtol=1e-6)
        assert b.shape == (1, 0)


def test_finite_differences_perturb_one_entry_at_a_time_about_the_point():
    """Kills ``plus[name] = base.copy()`` / ``minus[name] = base.copy()`` removed (the point
    itself would be shifted by each step): for the bilinear ``ẋ = (x0 x1, x1 u)`` central
    differences are exact up to rounding, so they equal the AD Jacobians to 1e-9.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    bilinear = ca.Function("bilinear", [x, u], [ca.vertcat(x[0] * x[1], x[1] * u)], ["x", "u"], ["xdot"])
    point = {"x": [0.7, -1.3], "u": 2.5}
    a, b = finite_difference_jacobians(bilinear, point, states="x", inputs="u")
    np.testing.assert_allclose(a, [[-1.3, 0.7], [0.0, 2.5]], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b, [[0.0], [-1.3]], rtol=0, atol=1e-9)
    lin = linearise_function(bilinear, point, states="x", inputs=("u",))
    np.testing.assert_allclose(a, lin.A, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b, lin.B, rtol=0, atol=1e-9)


def test_finite_differences_with_empty_inputs_have_empty_columns():
    """Kills ``np.zeros((rows, 0))`` -> ``(rows, 1)`` for an input with no entries and for no
    inputs, and the rows of the empty B taken from the states (``A.shape[1]``): B has one
    row per entry of ẋ, like A, also when ẋ is not the state's size.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 0)
    g = ca.Function("g", [x, u, p], [ca.vertcat(x[0] * u, -x[1])], ["x", "u", "p"], ["xdot"])
    point = {"x": [1.0, 2.0], "u": 3.0, "p": np.zeros(0)}
    a, b = finite_difference_jacobians(g, point, states="x", inputs=("u", "p"))
    np.testing.assert_allclose(a, [[3.0, 0.0], [0.0, -1.0]], atol=1e-9)
    np.testing.assert_allclose(b, [[1.0], [0.0]], atol=1e-9)
    a, b = finite_difference_jacobians(g, point, states="x", inputs="p")
    assert b.shape == (2, 0)
    h = ca.Function("h", [x, u], [x[0] + x[1]], ["x", "u"], ["xdot"])  # 1 output, 2 states
    a, b = finite_difference_jacobians(h, {"x": [1.0, 2.0], "u": 0.0}, states="x", inputs=())
    np.testing.assert_allclose(a, [[1.0, 1.0]], atol=1e-9)
    assert b.shape == (1, 0)


def test_function_jacobians_closed_form():
    """``function_jacobians`` (not used elsewhere in the map's tests): the value and the
    Jacobians of ``(a0 b, a1 + b²)`` with respect to a and b, exact; unknown names are errors.

    Written against a mutation-run survivor of analysis/linearisation.py.
    """
    a, b = ca.SX.sym("a", 2), ca.SX.sym("b")
    k = ca.Function("k", [a, b], [ca.vertcat(a[0] * b, a[1] + b**2)], ["a", "b"], ["tau"])
    out = function_jacobians(k, {"a": [2.0, -1.0], "b": 3.0}, "tau", ["a", "b"])
    assert set(out) == {"value", "a", "b"}
    np.testing.assert_allclose(out["value"], [6.0, 8.0], rtol=1e-14)
    np.testing.assert_allclose(out["a"], [[3.0, 0.0], [0.0, 1.0]], rtol=1e-14)
    np.testing.assert_allclose(out["b"], [[2.0], [6.0]], rtol=1e-14)
    only_b = function_jacobians(k, {"a": [2.0, -1.0], "b": 3.0}, "tau", ["b"])
    np.testing.assert_allclose(only_b["b"], [[2.0], [6.0]], rtol=1e-14)
    with pytest.raises(AnalysisError, match="k: no input 'q'; inputs are"):
        function_jacobians(k, {"a": [2.0, -1.0], "b": 3.0}, "tau", ["q"])
