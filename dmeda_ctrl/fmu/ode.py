"""Any CasADi model as a :class:`~.spec.ModelSpec`: ``ode(x, u, p) -> xdot`` plus names.

The model is a ``casadi.Function('ode', [x, u, p], [xdot])`` (or ``[t, x, u, p]`` for a
time-varying one: a first scalar input called ``t``), or any object with an ``ode()``
method returning such a Function and ``states``/``inputs``/``parameters`` Layouts (the
shape of :class:`dmeda_ctrl.models.lagrange.MechanicalModel`).  Names come as
:class:`~dmeda_ctrl.layouts.Layout` objects (names, units, descriptions, defaults) or as
plain lists of names; ``start`` and ``units`` mappings override start values and units by
name.  Every problem is one line naming the argument it is about.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca

from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.layouts import Layout, Signal, layout

from .spec import FMUVariable, ModelSpec

__all__ = ["model_spec", "model_parts", "NamedSignals"]

#: What a variable group may be given as: a Layout, or a sequence of names / Signals /
#: ``(name, unit, description, default)`` tuples.
NamedSignals = Layout | Sequence[Any]


def model_parts(model: Any) -> tuple[ca.Function, dict[str, Any]]:
    """The ``ode`` Function of *model* and the name layouts it carries.

    Parameters
    ----------
    model : casadi.Function or object
        An ``ode`` Function, or an object with ``ode()`` and ``states``/``inputs``/
        ``parameters`` (Layouts or name sequences; ``state_names`` etc. also work).

    Returns
    -------
    tuple
        ``(ode, {"states": ..., "inputs": ..., "parameters": ...})`` (absent groups omitted).
    """
    if isinstance(model, ca.Function):
        return model, {}
    maker = getattr(model, "ode", None)
    if not callable(maker):
        raise FMUInputError(
            f"ode: expected a casadi.Function ode(x, u, p) or a model with an ode() method, "
            f"got {type(model).__name__}"
        )
    try:
        ode = maker()
    except (RuntimeError, ValueError, TypeError) as exc:
        raise FMUInputError(f"ode: {type(model).__name__}.ode() failed: {exc}") from exc
    if not isinstance(ode, ca.Function):
        raise FMUInputError(f"ode: {type(model).__name__}.ode() must return a casadi.Function")
    found: dict[str, Any] = {}
    for group in ("states", "inputs", "parameters"):
        for attr in (group, f"{group[:-1]}_layout", f"{group[:-1]}_names"):
            value = getattr(model, attr, None)
            if isinstance(value, Layout) or (
                isinstance(value, Sequence) and not isinstance(value, str) and value is not None
            ):
                found[group] = value
                break
    return ode, found


def _entries(arg: str, entries: NamedSignals | None, size: int) -> list[tuple[Signal, bool]]:
    """Signals of one group with a flag "a default value was given"."""
    if entries is None:
        if size == 0:
            return []
        raise FMUInputError(f"{arg}: names are required ({size} entries; a list of names or a Layout)")
    if isinstance(entries, str):
        raise FMUInputError(f"{arg}: give a list of names or a Layout, not the string {entries!r}")
    items = list(entries.signals) if isinstance(entries, Layout) else list(entries)
    try:
        lay = layout(arg, items)
    except (ModelError, TypeError) as exc:
        raise FMUInputError(f"{arg}: {exc}") from None
    if lay.size != size:
        raise FMUInputError(f"{arg}: {lay.size} names given for a model vector of {size} entries")
    given = [not isinstance(e, str) and (isinstance(e, Signal) or len(e) >= 4) for e in items]
    return list(zip(lay.signals, given))


def _check_keys(arg: str, mapping: Mapping[str, Any] | None, valid: Sequence[str]) -> dict[str, Any]:
    if mapping is None:
        return {}
    if not isinstance(mapping, Mapping):
        raise FMUInputError(f"{arg}: must be a mapping name -> value, got {type(mapping).__name__}")
    for key in mapping:
        if key not in valid:
            close = difflib.get_close_matches(str(key), list(valid), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise FMUInputError(f"{arg}: unknown variable {key!r}{hint}")
    return dict(mapping)


def _signature(arg: str, f: Any, sizes: Sequence[int] | None = None) -> bool:
    """Check ``f(x, u, p)`` / ``f(t, x, u, p)``; return whether it takes the time."""
    if not isinstance(f, ca.Function):
        raise FMUInputError(f"{arg}: expected a casadi.Function, got {type(f).__name__}")
    timed = f.n_in() == 4 and f.name_in(0) == "t" and f.numel_in(0) == 1
    if f.n_in() != 3 and not timed:
        raise FMUInputError(
            f"{arg}: must take (x, u, p) or (t, x, u, p) with a scalar first input named 't'; "
            f"{f.name()!r} takes {f.n_in()} inputs {list(f.name_in())}"
        )
    for i in range(f.n_in()):
        if min(f.size1_in(i), f.size2_in(i)) > 1:
            raise FMUInputError(f"{arg}: input {f.name_in(i)!r} must be a vector, got {f.size_in(i)}")
    if sizes is not None:
        got = [f.numel_in(i) for i in range(int(timed), f.n_in())]
        if got != list(sizes):
            raise FMUInputError(f"{arg}: takes (x, u, p) of sizes {got}, the ode takes {list(sizes)}")
    return timed


def _output_names(outputs: Any) -> tuple[ca.Function | None, NamedSignals | None]:
    if outputs is None:
        return None, None
    if isinstance(outputs, tuple) and len(outputs) == 2:
        return outputs[0], outputs[1]
    if not isinstance(outputs, ca.Function):
        raise FMUInputError(
            f"outputs: expected a casadi.Function y(x, u, p) or (Function, names), got {type(outputs).__name__}"
        )
    for i in range(outputs.n_out()):
        if outputs.numel_out(i) != 1:
            raise FMUInputError(
                f"outputs: output {outputs.name_out(i)!r} has {outputs.numel_out(i)} entries; "
                "pass (Function, names) to name them one by one"
            )
    return outputs, list(outputs.name_out())


def _evaluate(ode: ca.Function, out_fn: ca.Function | None, sizes: Sequence[int]) -> ca.Function:
    """``dmeda_eval(t, x, u, p) -> (xdot, y)`` from the user's Functions."""
    kinds: tuple[Any, ...] = (ca.SX, ca.MX)
    for sym in kinds:
        t = sym.sym("t")
        args = [sym.sym(n, k) for n, k in zip(("x", "u", "p"), sizes)]
        try:
            xdot: Any = ode(*([t] if ode.n_in() == 4 else []), *args)
            ys: list[Any] = (
                [] if out_fn is None else list(out_fn.call([*([t] if out_fn.n_in() == 4 else []), *args]))
            )
        except RuntimeError:
            if sym is ca.MX:
                raise
            continue
        y = ca.vertcat(*[ca.vec(v) for v in ys]) if ys else sym(0, 1)
        return ca.Function("dmeda_eval", [t, *args], [ca.vec(xdot), y], ["t", "x", "u", "p"], ["xdot", "y"])
    raise AssertionError("unreachable")


