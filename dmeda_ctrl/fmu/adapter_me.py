"""The Model Exchange part of an FMU adapter, common to FMI 2 and FMI 3 (time, states, events).

The master integrates the FMU's states; the version classes (:mod:`.adapter_fmi2`,
:mod:`.adapter_fmi3`) make the two calls whose arguments differ between the versions
(``completedIntegratorStep`` and the discrete-state update) and name the derivative call.
"""

from __future__ import annotations

import ctypes

import numpy as np

from dmeda_ctrl.errors import FMUError

from .adapter_base import AdapterBase
from .ffi import EventInfo
from .reader import FMUHandle
from .values import n_states

__all__ = ["ModelExchangeCalls"]

_c_double = ctypes.c_double


class ModelExchangeCalls(AdapterBase):
    """Model Exchange calls of an adapter.

    Attributes
    ----------
    n_states, n_indicators : int
        Continuous states and event indicators.
    needs_completed_step : bool
        Whether the FMU wants ``completedIntegratorStep`` after each integrator step.
    x_view, dx_view, z_view : ndarray
        States, derivatives and event indicators last read (overwritten by the next read).
    """

    interface = "ME"
    #: The derivative call's full name (the versions name it differently).
    derivatives_call = ""

    def __init__(self, handle: FMUHandle, instance_name: str = "plant") -> None:
        super().__init__(handle, instance_name)
        md = handle.model_description
        self.n_states = n_states(md, self.variables)
        self.n_indicators = int(md.numberOfEventIndicators or 0)
        self.needs_completed_step = bool(getattr(md.modelExchange, "needsCompletedIntegratorStep", True))
        n, nz = max(self.n_states, 1), max(self.n_indicators, 1)
        self._x, self._dx, self._z = (_c_double * n)(), (_c_double * n)(), (_c_double * nz)()
        self._nom = (_c_double * n)()
        self.x_view = np.ctypeslib.as_array(self._x)[: self.n_states]
        self.dx_view = np.ctypeslib.as_array(self._dx)[: self.n_states]
        self.z_view = np.ctypeslib.as_array(self._z)[: self.n_indicators]

    # ---- hooks of the version classes --------------------------------------------------
    def _completed_integrator_step(self) -> tuple[bool, bool]:
        """``completedIntegratorStep``: (enter event mode, terminate) (version)."""
        raise NotImplementedError

    def _update_discrete(self) -> tuple[bool, bool, bool, bool, bool, float]:
        """One discrete-state update: (again, terminate, nominals changed, values changed,
        next event time defined, next event time) (version)."""
        raise NotImplementedError

    # ---- interface --------------------------------------------------------------------
    def _bind_calls(self) -> None:
        self._set_time = self._call("SetTime")
        self._set_x = self._call("SetContinuousStates")
        self._get_x = self._call("GetContinuousStates")
        self._get_dx = self._require_lib()[self.derivatives_call]
        self._get_z = self._call("GetEventIndicators")

    def _after_initialization(self) -> EventInfo:
        info = self.event_iteration()
        self.enter_continuous_time_mode()
        return info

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
            A view that the next call overwrites (copy it to keep it).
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
            A view that the next call overwrites (copy it to keep it).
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
            A view that the next call overwrites (copy it to keep it).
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
            The scale of each state for the integrator's error norm.
        """
        if not self.n_states:
            return np.ones(0)
        status = self._call("GetNominalsOfContinuousStates")(self._c, self._nom, self.n_states)
        out = np.ctypeslib.as_array(self._nom)[: self.n_states].copy()
        if status > 1 or not np.all(np.isfinite(out)) or np.any(out <= 0):
            return np.ones(self.n_states)
        return out

    def completed_step(self) -> bool:
        """``completedIntegratorStep``: whether the FMU asks for an event (step event).

        Returns
        -------
        bool
            True when the FMU asks for an event after this step.

        Raises
        ------
        FMUStop
            When the FMU requests termination.
        """
        if not self.needs_completed_step:
            return False
        enter, terminate = self._completed_integrator_step()
        if terminate:
            raise self._terminated(self.time)
        return enter

    def enter_event_mode(self) -> None:
        """Enter Event Mode (ME)."""
        self._check(self._call("EnterEventMode")(self._c), "enterEventMode")

    def enter_continuous_time_mode(self) -> None:
        """Enter Continuous-Time Mode (ME)."""
        self._check(self._call("EnterContinuousTimeMode")(self._c), "enterContinuousTimeMode")

    def event_iteration(self, max_iterations: int = 100) -> EventInfo:
        """Iterate ``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates`` until converged.

        Parameters
        ----------
        max_iterations : int
            Bound on the iterations (an FMU that never converges is an error).

        Returns
        -------
        EventInfo
            Whether discrete states or continuous states changed, termination, and the next
            time event.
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
