"""Model Exchange calls of :class:`~dmeda_ctrl.fmu.adapter.FMUAdapter` (time, states, events)."""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError

from .ffi import EventInfo, FMUStop

__all__ = ["ModelExchangeCalls"]


class ModelExchangeCalls:
    """Mixin: the ME part of :class:`~dmeda_ctrl.fmu.adapter.FMUAdapter`."""

    name: str
    fmi3: bool
    time: float
    n_states: int
    n_indicators: int
    needs_completed_step: bool
    x_view: np.ndarray
    dx_view: np.ndarray
    z_view: np.ndarray
    _c: Any
    _x: Any
    _dx: Any
    _z: Any
    _nom: Any
    _flags: list[Any]
    _iflags: list[Any]
    _real: Any
    _event: Any
    _set_time: Any
    _set_x: Any
    _get_x: Any
    _get_dx: Any
    _get_z: Any

    def _check(self, status: int, what: str) -> None:  # provided by FMUAdapter
        raise NotImplementedError

    def _require_lib(self) -> Any:  # provided by FMUAdapter
        raise NotImplementedError

    def _last(self) -> str:  # provided by FMUAdapter
        raise NotImplementedError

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
            True when the FMU asks for an event after this step.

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
