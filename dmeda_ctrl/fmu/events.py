"""Model Exchange integration with events: the master-side solver of ME FMUs.

A :class:`ContinuousPart` is anything with continuous states, event indicators and FMI event
handling: one ME FMU with its inputs held over a communication step
(:class:`FMUPart`), or a whole system integrated monolithically (the ``"stage"`` coupling
of :mod:`.system`). :class:`MEIntegrator` advances a part from one communication point to
the next and handles, in the order of the FMI standard,

- **state events**: a change of an event indicator's domain (``z > 0`` vs ``z <= 0``) over
  an accepted step. With RK4 the crossing is located by bisection of the step fraction to
  ``event_tolerance`` seconds (RK4 restarted from the step's start state, so the located
  state is the RK4 solution at that time); with CVODES by CVODE's own root finding;
- **time events**: steps end exactly at the FMU's ``nextEventTime``;
- **step events**: ``completedIntegratorStep`` asking for Event Mode;
- **terminate requests** from any of them (:class:`~dmeda_ctrl.fmu.adapter.FMUStop`).

At an event the part enters Event Mode, iterates ``fmi2NewDiscreteStates`` /
``fmi3UpdateDiscreteStates`` to convergence, re-reads states whose values changed and
returns to Continuous-Time Mode.

Solvers: ``"rk4"`` (the toolbox's one RK4, :func:`~dmeda_ctrl.models.integrators.rk4_numeric`,
fixed sub-steps of at most ``max_step``) or ``"cvode"`` (FMPy's CVODE BDF wrapper with
relative tolerance ``tolerance``; for stiff FMUs).
"""

from __future__ import annotations

import math
import re
import time
from typing import Any, Protocol

import numpy as np

from dmeda_ctrl.errors import FMUInputError, SimulationError
from dmeda_ctrl.models.integrators import rk4_numeric

from .adapter import EventInfo, FMUAdapter, FMUStop

__all__ = ["ContinuousPart", "FMUPart", "MEIntegrator", "SOLVERS", "crossed", "solver_reason"]

#: Where SUNDIALS reports a failure inside itself (module and C file of its build).
_SOLVER_PLACE = re.compile(r" in module \w+, function \S+\.c\b")


def solver_reason(exc: BaseException) -> str:
    """FMPy's error without the solver's internal module and build path.

    Parameters
    ----------
    exc : BaseException
        The error FMPy raised.

    Returns
    -------
    str
        Its text, ``" in module cvHandleFailure, function <path>/cvode.c"`` removed.
    """
    return _SOLVER_PLACE.sub("", " ".join(str(exc).split()))


#: Master-side ME solvers.
SOLVERS = ("rk4", "cvode")


class ContinuousPart(Protocol):
    """What :class:`MEIntegrator` integrates."""

    n_states: int
    n_indicators: int

    def states(self) -> np.ndarray:
        """Current states (a copy).

        Returns
        -------
        ndarray
            The continuous states x at the current time (modifying it changes nothing).
        """
        ...

    def rate(self, t: float, x: np.ndarray) -> np.ndarray:
        """ẋ at (t, x) (a fresh array).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            States.

        Returns
        -------
        ndarray
            The state derivative, safe to keep across calls.
        """
        ...

    def indicators(self, t: float, x: np.ndarray) -> np.ndarray:
        """Event indicators at (t, x) (a fresh array).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            States.

        Returns
        -------
        ndarray
            The event indicators z; an event lies between two points where the sign of z
            changes.
        """
        ...

    def commit(self, t: float, x: np.ndarray) -> None:
        """Accept (t, x) as the current point.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            States.
        """

    def completed_step(self) -> bool:
        """Whether a step event is requested after an accepted step.

        Returns
        -------
        bool
            True when the part asks for an event after this step.
        """
        ...

    def handle_event(self) -> EventInfo:
        """Event Mode, event iteration, back to Continuous-Time Mode.

        Returns
        -------
        EventInfo
            What the event iteration found: new discrete states, a changed state vector,
            termination, the next time event.
        """
        ...

    def nominals(self) -> np.ndarray:
        """Nominal state values.

        Returns
        -------
        ndarray
            Scale of each state, for the error norm of the integrator.
        """
        ...


