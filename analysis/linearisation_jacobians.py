"""Jacobians of named CasADi Functions at an operating point: exact and by central differences.

* :func:`function_jacobians` — the exact Jacobians of one output of any named Function with
  respect to several of its inputs (CasADi's algorithmic differentiation);
* :func:`finite_difference_jacobians` — central finite-difference ``A = ∂f/∂x`` and
  ``B = ∂f/∂u``, the independent numerical cross-check of the exact linearisation
  (:func:`~dmeda_ctrl.analysis.linearisation.linearise_function`).

Also the helpers the linearisation builds on: the names of a Function's inputs and
outputs, the checked numeric operating point (every input by name, of the right size,
finite) and the Function of the exact ``A, B, C, D, f``.  Both public functions are also
importable from :mod:`dmeda_ctrl.analysis.linearisation`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError

from .linearisation_result import _freeze

__all__ = ["finite_difference_jacobians", "function_jacobians"]


def _io_names(function: ca.Function, kind: str) -> list[str]:
    n = function.n_in() if kind == "in" else function.n_out()
    get = function.name_in if kind == "in" else function.name_out
    return [get(i) for i in range(n)]


def _numeric_point(function: ca.Function, point: Mapping[str, Any]) -> dict[str, np.ndarray]:
    names = _io_names(function, "in")
    unknown = [k for k in point if k not in names]
    if unknown:
        raise AnalysisError(
            f"{function.name()}: unknown input(s) {unknown} in the operating point; inputs are {names}"
        )
    missing = [k for k in names if k not in point]
    if missing:
        raise AnalysisError(f"{function.name()}: operating point misses input(s) {missing}")
    out = {}
    for i, name in enumerate(names):
        val = np.asarray(point[name], dtype=float).ravel()
        if val.size != function.numel_in(i):
            raise AnalysisError(
                f"{function.name()}: input {name!r} needs {function.numel_in(i)} values, got {val.size}"
            )
        if not np.all(np.isfinite(val)):
            raise AnalysisError(f"{function.name()}: input {name!r} of the operating point is not finite")
        out[name] = _freeze(val)
    return out


def _resolve_output(function: ca.Function, derivative: str | None) -> str:
    outs = _io_names(function, "out")
    if derivative is None:
        return outs[0]
    if derivative not in outs:
        raise AnalysisError(f"{function.name()}: no output {derivative!r}; outputs are {outs}")
    return derivative


def _jacobian_function(
    function: ca.Function,
    states: str,
    inputs: Sequence[str],
    derivative: str,
    outputs: str | ca.Function | None,
) -> ca.Function:
    names = _io_names(function, "in")
    syms = {n: ca.MX.sym(n, function.size_in(i)) for i, n in enumerate(names)}
    res = function.call(syms)
    xdot = ca.vec(res[derivative])
    x = ca.vec(syms[states])
    u = ca.vertcat(*[ca.vec(syms[n]) for n in inputs]) if inputs else ca.MX(0, 1)
    if outputs is None:
        y = x
    elif isinstance(outputs, ca.Function):
        out_in = _io_names(outputs, "in")
        missing = [n for n in out_in if n not in syms]
        if missing:
            raise AnalysisError(
                f"output Function {outputs.name()!r} needs inputs {missing} "
                f"that {function.name()!r} does not have"
            )
        y = ca.vec(ca.vertcat(*[ca.vec(v) for v in outputs.call({n: syms[n] for n in out_in}).values()]))
    else:
        y = ca.vec(res[_resolve_output(function, outputs)])
    jac = [ca.jacobian(xdot, x), ca.jacobian(xdot, u), ca.jacobian(y, x), ca.jacobian(y, u), xdot]
    return ca.Function(
        f"{function.name()}_jacobians", [syms[n] for n in names], jac, names, ["A", "B", "C", "D", "f"]
    )


def finite_difference_jacobians(
    function: ca.Function,
    point: Mapping[str, Any],
    states: str = "x",
    inputs: Sequence[str] | str = ("u",),
    derivative: str | None = None,
    step: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """Central finite-difference A and B of *function* at *point* (independent check).

    Parameters
    ----------
    function : casadi.Function
        The model.
    point : mapping
        Value of every input by name.
    states : str
        State input.
    inputs : str or sequence of str
        Inputs of the linear model.
    derivative : str, optional
        Output that is ẋ (default: the first).
    step : float
        Relative difference step.

    Returns
    -------
    (A, B) : tuple of numpy.ndarray
        ``∂f/∂x`` (n×n) and ``∂f/∂u`` (n×m), accurate to about the square of the step.

    See Also
    --------
    dmeda_ctrl.analysis.linearisation.linearise_function : The exact Jacobians it checks.
    """
    inputs = (inputs,) if isinstance(inputs, str) else tuple(inputs)
    num = {k: np.array(v) for k, v in _numeric_point(function, point).items()}
    derivative = _resolve_output(function, derivative)

    def f(values: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(
            function.call({k: ca.DM(v) for k, v in values.items()})[derivative], dtype=float
        ).ravel()

    def jac(name: str) -> np.ndarray:
        base = num[name]
        cols = []
        for i in range(base.size):
            h = step * max(1.0, abs(base[i]))  # relative step (absolute near 0): x ± h keeps its digits
            plus, minus = dict(num), dict(num)
            plus[name] = base.copy()
            minus[name] = base.copy()
            plus[name][i] += h
            minus[name][i] -= h
            cols.append((f(plus) - f(minus)) / (2 * h))
        return np.column_stack(cols) if cols else np.zeros((f(num).size, 0))

    A = jac(states)
    B = np.hstack([jac(n) for n in inputs]) if inputs else np.zeros((A.shape[0], 0))
    return A, B


def function_jacobians(
    function: ca.Function, point: Mapping[str, Any], output: str, wrt: Sequence[str]
) -> dict[str, np.ndarray]:
    """Exact Jacobians of one output of *function* with respect to several inputs.

    Parameters
    ----------
    function : casadi.Function
        Any named Function (e.g. a static controller ``tau = k(y, vc, z)``).
    point : mapping
        Value of every input by name.
    output : str
        Name of the output to differentiate.
    wrt : sequence of str
        Input names.

    Returns
    -------
    dict
        ``{"value": output at the point, name: d output / d name, ...}`` (2-D arrays).
    """
    names = _io_names(function, "in")
    for n in wrt:
        if n not in names:
            raise AnalysisError(f"{function.name()}: no input {n!r}; inputs are {names}")
    output = _resolve_output(function, output)
    num = _numeric_point(function, point)
    syms = {n: ca.MX.sym(n, function.size_in(i)) for i, n in enumerate(names)}
    y = ca.vec(function.call(syms)[output])
    jac = ca.Function(
        f"{function.name()}_output_jacobians",
        [syms[n] for n in names],
        [y] + [ca.jacobian(y, ca.vec(syms[n])) for n in wrt],
    )
    res = jac(*[ca.DM(num[n]) for n in names])
    vals: list[Any] = list(res) if isinstance(res, (list, tuple)) else [res]
    out: dict[str, np.ndarray] = {"value": np.asarray(vals[0], dtype=float).ravel()}
    for n, v in zip(wrt, vals[1:]):
        out[n] = np.asarray(ca.densify(v), dtype=float).reshape(v.shape)
    return out
