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
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.layouts import Layout

__all__ = [
    "LinearisationResult",
    "TimeVaryingLinearisation",
    "linearise",
    "linearise_function",
    "model_function",
    "linearise_along",
    "finite_difference_jacobians",
    "function_jacobians",
]


def _freeze(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class LinearisationResult:
    """Linear model ``ẋ = A δx + B δu``, ``y = C δx + D δu`` about an operating point.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        State-space matrices (read-only).
    point : dict
        The operating point: every input of the Function by name (numpy arrays).
    state_names, input_names, output_names : tuple of str
        Signal names (used by :meth:`to_statespace`).
    function_name : str
        Name of the linearised :class:`casadi.Function`.
    residual : numpy.ndarray
        ``f`` evaluated at the point (zero at an equilibrium; along a trajectory it is the
        nominal motion).

    See Also
    --------
    linearise_function : Builds it.
    linearise : The same as a python-control ``StateSpace``.

    Examples
    --------
    >>> from dmeda_ctrl.analysis.linearisation import linearise_function
    >>> from dmeda_ctrl.models.plant import plant_model
    >>> plant = plant_model()
    >>> point = {"x": [0, 0, 0, 0.5, 0], "u": [0, 0], "p": plant.p0, "w": [0] * 5}
    >>> lin = linearise_function(plant, point, states="x", inputs=("u",))
    >>> lin.A.shape, lin.input_names
    ((5, 5), ('tau_r', 'tau_l'))
    >>> lin.to_statespace().nstates
    5
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    point: dict[str, np.ndarray]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    function_name: str = ""
    residual: np.ndarray = field(default_factory=lambda: _freeze(np.zeros(0)))

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A (sorted by real part, then imaginary part)."""
        ev = np.linalg.eigvals(self.A) if self.A.size else np.zeros(0, complex)
        return ev[np.lexsort((ev.imag, ev.real))]

    def to_statespace(self) -> Any:
        """The model as a :class:`control.StateSpace` with named states, inputs, outputs.

        Returns
        -------
        control.StateSpace
            Signal names from :attr:`state_names` etc. (the model's layouts when a model
            object was linearised).
        """
        import control

        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.state_names),
            inputs=list(self.input_names),
            outputs=list(self.output_names),
            name=self.function_name or None,
        )

    def submodel(
        self, inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None
    ) -> LinearisationResult:
        """Keep only the named inputs / outputs (states are kept).

        Parameters
        ----------
        inputs, outputs : sequence of str, optional
            Names to keep (default: all).

        Returns
        -------
        LinearisationResult
            The same point with fewer columns of B/D and rows of C/D.
        """
        iin = _indices(self.input_names, inputs, "input")
        iout = _indices(self.output_names, outputs, "output")
        return LinearisationResult(
            A=self.A,
            B=_freeze(self.B[:, iin]),
            C=_freeze(self.C[iout, :]),
            D=_freeze(self.D[np.ix_(iout, iin)]),
            point=self.point,
            state_names=self.state_names,
            input_names=tuple(self.input_names[i] for i in iin),
            output_names=tuple(self.output_names[i] for i in iout),
            function_name=self.function_name,
            residual=self.residual,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON).

        Returns
        -------
        dict
            The matrices as lists, the names and the operating point (JSON-ready).
        """
        return {
            "function": self.function_name,
            "A": self.A,
            "B": self.B,
            "C": self.C,
            "D": self.D,
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "eigenvalues": self.eigenvalues,
            "point": dict(self.point.items()),
        }


def _indices(names: Sequence[str], wanted: Sequence[str] | None, kind: str) -> list[int]:
    if wanted is None:
        return list(range(len(names)))
    out = []
    for w in wanted:
        if w not in names:
            raise AnalysisError(f"unknown {kind} {w!r}; available: {', '.join(names)}")
        out.append(list(names).index(w))
    return out


@dataclass(frozen=True)
class TimeVaryingLinearisation:
    """Linearisations sampled along a trajectory.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times.
    models : tuple of LinearisationResult
        One linear model per sample.
    """

    t: np.ndarray
    models: tuple[LinearisationResult, ...]

    @property
    def A(self) -> np.ndarray:
        """Stack of A matrices, shape (len(t), n, n)."""
        return np.stack([m.A for m in self.models])

    @property
    def B(self) -> np.ndarray:
        """Stack of B matrices, shape (len(t), n, m)."""
        return np.stack([m.B for m in self.models])

    def max_variation(self) -> float:
        """Largest entry-wise deviation of A and B from their first sample.

        Returns
        -------
        float
            0 for a time-invariant linearisation; compare with the size of A and B.
        """
        dA = np.abs(self.A - self.A[0]).max(initial=0.0)
        dB = np.abs(self.B - self.B[0]).max(initial=0.0)
        return float(max(dA, dB))

    def is_time_invariant(self, tol: float = 1e-9) -> bool:
        """True when A and B are constant along the trajectory (relative to their size).

        Parameters
        ----------
        tol : float
            Relative tolerance.

        Returns
        -------
        bool
            When True, one LTI model describes the whole trajectory.
        """
        scale = max(1.0, float(np.abs(self.A[0]).max(initial=0.0)), float(np.abs(self.B[0]).max(initial=0.0)))
        return self.max_variation() <= tol * scale


def _io_names(function: ca.Function, kind: str) -> list[str]:
    n = function.n_in() if kind == "in" else function.n_out()
    get = function.name_in if kind == "in" else function.name_out
    return [get(i) for i in range(n)]


def _signal_names(given: Sequence[str] | None, base: str, n: int, what: str) -> tuple[str, ...]:
    if given is None:
        return tuple(f"{base}[{i}]" for i in range(n)) if n > 1 else (base,)
    names = tuple(str(g) for g in given)
    if len(names) != n:
        raise AnalysisError(f"{what} has {n} entries but {len(names)} names were given")
    return names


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
    linearise_function : The exact Jacobians it checks.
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
