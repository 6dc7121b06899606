"""Exact linearisation of named CasADi Functions into python-control state-space models.

Two entry points:

* :func:`linearise` — the one-call form for any model ``ode(x, u, p) -> xdot`` (a
  :class:`~dmeda_ctrl.models.lagrange.MechanicalModel`, an ADRC loop, or a bare
  ``casadi.Function`` plus names): returns a ``control.StateSpace`` whose states, inputs
  and outputs carry the model's signal names;
* :func:`linearise_function` — the general form: any named Function, one input is the
  state ``x`` whose derivative is the chosen output (``ẋ = f(x, u, ...)``), some inputs are
  the linear model's inputs, every other input is held at the operating point; returns a
  :class:`LinearisationResult` (A, B, C, D, the point, the residual ``f``).

Signal names come from the model's :class:`~dmeda_ctrl.layouts.Layout` objects when a model
object (the plant, a closed loop, a mechanical model — anything with ``states``/``inputs``/
``parameters`` layouts and an ``f`` Function or ``ode()``) is passed instead of a bare
Function; explicit names override them. The Jacobians come from CasADi's algorithmic
differentiation (``casadi.jacobian``), i.e. they are exact, not finite differences;
:func:`finite_difference_jacobians` is the independent cross-check.

Example
-------
>>> from dmeda_ctrl.models.plant import plant_model
>>> plant = plant_model()
>>> lin = linearise_function(plant, {"x": [0, 0, 0, 0.5, 0], "u": [0, 0], "p": plant.p0, "w": [0] * 5},
...                          states="x", inputs=("u",))
>>> lin.to_statespace().state_labels
['x', 'y', 'theta', 'v', 'omega']
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.layouts import Layout

# the Jacobians and the result classes, importable from here as before (documented where defined)
from .linearisation_jacobians import _io_names, _jacobian_function, _numeric_point, _resolve_output
from .linearisation_jacobians import finite_difference_jacobians as finite_difference_jacobians
from .linearisation_jacobians import function_jacobians as function_jacobians
from .linearisation_result import LinearisationResult as LinearisationResult
from .linearisation_result import TimeVaryingLinearisation as TimeVaryingLinearisation
from .linearisation_result import _freeze

__all__ = ["linearise", "linearise_function", "model_function", "linearise_along"]


def _signal_names(given: Sequence[str] | None, base: str, n: int, what: str) -> tuple[str, ...]:
    if given is None:
        return tuple(f"{base}[{i}]" for i in range(n)) if n > 1 else (base,)
    names = tuple(str(g) for g in given)
    if len(names) != n:
        raise AnalysisError(f"{what} has {n} entries but {len(names)} names were given")
    return names


def model_function(model: Any) -> tuple[ca.Function, dict[str, Layout]]:
    """The Function of *model* and the layouts of its inputs, keyed by input name.

    Parameters
    ----------
    model : casadi.Function or model object
        A Function (no layouts), or an object with an ``f`` Function or an ``ode`` Function /
        ``ode()`` method, and ``states``/``inputs``/``parameters``/``disturbances`` layouts
        (the plant, a closed loop, a mechanical model, an ADRC loop).

    Returns
    -------
    (casadi.Function, dict)
        The Function and ``{layout.name: layout}`` for the layouts it carries (``"x"``,
        ``"u"``, ``"p"``, ``"w"``) that match an input of the Function in size.

    Raises
    ------
    AnalysisError
        *model* is neither.
    """
    if isinstance(model, ca.Function):
        return model, {}
    ode = getattr(model, "ode", None)
    fn = ode() if callable(ode) and not isinstance(ode, ca.Function) else ode
    if not isinstance(fn, ca.Function):
        fn = getattr(model, "f", None)
    if not isinstance(fn, ca.Function):
        raise AnalysisError(
            f"linearise needs a casadi.Function or a model with an 'ode'/'f' Function, got {type(model).__name__}"
        )
    names = _io_names(fn, "in")
    layouts: dict[str, Layout] = {}
    for attr in ("states", "inputs", "parameters", "disturbances"):
        lay = getattr(model, attr, None)
        if isinstance(lay, Layout) and lay.name in names and fn.numel_in(names.index(lay.name)) == lay.size:
            layouts[lay.name] = lay
    return fn, layouts


def _names_for(
    given: Sequence[str] | Layout | None, layouts: Mapping[str, Layout], inputs: Sequence[str]
) -> Sequence[str] | None:
    """Explicit names, else the concatenated layout names of *inputs* (None if one is missing)."""
    if given is not None:
        return given.names if isinstance(given, Layout) else given
    if inputs and all(n in layouts for n in inputs):
        return [name for n in inputs for name in layouts[n].names]
    return None


def _all_names(
    function: ca.Function,
    layouts: Mapping[str, Layout],
    states: str,
    inputs: Sequence[str],
    outputs: Any,
    given: tuple[Any, Any, Any],
    ny: int,
) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """State, input and output names: given ones, else the layouts', else ``name[i]``."""
    names = _io_names(function, "in")
    nx = function.numel_in(names.index(states))
    in_sizes = [function.numel_in(names.index(n)) for n in inputs]
    default_in = tuple(f"{n}[{i}]" if s > 1 else n for n, s in zip(inputs, in_sizes) for i in range(s))
    sn = _signal_names(_names_for(given[0], layouts, [states]), states, nx, "state")
    given_in = _names_for(given[1], layouts, inputs)
    iname = default_in if given_in is None else _signal_names(given_in, "u", sum(in_sizes), "input")
    if given[2] is None:
        oname = sn if outputs is None else _signal_names(None, "y", ny, "output")
    else:
        oname = _signal_names(_names_for(given[2], {}, []), "y", ny, "output")
    return sn, iname, oname


