"""FMI 3.0 adapters: the version's calls (:class:`FMI3Calls`) and its two interfaces.

Instantiation goes through FMPy's ``FMU3Model`` / ``FMU3Slave`` with a log callback of the
adapter. Values are exchanged with ``fmi3Get/Set<Type>`` (every type but ``Binary``; the
value count follows the value references); ``fmi3DoStep`` reports a terminate request and
an early return in its output flags, so a step can stop the run with status OK.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

from .adapter_base import AdapterBase
from .adapter_cs import CoSimulationCalls
from .adapter_me import ModelExchangeCalls
from .ffi import FMUStop
from .reader import FMUHandle
from .values import TYPES, ValueBuffer

__all__ = ["FMI3Calls", "FMI3CoSimulationCalls", "FMI3ModelExchangeCalls"]

_c_bool = ctypes.c_bool
_c_double = ctypes.c_double


class FMI3Calls(AdapterBase):
    """The FMI 3.0 calls of an adapter (instantiation, initialisation, values)."""

    fmi_major = "3"
    fmi3 = True
    prefix = "fmi3"

    def __init__(self, handle: FMUHandle, instance_name: str = "plant") -> None:
        super().__init__(handle, instance_name)
        self._flags = [_c_bool() for _ in range(5)]
        self._real = _c_double()

    def _fmpy_class(self) -> Any:
        """FMPy's class of the interface (``FMU3Model`` / ``FMU3Slave``)."""
        raise NotImplementedError

    def _platform_folder(self) -> str:
        import fmpy

        return str(fmpy.platform_tuple)

    def _instantiate_fmpy(self, common: dict[str, Any]) -> Any:
        fmu = self._fmpy_class()(**common)

        def log3(env: Any, status: Any, category: Any, message: Any) -> None:
            self._log(message)

        self._log_cb = log3  # keep alive
        fmu.instantiate(logMessage=log3)
        return fmu

    def _enter_initialization(
        self, tol_def: bool, tol: float, start: float, stop_def: bool, stop: float
    ) -> None:
        self._check(
            self._require_lib()["fmi3EnterInitializationMode"](self._c, tol_def, tol, start, stop_def, stop),
            "fmi3EnterInitializationMode",
        )

    def _accessor(self, buf: ValueBuffer, get: bool) -> tuple[Any, str]:
        what = f"fmi3{'Get' if get else 'Set'}{TYPES[buf.type][2]}"
        return self._require_lib()[what], what

    def _size_args(self, buf: ValueBuffer) -> tuple[int, ...]:
        return (buf.n_values,)

    def _bind_typed(self, buf: ValueBuffer, fn: Any, what: str, get: bool) -> Callable[[], None]:
        c, vr, nvr, vals, nv, check = self._c, buf.vr, buf.n_vr, buf.values, buf.n_values, self._check

        def call3() -> None:
            status = fn(c, vr, nvr, vals, nv)
            if status > 1:
                check(status, what)

        return call3


class FMI3CoSimulationCalls(CoSimulationCalls, FMI3Calls):
    """FMI 3.0 Co-Simulation: ``fmi3DoStep`` and its output flags."""

    def _fmpy_class(self) -> Any:
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave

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
            On a terminate request, a discarded step or an early return.
        """
        ev, term, early = self._flags[0], self._flags[1], self._flags[2]
        status = self._do_step(self._c, t, h, True, ev, term, early, self._real)
        if status > 1 or term.value or early.value:
            self._step_outcome(status, t, h)
        self.time = t + h

    def _step_outcome(self, status: int, t: float, h: float) -> None:
        """Raise what ``fmi3DoStep`` from *t* returned (a failure, a terminate request, an early return)."""
        term, early, last = self._flags[1].value, self._flags[2].value, self._real.value
        if status > 2:
            self._check(status, f"fmi3DoStep at t = {t:g} s")
        reached = last if (early or status == 2) and math.isfinite(last) and last >= t else t + h
        if term:
            raise self._terminated(reached)
        if status == 2:
            raise self._discarded(t, reached)
        if early:
            raise FMUStop(
                f"{self.name} returned early at t = {reached:.6g} s (early return is not supported)",
                "discard",
                reached,
                self.name,
            )


class FMI3ModelExchangeCalls(ModelExchangeCalls, FMI3Calls):
    """FMI 3.0 Model Exchange: ``fmi3CompletedIntegratorStep`` and ``fmi3UpdateDiscreteStates``."""

    derivatives_call = "fmi3GetContinuousStateDerivatives"

    def _fmpy_class(self) -> Any:
        from fmpy.fmi3 import FMU3Model

        return FMU3Model

    def _completed_integrator_step(self) -> tuple[bool, bool]:
        enter, term = self._flags[0], self._flags[1]
        self._check(
            self._call("CompletedIntegratorStep")(self._c, True, enter, term), "completedIntegratorStep"
        )
        return bool(enter.value), bool(term.value)

    def _update_discrete(self) -> tuple[bool, bool, bool, bool, bool, float]:
        f = self._flags
        self._check(self._call("UpdateDiscreteStates")(self._c, *f, self._real), "fmi3UpdateDiscreteStates")
        return f[0].value, f[1].value, f[2].value, f[3].value, f[4].value, self._real.value