def crossed(z0: np.ndarray, z1: np.ndarray) -> bool:
    """Whether any event indicator changed its domain (``z > 0`` vs ``z <= 0``).

    Parameters
    ----------
    z0, z1 : ndarray
        Indicators at the start and the end of a step.

    Returns
    -------
    bool
        True when an event lies between the two points (located next by bisection).
    """
    return bool(np.any((z0 > 0.0) != (z1 > 0.0)))


class FMUPart:
    """One Model Exchange FMU as a :class:`ContinuousPart` (inputs held as last set).

    Parameters
    ----------
    fmu : FMUAdapter
        An initialised ME FMU in Continuous-Time Mode.
    """

    def __init__(self, fmu: FMUAdapter) -> None:
        self.fmu = fmu
        self.n_states = fmu.n_states
        self.n_indicators = fmu.n_indicators

    def states(self) -> np.ndarray:
        """Current continuous states.

        Returns
        -------
        ndarray
            The FMU's state vector at the current time.
        """
        return self.fmu.get_states().copy()

    def rate(self, t: float, x: np.ndarray) -> np.ndarray:
        """ẋ at (t, x).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            States.

        Returns
        -------
        ndarray
            The FMU's state derivative.
        """
        self.fmu.set_time(t)
        self.fmu.set_states(x)
        return self.fmu.get_derivatives().copy()

    def indicators(self, t: float, x: np.ndarray) -> np.ndarray:
        """Event indicators at (t, x).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            States.

        Returns
        -------
        ndarray
            The FMU's event indicators z; an event lies where the sign of z changes.
        """
        self.fmu.set_time(t)
        self.fmu.set_states(x)
        return self.fmu.get_event_indicators().copy()

    def commit(self, t: float, x: np.ndarray) -> None:
        """Set (t, x) as the FMU's current point.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            States.
        """
        self.fmu.set_time(t)
        self.fmu.set_states(x)

    def completed_step(self) -> bool:
        """``completedIntegratorStep`` of the FMU.

        Returns
        -------
        bool
            True when the FMU asks for an event after this step.
        """
        return self.fmu.completed_step()

    def handle_event(self) -> EventInfo:
        """Event Mode, event iteration, Continuous-Time Mode.

        Returns
        -------
        EventInfo
            What the FMU's event iteration returned (discrete states, values changed,
            termination, next time event).
        """
        self.fmu.enter_event_mode()
        info = self.fmu.event_iteration()
        if not info.terminate:
            self.fmu.enter_continuous_time_mode()
        return info

    def nominals(self) -> np.ndarray:
        """Nominal state values.

        Returns
        -------
        ndarray
            The FMU's nominal value of each state, as it reports them.
        """
        return self.fmu.get_nominals()


