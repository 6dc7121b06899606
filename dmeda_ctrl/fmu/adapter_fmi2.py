"""FMI 2.0 adapters: the version's calls (:class:`FMI2Calls`) and its two interfaces.

Instantiation goes through FMPy's ``FMU2Model`` / ``FMU2Slave`` with callbacks of this
module: one logger for the whole process (see :func:`_fmi2_logger`). Values are exchanged
with ``fmi2Get/Set{Real,Integer,Boolean,String}`` (``fmi2Boolean`` is a C ``int``, so
Boolean buffers pass through an ``int`` array); a ``doStep`` that returns ``fmi2Discard``
is a terminate request when ``fmi2GetBooleanStatus(fmi2Terminated)`` says so, else a
discarded step.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import itertools
import math
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError

from .adapter_base import AdapterBase
from .adapter_cs import CoSimulationCalls
from .adapter_me import ModelExchangeCalls
from .ffi import EventStruct
from .reader import FMUHandle
from .values import TYPES, ValueBuffer

__all__ = ["FMI2Calls", "FMI2CoSimulationCalls", "FMI2ModelExchangeCalls"]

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


class FMI2Calls(AdapterBase):
    """The FMI 2.0 calls of an adapter (instantiation, initialisation, values)."""

    fmi_major = "2"
    fmi3 = False
    prefix = "fmi2"

    def __init__(self, handle: FMUHandle, instance_name: str = "plant") -> None:
        super().__init__(handle, instance_name)
        self._iflags = [_c_int() for _ in range(2)]
        self._real = _c_double()
        self._event = EventStruct()

    def _fmpy_class(self) -> Any:
        """FMPy's class of the interface (``FMU2Model`` / ``FMU2Slave``)."""
        raise NotImplementedError

    def _platform_folder(self) -> str:
        import fmpy

        return str(fmpy.platform)

    def _instantiate_fmpy(self, common: dict[str, Any]) -> Any:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        fmu = self._fmpy_class()(**common)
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

    def _enter_initialization(
        self, tol_def: bool, tol: float, start: float, stop_def: bool, stop: float
    ) -> None:
        lib, c = self._require_lib(), self._c
        self._check(lib["fmi2SetupExperiment"](c, tol_def, tol, start, stop_def, stop), "fmi2SetupExperiment")
        self._check(lib["fmi2EnterInitializationMode"](c), "fmi2EnterInitializationMode")

    def _accessor(self, buf: ValueBuffer, get: bool) -> tuple[Any, str]:
        n2 = TYPES[buf.type][3]
        if n2 is None:
            raise FMUError(f"{self.name}: FMI 2 has no {buf.type} variables")
        what = f"fmi2{'Get' if get else 'Set'}{n2}"
        return self._require_lib()[what], what

    def _size_args(self, buf: ValueBuffer) -> tuple[int, ...]:
        return ()

    def _bind_typed(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        if buf.type == "Boolean":
            return self._bind_bool(buf, fn, what, get)
        c, vr, nvr, vals, check = self._c, buf.vr, buf.n_vr, buf.values, self._check

        def call2() -> None:
            status = fn(c, vr, nvr, vals)
            if status > 1:
                check(status, what)

        return call2

    def _bind_bool(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        ints = (_c_int * buf.n_values)()
        iview = np.ctypeslib.as_array(ints)

        def call() -> None:
            if not get:
                iview[:] = buf.view
            self._check(fn(self._c, buf.vr, buf.n_vr, ints), what)
            if get:
                buf.view[:] = iview != 0

        return call


class FMI2CoSimulationCalls(CoSimulationCalls, FMI2Calls):
    """FMI 2.0 Co-Simulation: ``fmi2DoStep`` and what a refused step means."""

    def _fmpy_class(self) -> Any:
        from fmpy.fmi2 import FMU2Slave

        return FMU2Slave

    def do_step(self, t: float, h: float) -> None:
        """Advance the FMU from *t* by *h*.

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
        status = self._do_step(self._c, t, h, 1)
        if status > 1:
            self._step_outcome(status, t, h)
        self.time = t + h

    def cs_stepper(self, buf: ValueBuffer) -> Callable[[int, float, float], None]:
        """A fused ``f(k, t, h)``: ``fmi2DoStep`` from *t* by *h*, then read *buf* (one Python call).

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
        if buf.type in ("String", "Boolean") or buf.n_vr == 0:
            return super().cs_stepper(buf)
        do, c, vr, nvr, vals = self._do_step, self._c, buf.vr, buf.n_vr, buf.values
        outcome, check, adapter = self._step_outcome, self._check, self

        def fmi2_step(k: int, t: float, h: float) -> None:
            status = do(c, t, h, 1)
            if status > 1:
                outcome(status, t, h)
            adapter.time = t + h  # as do_step: the step is made, the read may still fail
            status = get(c, vr, nvr, vals)
            if status > 1:
                check(status, what)

        return fmi2_step

    def _step_outcome(self, status: int, t: float, h: float) -> None:
        """Raise what the failed ``fmi2DoStep`` from *t* (status > OK/Warning) means."""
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
            raise self._terminated(reached)
        raise self._discarded(t, reached)

    #: The name the compiled loop (:mod:`.cloop`) calls it by.
    _cs2_outcome = _step_outcome


class FMI2ModelExchangeCalls(ModelExchangeCalls, FMI2Calls):
    """FMI 2.0 Model Exchange: ``fmi2CompletedIntegratorStep`` and ``fmi2NewDiscreteStates``."""

    derivatives_call = "fmi2GetDerivatives"

    def _fmpy_class(self) -> Any:
        from fmpy.fmi2 import FMU2Model

        return FMU2Model

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        e2, t2 = self._iflags
        self._check(
            self._call("CompletedIntegratorStep")(self._c, 1, ctypes.byref(e2), ctypes.byref(t2)),
            "completedIntegratorStep",
        )
        return bool(e2.value), bool(t2.value)

    def _update_discrete(self) -> tuple[bool, bool, bool, bool, bool, float]:
        e = self._event
        self._check(self._call("NewDiscreteStates")(self._c, ctypes.byref(e)), "fmi2NewDiscreteStates")
        return (
            bool(e.newDiscreteStatesNeeded),
            bool(e.terminateSimulation),
            bool(e.nominalsOfContinuousStatesChanged),
            bool(e.valuesOfContinuousStatesChanged),
            bool(e.nextEventTimeDefined),
            float(e.nextEventTime),
        )