def _group(
    arg: str,
    entries: list[tuple[Signal, bool]],
    start: Mapping[str, Any],
    units: Mapping[str, Any],
    need_default: bool,
) -> tuple[FMUVariable, ...]:
    out = []
    for sig, has_default in entries:
        value = start.get(sig.name, sig.default)
        if need_default and sig.name not in start and not has_default:
            raise FMUInputError(
                f"{arg}: no default value for {sig.name!r}; give start={{{sig.name!r}: ...}} or a Layout with defaults"
            )
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise FMUInputError(f"start: value of {sig.name!r} must be a number, got {value!r}") from None
        unit = units.get(sig.name, sig.unit)
        if not isinstance(unit, str):
            raise FMUInputError(f"units: unit of {sig.name!r} must be a string, got {unit!r}")
        out.append(FMUVariable(sig.name, value, sig.description, unit, sig.minimum, sig.maximum))
    return tuple(out)


def model_spec(
    ode: Any,
    *,
    states: NamedSignals | None = None,
    inputs: NamedSignals | None = None,
    parameters: NamedSignals | None = None,
    outputs: Any = None,
    start: Mapping[str, float] | None = None,
    units: Mapping[str, str] | None = None,
    identifier: str = "dmeda_model",
    description: str = "",
    start_time: float = 0.0,
    stop_time: float = 10.0,
) -> ModelSpec:
    """The :class:`ModelSpec` of a user model ``ode(x, u, p) -> xdot``.

    Parameters
    ----------
    ode : casadi.Function or model object
        ``ode(x, u, p) -> xdot`` (or ``ode(t, x, u, p)``), or an object with ``ode()`` and
        ``states``/``inputs``/``parameters`` Layouts (explicit arguments win).
    states, inputs, parameters : Layout or sequence, optional
        Names (or Signals / ``(name, unit, description, default)`` tuples) of x, u, p.
        Parameters given as bare names need a value in *start*.
    outputs : casadi.Function or (Function, names), optional
        ``y(x, u, p)`` with scalar outputs named by the Function's output names, or one
        vector output with a list of names / a Layout.
    start : mapping, optional
        Start values of states and inputs, defaults of parameters, by name.
    units : mapping, optional
        Units by name (FMI notation: ``m``, ``rad/s``, ``N.m``, ``kg.m2``).
    identifier : str
        FMI model identifier (C identifier).
    description : str
        One line for the modelDescription (default: from the Function's name).
    start_time, stop_time : float
        Default experiment [s].

    Returns
    -------
    ModelSpec
        The variables, their names, units and start values, and the Functions the FMU's C
        code is generated from.

    Raises
    ------
    FMUInputError
        Wrong shapes, missing or colliding names, illegal names or units, unknown names in
        *start*/*units*: one line naming the argument.
    """
    ode, carried = model_parts(ode)
    _signature("ode", ode)
    timed = ode.n_in() == 4
    sizes = [ode.numel_in(i) for i in range(int(timed), ode.n_in())]
    if ode.n_out() != 1 or ode.numel_out(0) != sizes[0]:
        raise FMUInputError(
            f"ode: must return one output xdot with {sizes[0]} entries (as many as x), "
            f"{ode.name()!r} returns {[ode.numel_out(i) for i in range(ode.n_out())]}"
        )
    out_fn, out_names = _output_names(outputs)
    if out_fn is not None:
        _signature("outputs", out_fn, sizes)
    given = {"states": states, "inputs": inputs, "parameters": parameters}
    groups = {
        g: _entries(g, v if v is not None else carried.get(g), n) for (g, v), n in zip(given.items(), sizes)
    }
    groups["outputs"] = _entries("outputs", out_names, 0 if out_fn is None else _n_out(out_fn))
    settable = [s.name for g in ("states", "inputs", "parameters") for s, _ in groups[g]]
    start_map = _check_keys("start", start, settable)
    unit_map = _check_keys("units", units, settable + [s.name for s, _ in groups["outputs"]])
    made = {g: _group(g, e, start_map, unit_map, g == "parameters") for g, e in groups.items()}
    return ModelSpec(
        identifier,
        description or f"{ode.name()} (exported by dmeda_ctrl)",
        made["states"],
        made["inputs"],
        made["parameters"],
        made["outputs"],
        _evaluate(ode, out_fn, sizes),
        stop_time=float(stop_time),
        start_time=float(start_time),
    )


def _n_out(f: ca.Function) -> int:
    return sum(f.numel_out(i) for i in range(f.n_out()))