class MEIntegrator:
    """Advances a :class:`ContinuousPart` between communication points, handling events.

    Parameters
    ----------
    part : ContinuousPart
        What to integrate (at its current committed point).
    t0 : float
        Current time [s].
    solver : {"rk4", "cvode"}
        Master-side solver.
    max_step : float
        RK4 sub-step (and CVODE's maximum step) [s].
    tolerance : float
        Relative tolerance of CVODE.
    event_tolerance : float
        Width [s] to which RK4 locates a state event.
    next_event_time : float or None
        Pending time event (from initialisation).
    name : str
        For messages.
    """

    def __init__(
        self,
        part: ContinuousPart,
        t0: float,
        solver: str = "rk4",
        max_step: float = 1e-3,
        tolerance: float = 1e-6,
        event_tolerance: float = 1e-12,
        next_event_time: float | None = None,
        name: str = "FMU",
    ) -> None:
        if solver not in SOLVERS:
            raise FMUInputError(f"ME solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.part, self.t, self.solver, self.name = part, float(t0), solver, name
        self.max_step, self.tolerance, self.event_tolerance = (
            float(max_step),
            float(tolerance),
            float(event_tolerance),
        )
        self.next_event_time = next_event_time
        self.events = {"state": 0, "time": 0, "step": 0}
        self.event_times: list[float] = []
        self._z = part.indicators(self.t, part.states()) if part.n_indicators else np.zeros(0)
        self._cvode: Any = None
        self._restart = True
        #: ``time.perf_counter()`` value after which the integration stops with an error.
        self.deadline: float | None = None
        self.timeout: float | None = None

    def set_wall_limit(self, started: float, timeout: float | None) -> None:
        """Stop with :class:`SimulationError` once *timeout* seconds passed since *started*.

        Parameters
        ----------
        started : float
            ``time.perf_counter()`` at the start of the run.
        timeout : float or None
            Wall-time limit [s].
        """
        self.timeout = timeout
        self.deadline = None if timeout is None else started + timeout

    def _check_wall(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise SimulationError(
                f"the run exceeded its wall-time limit of {self.timeout:g} s at t = {self.t:.6g} s (--timeout)"
            )

    def inputs_changed(self) -> None:
        """Tell the integrator the held inputs jumped (CVODE restarts from the current point)."""
        self._restart = True
        if self.part.n_indicators:
            self._z = self.part.indicators(self.t, self.part.states())

    def advance(self, t1: float) -> float:
        """Integrate to *t1* (events handled on the way).

        Parameters
        ----------
        t1 : float
            Next communication point [s].

        Returns
        -------
        float
            The time reached (*t1*).

        Raises
        ------
        FMUStop
            When the FMU requests termination (the part is at the returned stop time).
        """
        scale = max(abs(t1), 1.0) * 1e-12
        while self.t < t1 - scale:
            target = t1
            nxt = self.next_event_time
            if nxt is not None and self.t - scale < nxt < t1 - scale:
                target = nxt
            if self.solver == "rk4":
                state_event = self._rk4_to(target, scale)
            else:
                state_event = self._cvode_to(target)
            step_event = self.part.completed_step()
            time_event = nxt is not None and abs(self.t - nxt) <= scale
            if state_event or step_event or time_event:
                self._event(state_event, step_event, time_event)
        self.t = t1 if abs(self.t - t1) <= scale else self.t
        return self.t

    def _event(self, state: bool, step: bool, time_event: bool) -> None:
        for kind, flag in (("state", state), ("step", step), ("time", time_event)):
            if flag:
                self.events[kind] += 1
        self.event_times.append(self.t)
        info = self.part.handle_event()
        if info.terminate:
            raise FMUStop(
                f"{self.name} requested termination at t = {self.t:.6g} s", "terminate", self.t, self.name
            )
        self.next_event_time = info.next_time
        x = self.part.states()
        if self.part.n_indicators:
            self._z = self.part.indicators(self.t, x)
        self.part.commit(self.t, x)
        self._restart = True

    # ---- RK4 -------------------------------------------------------------------------
    def _rk4_to(self, target: float, scale: float) -> bool:
        """RK4 sub-steps to *target*; stops at the first state event. Returns True on one."""
        part, rate = self.part, self.part.rate
        x = part.states()
        while self.t < target - scale:
            if self.deadline is not None:
                self._check_wall()
            h = min(self.max_step, target - self.t)
            if target - (self.t + h) <= scale:
                h = target - self.t
            x1 = rk4_numeric(rate, self.t, x, h)
            if part.n_indicators:
                z1 = part.indicators(self.t + h, x1)
                if crossed(self._z, z1):
                    te, xe, ze = self._locate(x, h)
                    self.t, self._z = te, ze
                    part.commit(te, xe)
                    return True
                self._z = z1
            if not np.all(np.isfinite(x1)):
                raise SimulationError(
                    f"{self.name}: non-finite state at t = {self.t + h:.6g} s (RK4 step {h:g} s)"
                )
            self.t = target if h == target - self.t else self.t + h
            x = x1
            part.commit(self.t, x)
            if self.t < target - scale and part.completed_step():
                self._event(False, True, False)
                x = part.states()
        return False

    def _locate(self, x0: np.ndarray, h: float) -> tuple[float, np.ndarray, np.ndarray]:
        """Bisect the step fraction to the first crossing; returns the point just after it."""
        part, t0 = self.part, self.t
        lo, hi = 0.0, 1.0
        x_hi = rk4_numeric(part.rate, t0, x0, h)
        z_hi = part.indicators(t0 + h, x_hi)
        iterations = max(1, math.ceil(math.log2(max(h / self.event_tolerance, 2.0))))
        for _ in range(min(iterations, 200)):
            mid = 0.5 * (lo + hi)
            xm = rk4_numeric(part.rate, t0, x0, mid * h)
            zm = part.indicators(t0 + mid * h, xm)
            if crossed(self._z, zm):
                hi, x_hi, z_hi = mid, xm, zm
            else:
                lo = mid
            if (hi - lo) * h <= self.event_tolerance:
                break
        return t0 + hi * h, x_hi, z_hi

    # ---- CVODE -----------------------------------------------------------------------
    def _cvode_to(self, target: float) -> bool:
        if self._cvode is None:
            self._cvode = _CVode(self.part, self.t, self.max_step, self.tolerance)
        elif self._restart:
            self._cvode.reset(self.t)
        self._restart = False
        self._check_wall()
        state_event, t_reached = self._cvode.step(self.t, target)
        self.t = t_reached
        self.part.commit(self.t, self._cvode.x.copy())
        if self.part.n_indicators:
            self._z = self.part.indicators(self.t, self._cvode.x.copy())
        return state_event


class _CVode:
    """FMPy's CVODE (BDF, dense direct solver, root finding) driving a ContinuousPart."""

    def __init__(self, part: ContinuousPart, t0: float, max_step: float, tolerance: float) -> None:
        from fmpy.sundials import CVodeSolver

        self.part = part
        n, nz = part.n_states, part.n_indicators
        self.x = part.states()
        self._t = t0

        def get_x(ptr: Any, size: int) -> None:
            np.ctypeslib.as_array(ptr, (size,))[:] = self.x if n else 1.0

        def set_x(ptr: Any, size: int) -> None:
            if n:
                self.x = np.ctypeslib.as_array(ptr, (size,)).copy()

        def get_dx(ptr: Any, size: int) -> None:
            np.ctypeslib.as_array(ptr, (size,))[:] = part.rate(self._t, self.x)

        def get_z(ptr: Any, size: int) -> None:
            np.ctypeslib.as_array(ptr, (size,))[:] = part.indicators(self._t, self.x)

        def get_nominals(ptr: Any, size: int) -> None:
            np.ctypeslib.as_array(ptr, (size,))[:] = part.nominals()

        def set_time(t: float) -> None:
            self._t = float(t)

        self._callbacks = (get_x, set_x, get_dx, get_z, get_nominals, set_time)
        self.solver = CVodeSolver(
            nx=n,
            nz=nz,
            get_x=get_x,
            set_x=set_x,
            get_dx=get_dx,
            get_z=get_z,
            get_nominals=get_nominals,
            set_time=set_time,
            input=_NoInput(),
            startTime=t0,
            maxStep=max_step,
            relativeTolerance=tolerance,
            maxNumSteps=100_000,
        )
        _quiet_sundials(self.solver)

    def reset(self, t: float) -> None:
        self.x = self.part.states()
        self.solver.reset(t)

    def step(self, t: float, target: float) -> tuple[bool, float]:
        try:
            state_event, _, t_reached = self.solver.step(t, target)
        except RuntimeError as exc:
            raise SimulationError(f"CVODE failed at t = {t:.6g} s ({solver_reason(exc)})") from None
        return bool(state_event), float(t_reached)


def _quiet_sundials(solver: Any) -> None:
    """Drop SUNDIALS' default error handler, which prints each failure on stderr with its
    build path (``[ERROR][rank 0][/home/runner/work/FMPy/...]``); FMPy's own handler, whose
    text the raised error carries, is pushed back."""
    from ctypes import c_int

    from fmpy.sundials import sundials_context as context

    clear = getattr(context.sundials_core, "SUNContext_ClearErrHandlers", None)
    if clear is None:
        return
    clear.argtypes, clear.restype = [context.SUNContext], c_int
    if clear(solver.sunctx) == 0:
        context.SUNContext_PushErrHandler(solver.sunctx, solver.ehfun_, None)


class _NoInput:
    """FMPy's CVODE wrapper applies inputs in its root function; the master holds them itself."""

    def apply(self, t: float, *args: Any, **kwargs: Any) -> None:
        return None