def linearise_function(
    function: Any,
    point: Mapping[str, Any],
    states: str = "x",
    inputs: Sequence[str] | str = ("u",),
    outputs: str | ca.Function | None = None,
    derivative: str | None = None,
    state_names: Sequence[str] | Layout | None = None,
    input_names: Sequence[str] | Layout | None = None,
    output_names: Sequence[str] | Layout | None = None,
) -> LinearisationResult:
    """Linearise ``ẋ = f(x, u, ...)`` given as a named CasADi Function at *point*.

    Parameters
    ----------
    function : casadi.Function or model object
        The model; one of its inputs is the state, one of its outputs its derivative. A
        model object (:func:`model_function`) also supplies the signal names.
    point : mapping
        Value of **every** input of the Function by name (the operating point).
    states : str
        Name of the state input (default ``"x"``).
    inputs : str or sequence of str
        Names of the inputs forming the linear model's input vector (concatenated in
        this order). May be empty (autonomous system, ``B`` has 0 columns).
    outputs : None, str or casadi.Function
        ``None``: the state is the output (C = I, D = 0). A string: an output of
        the Function. A Function: evaluated on (a subset of) its inputs by name.
    derivative : str, optional
        Output of the Function that is ẋ (default: the first output).
    state_names, input_names, output_names : sequence of str or Layout, optional
        Signal names (default: the model's layouts, else ``"x[i]"`` etc.).

    Returns
    -------
    LinearisationResult
        The Jacobians (A, B, and C, D of the outputs) at *point* with the signal names.

    Raises
    ------
    AnalysisError
        Unknown input names, wrong sizes or non-finite operating-point values, or a
        derivative output whose size differs from the state.

    See Also
    --------
    linearise : The same as a named python-control ``StateSpace``.
    finite_difference_jacobians : The independent numerical cross-check.
    linearise_along : Along a trajectory.
    """
    function, layouts = model_function(function)
    inputs = (inputs,) if isinstance(inputs, str) else tuple(inputs)
    names = _io_names(function, "in")
    for n in (states, *inputs):
        if n not in names:
            raise AnalysisError(f"{function.name()}: no input {n!r}; inputs are {names}")
    if states in inputs:
        raise AnalysisError(f"{states!r} cannot be both the state and an input")
    derivative = _resolve_output(function, derivative)
    nx = function.numel_in(names.index(states))
    if function.numel_out(_io_names(function, "out").index(derivative)) != nx:
        raise AnalysisError(f"{function.name()}: output {derivative!r} is not the size of state {states!r}")
    num = _numeric_point(function, point)
    jac = _jacobian_function(function, states, inputs, derivative, outputs)
    vals = jac.call({k: ca.DM(v) for k, v in num.items()})
    mats: list[np.ndarray] = [
        np.asarray(ca.densify(vals[k]), dtype=float).reshape(vals[k].shape) for k in "ABCD"
    ]
    A, B, C, D = mats
    sn, iname, oname = _all_names(
        function, layouts, states, inputs, outputs, (state_names, input_names, output_names), C.shape[0]
    )
    return LinearisationResult(
        A=_freeze(A),
        B=_freeze(B),
        C=_freeze(C),
        D=_freeze(D),
        point=num,
        state_names=sn,
        input_names=iname,
        output_names=oname,
        function_name=function.name(),
        residual=_freeze(np.asarray(vals["f"], dtype=float).ravel()),
    )


