"""Thin, fast adapters over one FMU instance (FMI 2.0 / 3.0, Model Exchange / Co-Simulation).

One interface for the co-simulation master whatever the FMU is. Instantiation goes through
FMPy's public classes (``FMU2Model``, ``FMU2Slave``, ``FMU3Model``, ``FMU3Slave``: callbacks,
resource location); every other FMI call goes through this module's own ``ctypes`` binding
of the FMU's shared library with the C signatures of the standard, so no private FMPy
attribute is used (the package's declared lower bound, FMPy 0.3.20, and 0.3.32 both pass the
FMU test-suite). Value-reference and value buffers are ctypes arrays allocated once
(:class:`ValueBuffer`), so a communication step costs a handful of foreign calls.

Statuses are named (``Discard``, ``Error``, ...), never shown as numbers. A terminate request
(FMI 3 ``terminateSimulation``, FMI 2 ``fmi2Discard`` with ``fmi2Terminated``, or an event
update asking to terminate) and a discarded step raise :class:`FMUStop`, which the master
turns into a clean early end of the run. FMU log messages are collected (never printed:
``--json`` keeps stdout clean) and appended to errors.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError, FMUInputError

from .reader import FMUHandle

__all__ = [
    "FMUAdapter",
    "FMUStop",
    "EventInfo",
    "ValueBuffer",
    "VariableInfo",
    "adapter_for",
    "check_value",
    "describe_variables",
    "STATUS_NAMES",
]

#: FMI status codes (FMI 2 and 3 share them).
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

_c_bool = ctypes.c_bool
_c_int = ctypes.c_int
_c_double = ctypes.c_double
_c_size = ctypes.c_size_t
_P = ctypes.POINTER
_VR = ctypes.c_uint32

#: Master-side type name -> (ctypes type, NumPy dtype, FMI 3 name, FMI 2 name).
_TYPES: dict[str, tuple[Any, Any, str, str | None]] = {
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
    for k, (_, d, _, _) in _TYPES.items()
    if d not in (np.float64, np.float32, np.bool_, object)
}


class FMUStop(FMUError):
    """The FMU asked to end the run (terminate request) or could not complete a step (discard).

    Attributes
    ----------
    kind : str
        ``"terminate"`` or ``"discard"``.
    t : float
        Last time up to which the FMU's results are valid [s].
    instance : str
        Instance name.
    """

    def __init__(self, message: str, kind: str, t: float, instance: str) -> None:
        super().__init__(message)
        self.kind = kind
        self.t = t
        self.instance = instance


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
        ctype, dtype, _, _ = _TYPES[self.type]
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


@dataclass(frozen=True)
class EventInfo:
    """Result of an event iteration.

    Attributes
    ----------
    terminate : bool
        The FMU asked to terminate.
    values_changed, nominals_changed : bool
        Continuous state values / nominals changed (re-read them).
    next_time : float or None
        Next time event.
    """

    terminate: bool
    values_changed: bool
    nominals_changed: bool
    next_time: float | None


class _EventStruct(ctypes.Structure):
    _fields_ = [
        ("newDiscreteStatesNeeded", _c_int),
        ("terminateSimulation", _c_int),
        ("nominalsOfContinuousStatesChanged", _c_int),
        ("valuesOfContinuousStatesChanged", _c_int),
        ("nextEventTimeDefined", _c_int),
        ("nextEventTime", _c_double),
    ]


def _signatures(fmi3: bool) -> dict[str, list[Any]]:
    """C argument types of the FMI functions called through the own binding."""
    vr, pv, pd = _P(_VR), ctypes.c_void_p, _P(_c_double)
    if fmi3:
        sig: dict[str, list[Any]] = {
            "fmi3DoStep": [pv, _c_double, _c_double, _c_bool] + [_P(_c_bool)] * 3 + [pd],
            "fmi3SetTime": [pv, _c_double],
            "fmi3SetContinuousStates": [pv, pd, _c_size],
            "fmi3GetContinuousStates": [pv, pd, _c_size],
            "fmi3GetContinuousStateDerivatives": [pv, pd, _c_size],
            "fmi3GetEventIndicators": [pv, pd, _c_size],
            "fmi3GetNominalsOfContinuousStates": [pv, pd, _c_size],
            "fmi3CompletedIntegratorStep": [pv, _c_bool, _P(_c_bool), _P(_c_bool)],
            "fmi3EnterEventMode": [pv],
            "fmi3EnterContinuousTimeMode": [pv],
            "fmi3UpdateDiscreteStates": [pv] + [_P(_c_bool)] * 5 + [pd],
            "fmi3EnterInitializationMode": [pv, _c_bool, _c_double, _c_double, _c_bool, _c_double],
            "fmi3ExitInitializationMode": [pv],
            "fmi3GetBinary": [pv, vr, _c_size, _P(_c_size), _P(ctypes.c_void_p), _c_size],
            "fmi3SetBinary": [pv, vr, _c_size, _P(_c_size), _P(ctypes.c_void_p), _c_size],
        }
        for name, (ctype, _, n3, _) in _TYPES.items():
            if name != "Binary":
                sig[f"fmi3Get{n3}"] = [pv, vr, _c_size, _P(ctype), _c_size]
                sig[f"fmi3Set{n3}"] = [pv, vr, _c_size, _P(ctype), _c_size]
        return sig
    sig = {
        "fmi2DoStep": [pv, _c_double, _c_double, _c_int],
        "fmi2GetBooleanStatus": [pv, _c_int, _P(_c_int)],
        "fmi2GetRealStatus": [pv, _c_int, pd],
        "fmi2SetTime": [pv, _c_double],
        "fmi2SetContinuousStates": [pv, pd, _c_size],
        "fmi2GetContinuousStates": [pv, pd, _c_size],
        "fmi2GetDerivatives": [pv, pd, _c_size],
        "fmi2GetEventIndicators": [pv, pd, _c_size],
        "fmi2GetNominalsOfContinuousStates": [pv, pd, _c_size],
        "fmi2CompletedIntegratorStep": [pv, _c_int, _P(_c_int), _P(_c_int)],
        "fmi2EnterEventMode": [pv],
        "fmi2EnterContinuousTimeMode": [pv],
        "fmi2NewDiscreteStates": [pv, _P(_EventStruct)],
        "fmi2SetupExperiment": [pv, _c_int, _c_double, _c_double, _c_int, _c_double],
        "fmi2EnterInitializationMode": [pv],
        "fmi2ExitInitializationMode": [pv],
        "fmi2GetReal": [pv, vr, _c_size, pd],
        "fmi2SetReal": [pv, vr, _c_size, pd],
        "fmi2GetInteger": [pv, vr, _c_size, _P(_c_int)],
        "fmi2SetInteger": [pv, vr, _c_size, _P(_c_int)],
        "fmi2GetBoolean": [pv, vr, _c_size, _P(_c_int)],
        "fmi2SetBoolean": [pv, vr, _c_size, _P(_c_int)],
        "fmi2GetString": [pv, vr, _c_size, _P(ctypes.c_char_p)],
        "fmi2SetString": [pv, vr, _c_size, _P(ctypes.c_char_p)],
    }
    return sig


class _Lib:
    """The FMU's shared library bound with the standard's C signatures (own handle)."""

    def __init__(self, path: str, fmi3: bool) -> None:
        self.dll = ctypes.CDLL(path)
        self.functions: dict[str, Any] = {}
        for name, argtypes in _signatures(fmi3).items():
            try:
                fn = self.dll[name]
            except AttributeError:
                continue  # optional for this interface (checked where used)
            fn.argtypes = argtypes
            fn.restype = _c_int
            self.functions[name] = fn

    def __getitem__(self, name: str) -> Any:
        try:
            return self.functions[name]
        except KeyError:
            raise FMUError(f"the FMU's binary does not export {name}") from None

    def close(self) -> None:
        import fmpy

        with contextlib.suppress(Exception):  # best-effort unload of the own handle
            fmpy.freeLibrary(self.dll._handle)


class FMUAdapter:
    """Master-side interface to one FMU instance.

    Parameters
    ----------
    handle : FMUHandle
        The extracted FMU (see :func:`~dmeda_ctrl.fmu.reader.open_fmu`).
    instance_name : str
        Instance name (used in messages and given to the FMU).

    Attributes
    ----------
    variables : dict
        Name -> :class:`VariableInfo`.
    n_states, n_indicators : int
        Continuous states and event indicators (Model Exchange; 0 for CS).
    messages : list of str
        FMU log messages.
    """

    def __init__(self, handle: FMUHandle, instance_name: str = "plant") -> None:
        md = handle.model_description
        self.handle = handle
        self.name = instance_name
        self.interface = handle.interface
        self.fmi3 = handle.fmi_version.startswith("3")
        self.variables = describe_variables(md)
        self.messages: list[str] = []
        self._fmu: Any = None
        self._lib: _Lib | None = None
        me = self.interface == "ME"
        self.n_states = _n_states(md, self.variables) if me else 0
        self.n_indicators = int(md.numberOfEventIndicators or 0) if me else 0
        block = md.modelExchange if me else md.coSimulation
        self.needs_completed_step = (
            bool(getattr(block, "needsCompletedIntegratorStep", True)) if me else False
        )
        n, nz = max(self.n_states, 1), max(self.n_indicators, 1)
        self._x, self._dx, self._z = (_c_double * n)(), (_c_double * n)(), (_c_double * nz)()
        self._nom = (_c_double * n)()
        self.x_view = np.ctypeslib.as_array(self._x)[: self.n_states]
        self.dx_view = np.ctypeslib.as_array(self._dx)[: self.n_states]
        self.z_view = np.ctypeslib.as_array(self._z)[: self.n_indicators]
        self._flags = [_c_bool() for _ in range(5)]
        self._iflags = [_c_int() for _ in range(2)]
        self._real = _c_double()
        self._event = _EventStruct()
        self.time = 0.0

    # ---- life cycle -------------------------------------------------------------------
    @property
    def instantiated(self) -> bool:
        """Whether an FMU instance exists (between :meth:`instantiate` and :meth:`close`)."""
        return self._fmu is not None

    def _log(self, message: bytes | str) -> None:
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        self.messages.append(" ".join(text.split()))

    def _last(self) -> str:
        return f": {self.messages[-1]}" if self.messages else ""

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            name = STATUS_NAMES.get(status, str(status))
            raise FMUError(f"{self.name} ({self.handle.path.name}): {what} returned {name}{self._last()}")

    def instantiate(self) -> None:
        """Load the binary and instantiate the FMU (Instantiated state).

        Raises
        ------
        FMUError
            When loading or instantiation fails (with the FMU's last log message).
        """
        md = self.handle.model_description
        common = dict(
            guid=md.guid,
            unzipDirectory=str(self.handle.directory),
            modelIdentifier=self.handle.model_identifier,
            instanceName=self.name,
        )
        try:
            self._fmu = self._instantiate_fmpy(common)
            self._lib = _Lib(self._library_path(), self.fmi3)
        except FMUError:
            raise
        except Exception as exc:  # noqa: BLE001 - FMPy raises bare Exceptions / OSError
            raise FMUError(
                f"{self.name} ({self.handle.path.name}): instantiation failed ({exc}){self._last()}"
            ) from None
        self._c = self._fmu.component
        lib = self._lib
        pre = "fmi3" if self.fmi3 else "fmi2"
        if self.interface == "ME":
            self._set_time = lib[f"{pre}SetTime"]
            self._set_x = lib[f"{pre}SetContinuousStates"]
            self._get_x = lib[f"{pre}GetContinuousStates"]
            self._get_dx = lib["fmi3GetContinuousStateDerivatives" if self.fmi3 else "fmi2GetDerivatives"]
            self._get_z = lib[f"{pre}GetEventIndicators"]
        else:
            self._do_step = lib[f"{pre}DoStep"]

    def _library_path(self) -> str:
        import fmpy

        folder = fmpy.platform_tuple if self.fmi3 else fmpy.platform
        name = self.handle.model_identifier + fmpy.sharedLibraryExtension
        return str(self.handle.directory / "binaries" / folder / name)

    def _instantiate_fmpy(self, common: dict[str, Any]) -> Any:
        if self.fmi3:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            fmu = (FMU3Model if self.interface == "ME" else FMU3Slave)(**common)

            def log3(env: Any, status: Any, category: Any, message: Any) -> None:
                self._log(message)

            self._log_cb = log3  # keep alive
            fmu.instantiate(logMessage=log3)
            return fmu
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Model,
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        fmu = (FMU2Model if self.interface == "ME" else FMU2Slave)(**common)
        cb = fmi2CallbackFunctions()

        def log2(env: Any, instance: Any, status: Any, category: Any, message: Any) -> None:
            self._log(message)

        cb.logger = fmi2CallbackLoggerTYPE(log2)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        with contextlib.suppress(Exception):  # the proxy (printf formatting) is optional
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))
        self._callbacks = cb  # keep alive
        fmu.instantiate(callbacks=cb)
        return fmu

    def enter_initialization(
        self, start_time: float, stop_time: float | None, tolerance: float | None
    ) -> None:
        """Set up the experiment and enter Initialization Mode.

        Parameters
        ----------
        start_time : float
            Start time [s].
        stop_time : float or None
            Stop time [s] (None: undefined).
        tolerance : float or None
            Relative tolerance the FMU may use internally (None: undefined).
        """
        lib, c = self._require_lib(), self._c
        tol_def, tol = tolerance is not None, float(tolerance or 0.0)
        stop_def, stop = stop_time is not None, float(stop_time or 0.0)
        self.time = float(start_time)
        if self.fmi3:
            self._check(
                lib["fmi3EnterInitializationMode"](c, tol_def, tol, start_time, stop_def, stop),
                "fmi3EnterInitializationMode",
            )
        else:
            self._check(
                lib["fmi2SetupExperiment"](c, tol_def, tol, start_time, stop_def, stop), "fmi2SetupExperiment"
            )
            self._check(lib["fmi2EnterInitializationMode"](c), "fmi2EnterInitializationMode")

    def exit_initialization(self) -> EventInfo | None:
        """Exit Initialization Mode; for ME also run the initial event iteration.

        Returns
        -------
        EventInfo or None
            The initial event iteration's result (Model Exchange), else None.
        """
        pre = "fmi3" if self.fmi3 else "fmi2"
        self._check(
            self._require_lib()[f"{pre}ExitInitializationMode"](self._c), f"{pre}ExitInitializationMode"
        )
        if self.interface != "ME":
            return None
        info = self.event_iteration()
        self.enter_continuous_time_mode()
        return info

    def _require_lib(self) -> _Lib:
        if self._lib is None:
            raise FMUError(f"{self.name}: the FMU is not instantiated")
        return self._lib

    def close(self) -> None:
        """Terminate and free the instance, unload the binary (errors ignored)."""
        if self._fmu is not None:
            for call in (self._fmu.terminate, self._fmu.freeInstance):
                with contextlib.suppress(Exception):  # best-effort clean-up
                    call()
            self._fmu = None
        if self._lib is not None:
            self._lib.close()
            self._lib = None

    # ---- values -----------------------------------------------------------------------
    def buffers(self, names: Iterable[str]) -> list[ValueBuffer]:
        """Value buffers for the variables *names*, one per type (order of first appearance).

        Parameters
        ----------
        names : iterable of str
            Variable names of this FMU.

        Returns
        -------
        list of ValueBuffer
        """
        groups: dict[str, list[VariableInfo]] = {}
        for n in names:
            v = self.variables[n]
            groups.setdefault(v.type, []).append(v)
        return [ValueBuffer(vs) for vs in groups.values()]

    def buffer(self, names: Iterable[str]) -> ValueBuffer:
        """One value buffer for variables of one type.

        Parameters
        ----------
        names : iterable of str
            Variable names of this FMU (all of one type).

        Returns
        -------
        ValueBuffer
        """
        return ValueBuffer([self.variables[n] for n in names])

    def _accessor(self, buf: ValueBuffer, get: bool) -> tuple[Any, str]:
        verb = "Get" if get else "Set"
        _, _, n3, n2 = _TYPES[buf.type]
        if self.fmi3:
            return self._require_lib()[f"fmi3{verb}{n3}"], f"fmi3{verb}{n3}"
        if n2 is None:
            raise FMUError(f"{self.name}: FMI 2 has no {buf.type} variables")
        return self._require_lib()[f"fmi2{verb}{n2}"], f"fmi2{verb}{n2}"

    def getter(self, buf: ValueBuffer) -> Callable[[], None]:
        """A fast, argument-free function that reads *buf* from the FMU.

        Parameters
        ----------
        buf : ValueBuffer
            The buffer to fill.

        Returns
        -------
        callable
        """
        return self._bind(buf, get=True)

    def setter(self, buf: ValueBuffer) -> Callable[[], None]:
        """A fast, argument-free function that writes *buf* to the FMU.

        Parameters
        ----------
        buf : ValueBuffer
            The buffer to send.

        Returns
        -------
        callable
        """
        return self._bind(buf, get=False)

    def _bind(self, buf: ValueBuffer, get: bool) -> Callable[[], None]:
        if buf.n_vr == 0:
            return _noop
        fn, what = self._accessor(buf, get)
        c, vr, nvr, vals, nv, check = self._c, buf.vr, buf.n_vr, buf.values, buf.n_values, self._check
        if buf.type == "String":
            return self._bind_strings(buf, fn, what, get)
        if buf.type == "Binary":
            raise FMUError(f"{self.name}: Binary variables are not exchanged by the master")
        if buf.type == "Boolean" and not self.fmi3:
            return self._bind_fmi2_bool(buf, fn, what, get)
        if self.fmi3:

            def call3() -> None:
                status = fn(c, vr, nvr, vals, nv)
                if status > 1:
                    check(status, what)

            return call3

        def call2() -> None:
            status = fn(c, vr, nvr, vals)
            if status > 1:
                check(status, what)

        return call2

    def _bind_fmi2_bool(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        ints = (_c_int * buf.n_values)()
        iview = np.ctypeslib.as_array(ints)

        def call() -> None:
            if not get:
                iview[:] = buf.view
            self._check(fn(self._c, buf.vr, buf.n_vr, ints), what)
            if get:
                buf.view[:] = iview != 0

        return call

    def _bind_strings(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        def call() -> None:
            if not get:
                for i, s in enumerate(buf.view):
                    buf.values[i] = str(s if s is not None else "").encode("utf-8")
            args = (self._c, buf.vr, buf.n_vr, buf.values) + ((buf.n_values,) if self.fmi3 else ())
            self._check(fn(*args), what)
            if get:
                for i in range(buf.n_values):
                    raw = buf.values[i]
                    buf.view[i] = raw.decode("utf-8", "replace") if raw is not None else ""

        return call

    def set_values(self, values: dict[str, Any]) -> None:
        """Set checked values by name (any type; arrays as lists).

        Parameters
        ----------
        values : dict
            Variable name -> value (converted with :func:`check_value` beforehand).
        """
        for buf in self.buffers(values):
            for v in buf.variables:
                value = values[v.name]
                sl = buf.offsets[v.name]
                buf.view[sl] = value if isinstance(value, list) else [value]
            self.setter(buf)()

    # ---- Co-Simulation ----------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        """Advance a Co-Simulation FMU from *t* by *h*.

        Parameters
        ----------
        t : float
            Current communication point [s].
        h : float
            Communication step [s].

        Raises
        ------
        FMUStop
            On a terminate request or a discarded step.
        """
        if self.fmi3:
            ev, term, early = self._flags[0], self._flags[1], self._flags[2]
            status = self._do_step(self._c, t, h, True, ev, term, early, self._real)
            if status > 1 or term.value or early.value:
                self._cs3_outcome(status, t, h)
        else:
            status = self._do_step(self._c, t, h, 1)
            if status > 1:
                self._cs2_outcome(status, t, h)
        self.time = t + h

    def cs_stepper(self, buf: ValueBuffer) -> Callable[[int, float, float], None]:
        """A fused ``f(k, t, h)``: ``doStep`` from *t* by *h*, then read *buf* (one Python call).

        Parameters
        ----------
        buf : ValueBuffer
            Output buffer read after the step.

        Returns
        -------
        callable
        """
        get, what = self._accessor(buf, True)
        if self.fmi3 or buf.type in ("String", "Boolean") or buf.n_vr == 0:
            step, read = self.do_step, self.getter(buf)

            def generic(k: int, t: float, h: float) -> None:
                step(t, h)
                read()

            return generic
        do, c, vr, nvr, vals = self._do_step, self._c, buf.vr, buf.n_vr, buf.values
        outcome, check = self._cs2_outcome, self._check

        def fmi2_step(k: int, t: float, h: float) -> None:
            status = do(c, t, h, 1)
            if status > 1:
                outcome(status, t, h)
            status = get(c, vr, nvr, vals)
            if status > 1:
                check(status, what)

        return fmi2_step

    def _cs3_outcome(self, status: int, t: float, h: float) -> None:
        term, early, last = self._flags[1].value, self._flags[2].value, self._real.value
        if status > 2:
            self._check(status, f"fmi3DoStep at t = {t:g} s")
        reached = last if (early or status == 2) and math.isfinite(last) and last >= t else t + h
        if term:
            raise FMUStop(
                f"{self.name} requested termination at t = {reached:.6g} s{self._last()}",
                "terminate",
                reached,
                self.name,
            )
        if status == 2:
            raise FMUStop(
                f"{self.name} discarded the step at t = {t:.6g} s{self._last()}",
                "discard",
                reached,
                self.name,
            )
        if early:
            raise FMUStop(
                f"{self.name} returned early at t = {reached:.6g} s (early return is not supported)",
                "discard",
                reached,
                self.name,
            )

    def _cs2_outcome(self, status: int, t: float, h: float) -> None:
        if status != 2:
            self._check(status, f"fmi2DoStep at t = {t:g} s")
        lib, flag = self._require_lib(), self._iflags[0]
        terminated = lib["fmi2GetBooleanStatus"](self._c, 3, ctypes.byref(flag)) <= 1 and bool(flag.value)
        reached = t
        if lib["fmi2GetRealStatus"](self._c, 2, ctypes.byref(self._real)) <= 1 and math.isfinite(
            self._real.value
        ):
            reached = max(t, self._real.value)
        if terminated:
            raise FMUStop(
                f"{self.name} requested termination at t = {reached:.6g} s{self._last()}",
                "terminate",
                reached,
                self.name,
            )
        raise FMUStop(
            f"{self.name} discarded the step at t = {t:.6g} s{self._last()}", "discard", reached, self.name
        )

    # ---- Model Exchange ---------------------------------------------------------------
    def set_time(self, t: float) -> None:
        """Set the time of an ME FMU.

        Parameters
        ----------
        t : float
            Time [s].
        """
        status = self._set_time(self._c, t)
        if status > 1:
            self._check(status, "setTime")
        self.time = t

    def get_states(self) -> np.ndarray:
        """Continuous states into :attr:`x_view` (returned).

        Returns
        -------
        ndarray
        """
        if self.n_states:
            self._check(self._get_x(self._c, self._x, self.n_states), "getContinuousStates")
        return self.x_view

    def set_states(self, x: np.ndarray) -> None:
        """Set the continuous states.

        Parameters
        ----------
        x : ndarray
            State vector.
        """
        if self.n_states:
            self.x_view[:] = x
            status = self._set_x(self._c, self._x, self.n_states)
            if status > 1:
                self._check(status, f"setContinuousStates at t = {self.time:g} s")

    def get_derivatives(self) -> np.ndarray:
        """ẋ at the time/states/inputs last set, into :attr:`dx_view` (returned).

        Returns
        -------
        ndarray
        """
        if self.n_states:
            status = self._get_dx(self._c, self._dx, self.n_states)
            if status > 1:
                self._check(status, f"get derivatives at t = {self.time:g} s")
        return self.dx_view

    def get_event_indicators(self) -> np.ndarray:
        """Event indicators at the time/states/inputs last set, into :attr:`z_view` (returned).

        Returns
        -------
        ndarray
        """
        if self.n_indicators:
            status = self._get_z(self._c, self._z, self.n_indicators)
            if status > 1:
                self._check(status, f"getEventIndicators at t = {self.time:g} s")
        return self.z_view

    def get_nominals(self) -> np.ndarray:
        """Nominal values of the continuous states (ones when the FMU gives none).

        Returns
        -------
        ndarray
        """
        if not self.n_states:
            return np.ones(0)
        pre = "fmi3" if self.fmi3 else "fmi2"
        status = self._require_lib()[f"{pre}GetNominalsOfContinuousStates"](self._c, self._nom, self.n_states)
        out = np.ctypeslib.as_array(self._nom)[: self.n_states].copy()
        if status > 1 or not np.all(np.isfinite(out)) or np.any(out <= 0):
            return np.ones(self.n_states)
        return out

    def completed_step(self) -> bool:
        """``completedIntegratorStep``: whether the FMU asks for an event (step event).

        Returns
        -------
        bool

        Raises
        ------
        FMUStop
            When the FMU requests termination.
        """
        if not self.needs_completed_step:
            return False
        if self.fmi3:
            enter, term = self._flags[0], self._flags[1]
            self._check(
                self._require_lib()["fmi3CompletedIntegratorStep"](self._c, True, enter, term),
                "completedIntegratorStep",
            )
            flag_enter, flag_term = enter.value, term.value
        else:
            e2, t2 = self._iflags
            self._check(
                self._require_lib()["fmi2CompletedIntegratorStep"](
                    self._c, 1, ctypes.byref(e2), ctypes.byref(t2)
                ),
                "completedIntegratorStep",
            )
            flag_enter, flag_term = bool(e2.value), bool(t2.value)
        if flag_term:
            raise FMUStop(
                f"{self.name} requested termination at t = {self.time:.6g} s{self._last()}",
                "terminate",
                self.time,
                self.name,
            )
        return bool(flag_enter)

    def enter_event_mode(self) -> None:
        """Enter Event Mode (ME)."""
        pre = "fmi3" if self.fmi3 else "fmi2"
        self._check(self._require_lib()[f"{pre}EnterEventMode"](self._c), "enterEventMode")

    def enter_continuous_time_mode(self) -> None:
        """Enter Continuous-Time Mode (ME)."""
        pre = "fmi3" if self.fmi3 else "fmi2"
        self._check(self._require_lib()[f"{pre}EnterContinuousTimeMode"](self._c), "enterContinuousTimeMode")

    def event_iteration(self, max_iterations: int = 100) -> EventInfo:
        """Iterate ``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates`` until converged.

        Parameters
        ----------
        max_iterations : int
            Bound on the iterations (an FMU that never converges is an error).

        Returns
        -------
        EventInfo
        """
        values = nominals = False
        for _ in range(max_iterations):
            need, term, nom, val, next_def, next_t = self._update_discrete()
            values, nominals = values or val, nominals or nom
            if term:
                return EventInfo(True, values, nominals, None)
            if not need:
                return EventInfo(False, values, nominals, next_t if next_def else None)
        raise FMUError(
            f"{self.name}: event iteration did not converge in {max_iterations} iterations at t = {self.time:g} s"
        )

    def _update_discrete(self) -> tuple[bool, bool, bool, bool, bool, float]:
        if self.fmi3:
            f = self._flags
            self._check(
                self._require_lib()["fmi3UpdateDiscreteStates"](self._c, *f, self._real),
                "fmi3UpdateDiscreteStates",
            )
            return f[0].value, f[1].value, f[2].value, f[3].value, f[4].value, self._real.value
        e = self._event
        self._check(
            self._require_lib()["fmi2NewDiscreteStates"](self._c, ctypes.byref(e)), "fmi2NewDiscreteStates"
        )
        return (
            bool(e.newDiscreteStatesNeeded),
            bool(e.terminateSimulation),
            bool(e.nominalsOfContinuousStatesChanged),
            bool(e.valuesOfContinuousStatesChanged),
            bool(e.nextEventTimeDefined),
            float(e.nextEventTime),
        )


def _n_states(md: Any, variables: dict[str, VariableInfo]) -> int:
    """Number of continuous states (array derivatives count all their elements)."""
    n = getattr(md, "numberOfContinuousStates", None)
    if n is not None:
        return int(n)
    return sum(variables[d.variable.name].size for d in md.derivatives)


def _noop() -> None:
    return None


def adapter_for(handle: FMUHandle, instance_name: str = "plant") -> FMUAdapter:
    """An :class:`FMUAdapter` for the extracted FMU *handle*.

    Parameters
    ----------
    handle : FMUHandle
        The extracted FMU.
    instance_name : str
        Instance name.

    Returns
    -------
    FMUAdapter
    """
    return FMUAdapter(handle, instance_name)
