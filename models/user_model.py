"""A user's model with names, its ADRC controller settings and its ``--config`` file.

* :class:`NamedModel` — ``ode(x, u, p) -> xdot`` with named :class:`~dmeda_ctrl.layouts.Layout`
  objects for x, u, p (what :func:`~.adrc.adrc_controller` and
  :func:`dmeda_ctrl.analysis.linearise` read), built by :func:`named_model` from what a
  model file returns (:func:`~.model_file.model_arguments`). Parameters given as bare
  names without a start value are *undefined*: they must be set before use.
* :func:`set_parameters` — parameters by name with "did you mean", finiteness and the
  declared bounds checked.
* :class:`ControllerSpec` — the ADRC settings (``--output``, ``--control-input``, ``--b0``,
  ``--controller-bandwidth``, ``--observer-bandwidth`` or a ``[controller]`` table).
* :func:`load_model_config` — a model's TOML file: ``[controller]``, ``[parameters]``,
  ``[x0]``, ``[u0]``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import read_toml_file
from dmeda_ctrl.layouts import Layout, Signal, layout
from dmeda_ctrl.options import require_finite

__all__ = [
    "NamedModel",
    "named_model",
    "set_parameters",
    "ControllerSpec",
    "ModelConfig",
    "load_model_config",
]

_GROUPS = (("states", "x", "state"), ("inputs", "u", "input"), ("parameters", "p", "parameter"))


def _hint(name: str, valid: Sequence[str]) -> str:
    close = difflib.get_close_matches(str(name), list(valid), n=1)
    return f"; did you mean {close[0]!r}?" if close else f"; valid: {', '.join(valid) or '(none)'}"


@dataclass(frozen=True, eq=False)
class NamedModel:
    """``ode(x, u, p) -> xdot`` with named layouts.

    Attributes
    ----------
    f : casadi.Function
        ``ode(x, u, p) -> xdot`` (inputs named ``x``, ``u``, ``p``).
    states, inputs, parameters : Layout
        Names, units, defaults (and bounds) of x, u, p (layout names ``x``, ``u``, ``p``).
    undefined : tuple of str
        Parameters without a default value (their layout default is a placeholder 0).
    output_function : casadi.Function or None
        ``y(x, u, p)`` when the model file gave ``outputs``.
    description : str
        One line about the model.
    """

    f: ca.Function
    states: Layout
    inputs: Layout
    parameters: Layout
    undefined: tuple[str, ...] = ()
    output_function: ca.Function | None = None
    description: str = ""

    def ode(self) -> ca.Function:
        """The model Function (:attr:`f`).

        Returns
        -------
        casadi.Function
            ``f(x, u, p) -> xdot``.
        """
        return self.f

    @property
    def p0(self) -> Any:
        """Default parameter vector."""
        return self.parameters.defaults

    def with_parameters(self, values: Mapping[str, Any], where: str = "--set") -> NamedModel:
        """A copy whose parameter defaults are *values* (:func:`set_parameters`).

        Parameters
        ----------
        values : mapping
            ``name -> value``.
        where : str
            Source of the values, for messages.

        Returns
        -------
        NamedModel
            The same model; only the parameter defaults change.
        """
        lay = set_parameters(self.parameters, values, where)
        left = tuple(n for n in self.undefined if n not in values)
        return dataclasses.replace(self, parameters=lay, undefined=left)

    def require_defined(self, where: str) -> None:
        """Raise if a parameter still has no value.

        Parameters
        ----------
        where : str
            The model, for the message.

        Raises
        ------
        ModelError
            Naming every undefined parameter.
        """
        if self.undefined:
            names = ", ".join(repr(n) for n in self.undefined)
            raise ModelError(
                f"{where}: parameter(s) {names} have no default value; set them with --set NAME=VALUE, "
                "[parameters] in --config, or give the model start values / a Layout with defaults"
            )


def set_parameters(
    lay: Layout, values: Mapping[str, Any], where: str = "--set", what: str = "parameter"
) -> Layout:
    """*lay* with new defaults by name: unknown names, non-finite values, bounds checked.

    Parameters
    ----------
    lay : Layout
        The parameter layout.
    values : mapping
        ``name -> value`` (numbers or numeric strings).
    where : str
        Source of the values, for messages.
    what : str
        What an entry is, for messages.

    Returns
    -------
    Layout
        A copy of *lay*; the given names get the new defaults.

    Raises
    ------
    ModelError
        An unknown name ("did you mean"), a value that is not a finite number, or one outside
        the parameter's declared ``[minimum, maximum]``.
    """
    clean: dict[str, float] = {}
    for name, value in values.items():
        if name not in lay.names:
            raise ModelError(f"{where}: unknown {what} {name!r}{_hint(name, lay.names)}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"{where}: {name} must be a number, got {value!r}") from None
        require_finite(f"{where}: {name}", v, ModelError)
        sig = lay.signal(name)
        lo, hi = sig.minimum, sig.maximum
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ModelError(
                f"{where}: {name} = {v:g} lies outside its bounds [{'-inf' if lo is None else f'{lo:g}'}, "
                f"{'inf' if hi is None else f'{hi:g}'}]"
            )
        clean[name] = v
    return lay.with_defaults(clean) if clean else lay


def _entries(arg: str, entries: Any, size: int, where: str) -> tuple[list[Signal], list[bool]]:
    if entries is None:
        if size == 0:
            return [], []
        raise ModelError(f"{where}: {arg} names are required ({size} entries; a list of names or a Layout)")
    if isinstance(entries, str):
        raise ModelError(f"{where}: {arg}: give a list of names or a Layout, not the string {entries!r}")
    items = list(entries.signals) if isinstance(entries, Layout) else list(entries)
    try:
        lay = layout(arg, items)
    except (ModelError, TypeError) as exc:
        raise ModelError(f"{where}: {arg}: {exc}") from None
    if lay.size != size:
        raise ModelError(f"{where}: {arg}: {lay.size} names given for a model vector of {size} entries")
    given = [not isinstance(e, str) and (isinstance(e, Signal) or len(e) >= 4) for e in items]
    return list(lay.signals), given


def _ode_function(value: Any, where: str) -> tuple[ca.Function, dict[str, Any]]:
    """The ode Function (re-wrapped with inputs x, u, p) and the layouts the object carries."""
    carried: dict[str, Any] = {}
    fn = value
    if not isinstance(value, ca.Function):
        maker = getattr(value, "ode", None)
        if not callable(maker):
            raise ModelError(f"{where}: 'ode' must be a casadi.Function or a model with ode()")
        try:
            fn = maker()
        except (RuntimeError, ValueError, TypeError) as exc:
            raise ModelError(f"{where}: {type(value).__name__}.ode() failed: {exc}") from exc
        for group, _, _ in _GROUPS:
            lay = getattr(value, group, None)
            if isinstance(lay, Layout):
                carried[group] = lay
    if not isinstance(fn, ca.Function):
        raise ModelError(f"{where}: ode() must return a casadi.Function, got {type(fn).__name__}")
    if fn.n_in() != 3 or fn.n_out() != 1 or fn.numel_out(0) != fn.numel_in(0):
        raise ModelError(
            f"{where}: the model must be ode(x, u, p) -> xdot (a time-varying ode(t, x, u, p) has no "
            f"operating point); {fn.name()!r} takes {fn.n_in()} inputs {list(fn.name_in())}"
        )
    if list(fn.name_in()) != ["x", "u", "p"]:
        syms = [ca.MX.sym(n, fn.numel_in(i)) for i, n in enumerate("xup")]
        fn = ca.Function(fn.name(), syms, [ca.vec(fn(*syms))], ["x", "u", "p"], ["xdot"])
    return fn, carried


def named_model(arguments: Mapping[str, Any], where: str = "model") -> NamedModel:
    """A :class:`NamedModel` from export_model-style arguments (:func:`~.model_file.model_arguments`).

    Parameters
    ----------
    arguments : mapping
        ``ode`` and optionally ``states``, ``inputs``, ``parameters`` (Layouts or names /
        ``(name, unit, description, default)`` tuples), ``start`` (values by name),
        ``units`` (by name), ``outputs`` (a Function ``y(x, u, p)``), ``description``.
        FMU-only keys (``step``, ``identifier``, ``start_time``, ``stop_time``) are ignored.
    where : str
        The source, for messages.

    Returns
    -------
    NamedModel
        The model Function with the names and defaults of its states, inputs and parameters.

    Raises
    ------
    ModelError
        A Function of the wrong signature, missing or miscounted names, unknown names in
        ``start``/``units``.
    """
    fn, carried = _ode_function(arguments["ode"], where)
    start = dict(arguments.get("start") or {})
    units = dict(arguments.get("units") or {})
    lays: dict[str, Layout] = {}
    undefined: list[str] = []
    for (group, key, title), i in zip(_GROUPS, range(3)):
        given = arguments.get(group)
        signals, has = _entries(
            group, given if given is not None else carried.get(group), fn.numel_in(i), where
        )
        made = []
        for sig, ok in zip(signals, has):
            if group == "parameters" and not ok and sig.name not in start:
                undefined.append(sig.name)
            unit = units.get(sig.name, sig.unit)
            if not isinstance(unit, str):
                raise ModelError(f"{where}: units: unit of {sig.name!r} must be a string, got {unit!r}")
            made.append(dataclasses.replace(sig, unit=unit))
        lays[key] = Layout(key, tuple(made), title=title)
    settable = [n for k in "xup" for n in lays[k].names]
    for mapping, arg in ((start, "start"), (units, "units")):
        for name in mapping:
            if name not in settable:
                raise ModelError(f"{where}: {arg}: unknown variable {name!r}{_hint(name, settable)}")
    for k in "xup":
        own = {n: v for n, v in start.items() if n in lays[k].names}
        if own:
            lays[k] = (
                set_parameters(lays[k], own, f"{where}: start") if k == "p" else _with(lays[k], own, where)
            )
    out = arguments.get("outputs")
    out_fn = out[0] if isinstance(out, tuple) else out
    if out_fn is not None and not isinstance(out_fn, ca.Function):
        raise ModelError(
            f"{where}: outputs must be a casadi.Function y(x, u, p), got {type(out_fn).__name__}"
        )
    return NamedModel(
        f=fn,
        states=lays["x"],
        inputs=lays["u"],
        parameters=lays["p"],
        undefined=tuple(undefined),
        output_function=out_fn,
        description=str(arguments.get("description") or fn.name()),
    )


def _with(lay: Layout, values: Mapping[str, Any], where: str) -> Layout:
    try:
        return lay.with_defaults({n: float(v) for n, v in values.items()})
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{where}: start: {exc}") from None


@dataclass(frozen=True)
class ControllerSpec:
    """Settings of the linear ADRC loop that closes a model (:func:`~.adrc.adrc_controller`).

    Attributes
    ----------
    output : str, optional
        The controlled state.
    control_input : str, optional
        The plant input the controller drives (default: the only one).
    b0 : float, optional
        Nominal input gain of the channel.
    controller_bandwidth, observer_bandwidth : float, optional
        ω_c and ω_o [rad/s] (ω_o defaults to 5 ω_c).
    kind : str
        ``"adrc"`` (the only kind).
    """

    output: str | None = None
    control_input: str | None = None
    b0: float | None = None
    controller_bandwidth: float | None = None
    observer_bandwidth: float | None = None
    kind: str = "adrc"

    def __post_init__(self) -> None:
        if self.kind != "adrc":
            raise ModelError(f"controller kind must be 'adrc', got {self.kind!r}")
        if self.b0 is not None:
            v = require_finite("b0", self.b0, ModelError)
            if v == 0:
                raise ModelError("b0 must be non-zero")
        for name in ("controller_bandwidth", "observer_bandwidth"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(float(v)) and float(v) > 0):
                raise ModelError(f"{name} must be a finite number > 0, got {v!r}")

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], where: str = "[controller]") -> ControllerSpec:
        """Settings from a table (unknown keys raise with "did you mean").

        Parameters
        ----------
        mapping : mapping
            Keys as the attributes.
        where : str
            The source, for messages.

        Returns
        -------
        ControllerSpec
            Settings the table leaves out keep their defaults (None; ``kind`` ``"adrc"``).
        """
        valid = [f.name for f in dataclasses.fields(cls)]
        for key in mapping:
            if key not in valid:
                raise ModelError(f"{where}: unknown key {key!r}{_hint(key, valid)}")
        return cls(**dict(mapping))

    def merged(self, other: ControllerSpec | None) -> ControllerSpec:
        """These settings with *other*'s given (non-None) ones on top.

        Parameters
        ----------
        other : ControllerSpec, optional
            The overriding settings (e.g. the command line over the config file).

        Returns
        -------
        ControllerSpec
            A new spec; neither input changes.
        """
        if other is None:
            return self
        new = {f.name: getattr(other, f.name) for f in dataclasses.fields(other) if f.name != "kind"}
        return dataclasses.replace(self, **{k: v for k, v in new.items() if v is not None})

    @property
    def given(self) -> bool:
        """True if any setting is given."""
        return any(getattr(self, f.name) is not None for f in dataclasses.fields(self) if f.name != "kind")


@dataclass(frozen=True)
class ModelConfig:
    """A user model's ``--config`` TOML file.

    Attributes
    ----------
    controller : ControllerSpec
        ``[controller]``.
    parameters, x0, u0 : dict
        ``[parameters]``, ``[x0]`` (plant states), ``[u0]`` (plant inputs) by name.
    path : str
        The file.
    """

    controller: ControllerSpec = field(default_factory=ControllerSpec)
    parameters: dict[str, Any] = field(default_factory=dict)
    x0: dict[str, Any] = field(default_factory=dict)
    u0: dict[str, Any] = field(default_factory=dict)
    path: str = ""


_SECTIONS = ("controller", "parameters", "x0", "u0")


def load_model_config(path: str | os.PathLike[str]) -> ModelConfig:
    """Read a model's TOML file: ``[controller]``, ``[parameters]``, ``[x0]``, ``[u0]``.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    ModelConfig
        The file's controller settings, parameter values and operating point.

    Raises
    ------
    ModelError
        Unreadable file, invalid TOML, unknown sections or keys, tables of the wrong type.
    """
    p = Path(path)
    data = read_toml_file(p, "configuration file", error=ModelError)
    for key, value in data.items():
        if key not in _SECTIONS:
            raise ModelError(f"{p}: unknown section [{key}]{_hint(key, _SECTIONS)}")
        if not isinstance(value, Mapping):
            raise ModelError(f"{p}: [{key}] must be a table, got {type(value).__name__}")
    return ModelConfig(
        controller=ControllerSpec.from_mapping(data.get("controller", {}), f"{p.name}: [controller]"),
        parameters=dict(data.get("parameters", {})),
        x0=dict(data.get("x0", {})),
        u0=dict(data.get("u0", {})),
        path=str(p),
    )
