"""Thin, fast adapters over FMPy's low-level FMI 2.0 / 3.0 classes.

One interface for the co-simulation master whatever the FMU is: FMI 2.0 or 3.0, Model
Exchange or Co-Simulation. Value-reference and value buffers are ctypes arrays allocated
once, so a communication step costs a handful of foreign calls. FMU log messages are
collected (never printed: ``--json`` keeps stdout clean) and appended to errors.
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Sequence

import numpy as np

from dmeda_ctrl.errors import FMUError

from .reader import FMUHandle

__all__ = ["FMUAdapter", "adapter_for"]


class _Buffer:
    """A fixed list of value references with a reusable value array."""

    def __init__(self, vrs: Sequence[int]):
        self.n = len(vrs)
        self.vr = (ctypes.c_uint32 * max(self.n, 1))(*vrs)
        self.values = (ctypes.c_double * max(self.n, 1))()
        self.view = np.ctypeslib.as_array(self.values)[: self.n]


class FMUAdapter:
    """Common master-side interface to one FMU instance.

    Use :func:`adapter_for`. Methods raise :class:`FMUError` with the FMU's last log
    message when an FMI call fails.
    """

    def __init__(self, handle: FMUHandle, instance_name: str = "plant"):
        self.handle = handle
        self.interface = handle.interface
        self.fmi3 = handle.fmi_version.startswith("3")
        self.messages: list[str] = []
        self._fmu = None
        self._name = instance_name
        self.n_states = len(handle.model_description.derivatives) if self.interface == "ME" else 0
        n = max(self.n_states, 1)
        self._x = (ctypes.c_double * n)()
        self._dx = (ctypes.c_double * n)()
        self.x_view = np.ctypeslib.as_array(self._x)[: self.n_states]
        self.dx_view = np.ctypeslib.as_array(self._dx)[: self.n_states]

    # ---- life cycle -------------------------------------------------------------------
    def _log(self, status: int, category: bytes | str, message: bytes | str) -> None:
        def dec(s):
            return s.decode("utf-8", "replace") if isinstance(s, bytes) else str(s)

        self.messages.append(" ".join(dec(message).split()))

    def _fail(self, what: str, exc: Exception) -> FMUError:
        last = f": {self.messages[-1]}" if self.messages else ""
        return FMUError(f"{self.handle.path.name}: {what} failed ({exc}){last}")

    def instantiate(self, start_time: float, start_values: dict[int, float]) -> None:
        """Instantiate, set start values (by value reference) and initialise at *start_time*."""
        md = self.handle.model_description
        ident = self.handle.model_identifier
        common = dict(
            guid=md.guid,
            unzipDirectory=str(self.handle.directory),
            modelIdentifier=ident,
            instanceName=self._name,
        )
        try:
            if self.fmi3:
                from fmpy.fmi3 import FMU3Model, FMU3Slave

                cls = FMU3Model if self.interface == "ME" else FMU3Slave
                self._fmu = cls(**common)

                def log3(env, status, category, message):
                    self._log(status, category, message)

                self._log3 = log3  # keep alive
                self._fmu.instantiate(logMessage=log3)
            else:
                from fmpy import calloc, free
                from fmpy.fmi2 import (
                    FMU2Model,
                    FMU2Slave,
                    fmi2CallbackAllocateMemoryTYPE,
                    fmi2CallbackFreeMemoryTYPE,
                    fmi2CallbackFunctions,
                    fmi2CallbackLoggerTYPE,
                )

                cls = FMU2Model if self.interface == "ME" else FMU2Slave
                self._fmu = cls(**common)
                cb = fmi2CallbackFunctions()

                def log2(env, instance, status, category, message):
                    self._log(status, category, message)

                cb.logger = fmi2CallbackLoggerTYPE(log2)
                cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                try:
                    from fmpy.logging import addLoggerProxy

                    addLoggerProxy(ctypes.byref(cb))
                except Exception:  # noqa: BLE001 - proxy is optional (formats printf args)
                    pass
                self._callbacks = cb  # keep alive
                self._fmu.instantiate(callbacks=cb)
                self._fmu.setupExperiment(startTime=start_time)
        except FMUError:
            raise
        except Exception as exc:  # noqa: BLE001 - FMPy raises bare Exceptions / OSError
            raise self._fail("instantiation", exc) from None
        self._bind_raw()
        try:
            if start_values:
                buf = _Buffer(list(start_values))
                buf.view[:] = list(start_values.values())
                self.set(buf)
            if self.fmi3:
                self._fmu.enterInitializationMode(startTime=start_time)
            else:
                self._fmu.enterInitializationMode()
            self._fmu.exitInitializationMode()
            if self.interface == "ME":
                self._settle_events()
                self._fmu.enterContinuousTimeMode()
                self.read_states()
        except FMUError:
            raise
        except Exception as exc:  # noqa: BLE001
            raise self._fail("initialisation", exc) from None

    def _bind_raw(self) -> None:
        """Raw ctypes entry points for the per-step calls (status checked by :meth:`_ok`)."""
        f = self._fmu._functions
        pre = "fmi3" if self.fmi3 else "fmi2"
        self._c = self._fmu.component
        self._set_fn = f["fmi3SetFloat64" if self.fmi3 else "fmi2SetReal"]
        self._get_fn = f["fmi3GetFloat64" if self.fmi3 else "fmi2GetReal"]
        if self.interface == "ME":
            self._set_time = f[f"{pre}SetTime"]
            self._set_x = f[f"{pre}SetContinuousStates"]
            self._get_dx = f["fmi3GetContinuousStateDerivatives" if self.fmi3 else "fmi2GetDerivatives"]
        else:
            self._do_step = f[f"{pre}DoStep"]
            if self.fmi3:
                self._flags = [ctypes.c_bool() for _ in range(3)]
                self._last = ctypes.c_double()

    def _ok(self, status: int, what: str) -> None:
        if status > 1:  # OK or Warning
            last = f": {self.messages[-1]}" if self.messages else ""
            raise FMUError(f"{self.handle.path.name}: {what} returned status {status}{last}")

    def _settle_events(self) -> None:
        for _ in range(100):
            if self.fmi3:
                need = self._fmu.updateDiscreteStates()[0]
            else:
                need = self._fmu.newDiscreteStates()[0]
            if not need:
                return
        raise FMUError(f"{self.handle.path.name}: event iteration did not converge at initialisation")

    def close(self) -> None:
        """Terminate and free the instance (errors ignored)."""
        if self._fmu is None:
            return
        for call in (self._fmu.terminate, self._fmu.freeInstance):
            with contextlib.suppress(Exception):  # best-effort clean-up
                call()
        self._fmu = None

    # ---- values -----------------------------------------------------------------------
    def buffer(self, vrs: Sequence[int]) -> _Buffer:
        """A reusable value buffer for *vrs*."""
        return _Buffer(vrs)

    def set(self, buf: _Buffer) -> None:
        """Write ``buf.view`` to the FMU."""
        if buf.n == 0:
            return
        if self.fmi3:
            self._ok(self._set_fn(self._c, buf.vr, buf.n, buf.values, buf.n), "fmi3SetFloat64")
        else:
            self._ok(self._set_fn(self._c, buf.vr, buf.n, buf.values), "fmi2SetReal")

    def get(self, buf: _Buffer) -> np.ndarray:
        """Read the FMU values into ``buf.view`` (returned)."""
        if buf.n == 0:
            return buf.view
        if self.fmi3:
            self._ok(self._get_fn(self._c, buf.vr, buf.n, buf.values, buf.n), "fmi3GetFloat64")
        else:
            self._ok(self._get_fn(self._c, buf.vr, buf.n, buf.values), "fmi2GetReal")
        return buf.view

    # ---- Co-Simulation ----------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        """Advance a Co-Simulation FMU from *t* by *h*."""
        if self.fmi3:
            ev, term, early = self._flags
            status = self._do_step(
                self._c,
                t,
                h,
                True,
                ctypes.byref(ev),
                ctypes.byref(term),
                ctypes.byref(early),
                ctypes.byref(self._last),
            )
        else:
            status = self._do_step(self._c, t, h, 1)
        self._ok(status, f"doStep at t={t:g}")

    # ---- Model Exchange ---------------------------------------------------------------
    def read_states(self) -> np.ndarray:
        """Continuous states of an ME FMU into :attr:`x_view` (returned)."""
        self._fmu.getContinuousStates(self._x, self.n_states)
        return self.x_view

    def set_continuous(self, t: float, x: np.ndarray) -> None:
        """Set time and continuous states of an ME FMU."""
        self._ok(self._set_time(self._c, t), "setTime")
        self.x_view[:] = x
        self._ok(self._set_x(self._c, self._x, self.n_states), "setContinuousStates")

    def get_derivatives(self) -> np.ndarray:
        """ẋ of an ME FMU at the time/states/inputs last set, into :attr:`dx_view`."""
        self._ok(self._get_dx(self._c, self._dx, self.n_states), "get derivatives")
        return self.dx_view

    def derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        """ẋ of an ME FMU at time *t* and state *x* (inputs as last set)."""
        self.set_continuous(t, x)
        return self.get_derivatives()

    def completed_step(self) -> None:
        """Tell an ME FMU an integrator step is complete (handles step events)."""
        enter_event = self._fmu.completedIntegratorStep()[0]
        if enter_event:
            self._fmu.enterEventMode()
            self._settle_events()
            self._fmu.enterContinuousTimeMode()


def adapter_for(handle: FMUHandle, instance_name: str = "plant") -> FMUAdapter:
    """An :class:`FMUAdapter` for the extracted FMU *handle*."""
    return FMUAdapter(handle, instance_name)