def _default_vector(value: Any, lay: Layout | None, size: int, what: str) -> np.ndarray:
    if value is not None:
        return np.asarray(value, dtype=float).ravel()
    if lay is not None:
        return lay.defaults
    if size == 0 or what == "u0":
        return np.zeros(size)
    raise AnalysisError(f"{what} is needed: the model has no {what[0]} layout with defaults")


def linearise(
    ode: Any,
    x0: Any = None,
    u0: Any = None,
    p0: Any = None,
    *,
    states: Sequence[str] | Layout | None = None,
    inputs: Sequence[str] | Layout | None = None,
    outputs: Sequence[str] | ca.Function | None = None,
    output_names: Sequence[str] | Layout | None = None,
    equilibrium: bool = True,
    tol: float = 1e-8,
) -> Any:
    """Linearise a model ``ode(x, u, p) -> xdot`` into a named ``control.StateSpace``.

    Parameters
    ----------
    ode : casadi.Function or model object
        ``casadi.Function('ode', [x, u, p], [xdot], ['x', 'u', 'p'], ['xdot'])``, or a
        model carrying it and its layouts (``MechanicalModel``, ``ADRCLoop``, ...).
    x0, u0, p0 : array_like, optional
        Operating point (defaults: the layouts' defaults; ``u0`` = 0).
    states, inputs : sequence of str or Layout, optional
        Names of x and u (default: the model's layouts).
    outputs : sequence of str or casadi.Function, optional
        ``None``: y = x. State names: those states. A Function ``y(x, u, p)``: its
        (concatenated) outputs.
    output_names : sequence of str or Layout, optional
        Names of the outputs of an output Function.
    equilibrium : bool
        Require ``|f(x0, u0, p0)| <= tol·max(1, |x0|, |u0|)`` (an LTI model about a
        non-stationary point drops the drift; pass False to accept that knowingly).
    tol : float
        Equilibrium tolerance.

    Returns
    -------
    control.StateSpace
        With ``states=``, ``inputs=``, ``outputs=`` names and the Function's name.

    Raises
    ------
    AnalysisError
        A Function without inputs ``x``, ``u``, ``p``, a point of the wrong size, unknown
        output names, or a point that is not an equilibrium.

    See Also
    --------
    linearise_function : The Jacobians of any Function, with their operating point.
    finite_difference_jacobians : The independent numerical cross-check.
    dmeda_ctrl.analysis.stability_analysis.stability : Eigenvalues of the result.
    dmeda_ctrl.analysis.stability_analysis.stability_margins : Margins of a loop transfer function.

    Examples
    --------
    A damped mass-spring (m = 2 kg, k = 8 N/m, c = 1 N·s/m) at rest:

    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, v, F = ca.SX.sym("x"), ca.SX.sym("v"), ca.SX.sym("F")
    >>> model = dc.LagrangianSystem(x, v, kinetic=v**2, potential=4.0 * x**2,
    ...                             dissipation=0.5 * v**2, inputs=F).derive()
    >>> sys = dc.linearise(model)
    >>> sys.A.tolist(), sys.B.ravel().tolist()
    ([[0.0, 1.0], [-4.0, -0.5]], [0.0, 0.5])
    >>> sys.state_labels, sys.input_labels
    (['x', 'v'], ['F'])

    Away from an equilibrium the drift would be dropped silently, so it is refused:

    >>> dc.linearise(model, x0=[1.0, 0.0])
    Traceback (most recent call last):
    ...
    dmeda_ctrl.errors.AnalysisError: ...not an equilibrium...
    """
    fn, layouts = model_function(ode)
    names = _io_names(fn, "in")
    if sorted(names) != ["p", "u", "x"]:
        raise AnalysisError(
            f"linearise needs a Function with inputs x, u, p (got {names}); use linearise_function otherwise"
        )
    sizes = {n: fn.numel_in(names.index(n)) for n in names}
    point = {
        "x": _default_vector(x0, layouts.get("x"), sizes["x"], "x0"),
        "u": _default_vector(u0, layouts.get("u"), sizes["u"], "u0"),
        "p": _default_vector(p0, layouts.get("p"), sizes["p"], "p0"),
    }
    select = None if outputs is None or isinstance(outputs, ca.Function) else list(outputs)
    lin = linearise_function(
        fn,
        point,
        states="x",
        inputs=("u",),
        outputs=outputs if isinstance(outputs, ca.Function) else None,
        state_names=_names_for(states, layouts, ["x"]),
        input_names=_names_for(inputs, layouts, ["u"]),
        output_names=output_names,
    )
    scale = max(1.0, float(np.abs(point["x"]).max(initial=0.0)), float(np.abs(point["u"]).max(initial=0.0)))
    drift = float(np.abs(lin.residual).max(initial=0.0))
    if equilibrium and not drift <= tol * scale:
        raise AnalysisError(
            f"{fn.name()}: the point is not an equilibrium (max |xdot| = {drift:.3g}); "
            "pass equilibrium=False to linearise about it anyway"
        )
    if select is not None:
        lin = lin.submodel(outputs=select)
    return lin.to_statespace()


def linearise_along(
    function: ca.Function, t: Sequence[float], point_at: Callable[[float], Mapping[str, Any]], **kwargs: Any
) -> TimeVaryingLinearisation:
    """Linearise *function* at ``point_at(t_k)`` for every sample time ``t_k``.

    Parameters
    ----------
    function : casadi.Function or model object
        As in :func:`linearise_function`.
    t : sequence of float
        Sample times (at least one, finite).
    point_at : callable
        ``point_at(t) -> operating point mapping`` (e.g. the reference state at t).
    **kwargs
        Passed to :func:`linearise_function` (states, inputs, outputs, names).

    Returns
    -------
    TimeVaryingLinearisation
        One ``(A_k, B_k)`` per sample time, with the times and the names.

    See Also
    --------
    linearise_function : At one point.
    """
    times = np.asarray(t, dtype=float).ravel()
    if times.size == 0:
        raise AnalysisError("linearise_along needs at least one sample time")
    if not np.all(np.isfinite(times)):
        raise AnalysisError("linearise_along: sample times must be finite")
    models = tuple(linearise_function(function, point_at(float(tk)), **kwargs) for tk in times)
    return TimeVaryingLinearisation(t=_freeze(times), models=models)
