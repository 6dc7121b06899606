"""Thin, fast adapters over one FMU instance (FMI 2.0 / 3.0, Model Exchange / Co-Simulation).

One interface for the co-simulation master whatever the FMU is. Instantiation goes through
FMPy's public classes (``FMU2Model``, ``FMU2Slave``, ``FMU3Model``, ``FMU3Slave``: callbacks,
resource location); every other FMI call goes through this module's own ``ctypes`` binding
of the FMU's shared library with the C signatures of the standard, so no private FMPy
attribute is used and the calls do not change with the FMPy version (the lowest supported
one is the lower bound declared in ``pyproject.toml``, 0.3.30). Value-reference and value buffers are ctypes arrays allocated once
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
import functools
import itertools
import math
import weakref
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError

from .adapter_me import ModelExchangeCalls
from .ffi import STATUS_NAMES, EventInfo, EventStruct, FMILibrary, FMUStop
from .reader import FMUHandle
from .values import TYPES, ValueBuffer, VariableInfo, check_value, describe_variables, n_states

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

_c_bool = ctypes.c_bool
_c_int = ctypes.c_int
_c_double = ctypes.c_double


#: Adapters of FMI 2 FMUs by the key their FMU passes back to the logger (componentEnvironment).
_FMI2_ADAPTERS: dict[int, weakref.ReferenceType[Any]] = {}
_FMI2_KEYS = itertools.count(1)
_FMI2_LOGGER: list[Any] = []


def _forget_adapter(key: int, _ref: Any) -> None:
    """Weak-reference callback: an adapter was collected, its key goes."""
    _FMI2_ADAPTERS.pop(key, None)


def _fmi2_logger(callback_type: Any) -> Any:
    """The process's one FMI 2 logger callback (created on first use, kept for the process).

    It hands a message to the adapter whose key the FMU passes as its environment; a message
    of an FMU that is not an adapter's (FMPy's default callbacks share the native proxy) is
    dropped — FMPy raises on the status code.
    """
    if not _FMI2_LOGGER:

        def log(env: Any, instance: Any, status: Any, category: Any, message: Any) -> None:
            ref = _FMI2_ADAPTERS.get(env or 0)
            adapter = ref() if ref is not None else None
            if adapter is not None:
                adapter._log(message)

        _FMI2_LOGGER.append(callback_type(log))
    return _FMI2_LOGGER[0]


class FMUAdapter(ModelExchangeCalls):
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
        self._lib: FMILibrary | None = None
        me = self.interface == "ME"
        self.n_states = n_states(md, self.variables) if me else 0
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
        self._event = EventStruct()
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
            self._lib = FMILibrary(self._library_path(), self.fmi3)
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
        # one logger for every adapter of the process, never freed: FMPy's native printf proxy
        # keeps a single global pointer to the last logger it was given, and every FMI 2 FMU
        # instantiated with FMPy's default callbacks logs through it too — a per-adapter
        # callback, collected with its adapter, made that FMU's next message a segfault
        key = next(_FMI2_KEYS)
        _FMI2_ADAPTERS[key] = weakref.ref(self, functools.partial(_forget_adapter, key))
        cb.logger = _fmi2_logger(fmi2CallbackLoggerTYPE)
        cb.componentEnvironment = key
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

    def _require_lib(self) -> FMILibrary:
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
            Each buffer holds the values and value references of one variable type.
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
            The values and value references, ready for the fast getter/setter.
        """
        return ValueBuffer([self.variables[n] for n in names])

    def _accessor(self, buf: ValueBuffer, get: bool) -> tuple[Any, str]:
        verb = "Get" if get else "Set"
        _, _, n3, n2 = TYPES[buf.type]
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
            ``f()``: one FMI get call that fills *buf* in place.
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
            ``f()``: one FMI set call from *buf*.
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
            ``f(k, t, h)``; raises when the FMU discards or fails the step.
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
        The calls of the FMU's FMI version and interface behind one interface.
    """
    return FMUAdapter(handle, instance_name)
