"""FMU variables as the master sees them: types, shapes, start values, checked values, buffers.

:func:`describe_variables` turns a model description into :class:`VariableInfo` records
(FMI 2 ``Real``/``Integer`` mapped onto FMI 3 ``Float64``/``Int32``; FMI 3 array shapes
from their dimensions); :func:`check_value` converts a user value for a variable, checking
its type, the integer type's range and the declared ``min``/``max``; :class:`ValueBuffer`
holds the value references and a reusable ctypes value array of one type.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError, FMUInputError

__all__ = ["VariableInfo", "ValueBuffer", "describe_variables", "check_value", "flat_columns", "TYPES"]

_VR = ctypes.c_uint32
_c_size = ctypes.c_size_t

#: Master-side type name -> (ctypes type, NumPy dtype, FMI 3 name, FMI 2 name).
TYPES: dict[str, tuple[Any, Any, str, str | None]] = {
    "Float64": (ctypes.c_double, np.float64, "Float64", "Real"),
    "Float32": (ctypes.c_float, np.float32, "Float32", None),
    "Int8": (ctypes.c_int8, np.int8, "Int8", None),
    "UInt8": (ctypes.c_uint8, np.uint8, "UInt8", None),
    "Int16": (ctypes.c_int16, np.int16, "Int16", None),
    "UInt16": (ctypes.c_uint16, np.uint16, "UInt16", None),
    "Int32": (ctypes.c_int32, np.int32, "Int32", "Integer"),
    "UInt32": (ctypes.c_uint32, np.uint32, "UInt32", None),
    "Int64": (ctypes.c_int64, np.int64, "Int64", None),
    "UInt64": (ctypes.c_uint64, np.uint64, "UInt64", None),
    "Boolean": (ctypes.c_bool, np.bool_, "Boolean", "Boolean"),
    "String": (ctypes.c_char_p, object, "String", "String"),
    "Binary": (ctypes.c_void_p, object, "Binary", None),
}
#: FMI 2 / FMI 3 type names as FMPy reports them -> master-side type name.
_ALIASES = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int64"}
_INT_RANGES = {
    k: (int(np.iinfo(d).min), int(np.iinfo(d).max))
    for k, (_, d, _, _) in TYPES.items()
    if d not in (np.float64, np.float32, np.bool_, object)
}


@dataclass(frozen=True)
class VariableInfo:
    """The master's view of one FMU variable.

    Attributes
    ----------
    name : str
    vr : int
        Value reference.
    type : str
        ``Float64``, ``Float32``, ``Int8`` ... ``UInt64``, ``Boolean``, ``String``,
        ``Binary``, ``Clock`` (FMI 2 ``Real`` is ``Float64``, ``Integer`` is ``Int32``,
        enumerations are ``Int32`` in FMI 2 and ``Int64`` in FMI 3).
    causality, variability : str
    initial : str or None
    shape : tuple of int
        ``()`` for scalars; the (start) dimensions of an FMI 3 array.
    start : object
        Declared start value (parsed), or None.
    min, max : float or None
        Declared bounds (also those of the declared type).
    is_state : bool
        A continuous state (Model Exchange) or the state behind a derivative.
    """

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    initial: str | None
    shape: tuple[int, ...]
    start: Any
    min: float | None
    max: float | None
    is_state: bool = False

    @property
    def size(self) -> int:
        """Number of scalar values (1 for scalars)."""
        return int(np.prod(self.shape)) if self.shape else 1

    @property
    def settable_start(self) -> bool:
        """Whether a start value may be set before initialisation (FMI rules)."""
        if self.variability == "constant" or self.causality in ("independent", "calculatedParameter"):
            return False
        if self.causality in ("input", "parameter", "structuralParameter"):
            return True
        return self.initial in ("exact", "approx")


def _parse_start(text: Any, kind: str, size: int) -> Any:
    if text is None:
        return None
    if kind in ("String", "Binary", "Clock"):
        return text
    parts = str(text).split()
    try:
        if kind == "Boolean":
            vals: list[Any] = [p.lower() in ("true", "1") for p in parts]
        elif kind in ("Float64", "Float32"):
            vals = [float(p) for p in parts]
        else:
            vals = [int(p) for p in parts]
    except ValueError:
        return text
    if size == 1 and len(vals) == 1:
        return vals[0]
    return vals


def _bound(v: Any, attr: str) -> float | None:
    value = getattr(v, attr, None)
    if value is None and getattr(v, "declaredType", None) is not None:
        value = getattr(v.declaredType, attr, None)
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def _shape(v: Any, by_vr: dict[int, Any]) -> tuple[int, ...]:
    dims = getattr(v, "dimensions", None) or []
    shape = []
    for d in dims:
        if d.start is not None:
            shape.append(int(d.start))
        else:
            ref = getattr(d, "variable", None) or by_vr.get(d.valueReference)  # FMPy 0.3.20: no .variable
            if ref is None or ref.start is None:
                raise FMUInputError(f"{v.name}: array dimension without a size")
            shape.append(int(ref.start))
    return tuple(shape)


def describe_variables(md: Any) -> dict[str, VariableInfo]:
    """Every variable of a model description as :class:`VariableInfo`, by name.

    Parameters
    ----------
    md : fmpy.model_description.ModelDescription
        The parsed model description.

    Returns
    -------
    dict
        Name -> VariableInfo.
    """
    states = {d.variable.derivative.name for d in md.derivatives if d.variable.derivative is not None}
    by_vr = {v.valueReference: v for v in md.modelVariables}
    out = {}
    for v in md.modelVariables:
        kind = _ALIASES.get(v.type, v.type)
        if kind == "Int64" and md.fmiVersion.startswith("2"):
            kind = "Int32"
        shape = _shape(v, by_vr)
        size = int(np.prod(shape)) if shape else 1
        out[v.name] = VariableInfo(
            name=v.name,
            vr=int(v.valueReference),
            type=kind,
            causality=v.causality or "local",
            variability=v.variability or "continuous",
            initial=v.initial,
            shape=shape,
            start=_parse_start(v.start, kind, size),
            min=_bound(v, "min"),
            max=_bound(v, "max"),
            is_state=v.name in states,
        )
    return out


def check_value(var: VariableInfo, value: Any, what: str) -> Any:
    """Convert *value* for *var*, checking type, integer range and declared min/max.

    Parameters
    ----------
    var : VariableInfo
        Target variable.
    value : object
        A number, bool, string or (for arrays) a sequence.
    what : str
        Who asks (``"start value of plant.mass"``), for messages.

    Returns
    -------
    object
        The converted value (list for arrays).
    """
    if var.type in ("Clock", "Binary"):
        raise FMUInputError(f"{what}: {var.type} variables cannot be set here")
    if var.size > 1 or isinstance(value, (list, tuple, np.ndarray)):
        items = list(np.asarray(value, dtype=object).ravel())
        if len(items) != var.size:
            raise FMUInputError(
                f"{what}: needs {var.size} values (shape {list(var.shape)}), got {len(items)}"
            )
        return [_check_scalar(var, x, what) for x in items]
    return _check_scalar(var, value, what)


def _check_scalar(var: VariableInfo, value: Any, what: str) -> Any:
    kind = var.type
    if kind == "String":
        return str(value)
    if kind == "Boolean":
        text = str(value).strip().lower()
        if isinstance(value, (bool, np.bool_)) or text in ("true", "false", "1", "0"):
            return text in ("true", "1")
        raise FMUInputError(f"{what}: expected a Boolean (true/false/1/0), got {value!r}")
    if kind in _INT_RANGES:
        try:
            number = float(value)
            if not number.is_integer():
                raise ValueError
            out: Any = int(str(value).strip()) if isinstance(value, str) else int(number)
        except (TypeError, ValueError):
            raise FMUInputError(f"{what}: expected an integer ({kind}), got {value!r}") from None
        lo, hi = _INT_RANGES[kind]
        if not lo <= out <= hi:
            raise FMUInputError(f"{what}: {out} is outside the {kind} range [{lo}, {hi}]")
    else:
        try:
            out = float(value)
        except (TypeError, ValueError):
            raise FMUInputError(f"{what}: expected a number, got {value!r}") from None
        if not math.isfinite(out):
            raise FMUInputError(f"{what}: {value!r} is not a finite number")
    if var.min is not None and out < var.min:
        raise FMUInputError(f"{what}: {out:g} is below the declared minimum {var.min:g}")
    if var.max is not None and out > var.max:
        raise FMUInputError(f"{what}: {out:g} is above the declared maximum {var.max:g}")
    return out


class ValueBuffer:
    """Value references of one type with a reusable value array (allocated once).

    Parameters
    ----------
    variables : sequence of VariableInfo
        Variables of one type (arrays contribute all their elements).

    Attributes
    ----------
    type : str
    n_vr, n_values : int
    view : ndarray
        The values as a NumPy array (object array of str for strings).
    offsets : dict
        Variable name -> slice into :attr:`view`.
    """

    def __init__(self, variables: Sequence[VariableInfo]) -> None:
        kinds = {v.type for v in variables}
        if len(kinds) > 1:
            raise FMUError(f"one buffer holds one type, got {sorted(kinds)}")
        self.type = kinds.pop() if kinds else "Float64"
        self.variables = tuple(variables)
        self.n_vr = len(variables)
        self.n_values = sum(v.size for v in variables)
        ctype, dtype, _, _ = TYPES[self.type]
        self.vr = (_VR * max(self.n_vr, 1))(*[v.vr for v in variables])
        self.values = (ctype * max(self.n_values, 1))()
        self.offsets: dict[str, slice] = {}
        pos = 0
        for v in variables:
            self.offsets[v.name] = slice(pos, pos + v.size)
            pos += v.size
        if dtype is object:
            self.view = np.empty(self.n_values, dtype=object)
        else:
            self.view = np.ctypeslib.as_array(self.values)[: self.n_values]
        self.sizes = (_c_size * max(self.n_values, 1))() if self.type == "Binary" else None

    def __repr__(self) -> str:
        return f"ValueBuffer({self.type}, {[v.name for v in self.variables]})"


def n_states(md: Any, variables: dict[str, VariableInfo]) -> int:
    """Number of continuous states (array derivatives count all their elements)."""
    n = getattr(md, "numberOfContinuousStates", None)
    if n is not None:
        return int(n)
    return sum(variables[d.variable.name].size for d in md.derivatives)


def flat_columns(arrays: Iterable[tuple[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """CSV columns of recorded variables: an array variable ``y`` as ``y[1]``, ``y[2]``, ...

    Parameters
    ----------
    arrays : iterable of (str, ndarray)
        Variable name and its samples (first axis: time; further axes: the array's shape).

    Returns
    -------
    dict
        Column name -> 1-D array (views of the given arrays), in the given order; the
        indices of an array element are 1-based, as in FMI 3 and Modelica.
    """
    out: dict[str, np.ndarray] = {}
    for name, arr in arrays:
        if arr.ndim == 1:
            out[name] = arr
            continue
        flat = arr.reshape(arr.shape[0], -1)
        for j, idx in enumerate(np.ndindex(*arr.shape[1:])):
            out[f"{name}[{','.join(str(i + 1) for i in idx)}]"] = flat[:, j]
    return out
