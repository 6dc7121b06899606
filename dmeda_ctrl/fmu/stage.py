"""The ``"stage"`` coupling: a whole system as one :class:`~dmeda_ctrl.fmu.events.ContinuousPart`.

The continuous states of every ME FMU and native block are stacked; evaluating the
right-hand side at (t, x) sets every FMU's time and states, evaluates the signals at t,
refreshes the outputs that do not depend on inputs, resolves the direct-feedthrough blocks
in dependency order, sends every input and collects the derivatives. RK4 on this part is
the monolithic RK4 of the coupled ODE — for the plant FMU with the native controller it is
the toolbox's native RK4 closed loop, to round-off. Events of all ME FMUs are handled
together (indicators stacked; at an event every FMU runs its event iteration).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .adapter import EventInfo, FMUStop
from .blocks import FMUBlock
from .native import NativeBlock, SignalBlock
from .plan import RunPlan

__all__ = ["StagePart"]


class StagePart:
    """All continuous states of a system (ME FMUs and native blocks), coupled at every stage.

    Parameters
    ----------
    plan : RunPlan
        A prepared, initialised run plan with ``coupling="stage"``.
    """

    def __init__(self, plan: RunPlan) -> None:
        self.plan = plan
        self.fmus = [b for b in plan.blocks if isinstance(b, FMUBlock)]
        self.natives = [b for b in plan.blocks if isinstance(b, NativeBlock)]
        self.signals = [b for b in plan.blocks if isinstance(b, SignalBlock)]
        sizes = [b.adapter.n_states for b in self.fmus] + [b.x.size for b in self.natives]
        bounds = np.cumsum([0, *sizes])
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        self.n_states = int(bounds[-1])
        self.n_indicators = sum(b.adapter.n_indicators for b in self.fmus)
        ft = {b.name for b in plan.ft_blocks}
        self._plain_refresh = [
            b.refresh() for b in plan.blocks if b.name not in ft and not isinstance(b, SignalBlock)
        ]
        # the plan's exchange: feedthrough units in order (a loop: its Newton solve), the
        # inputs evaluated after their block sent again, then the other blocks' sends
        self._exchange = plan.exchange_calls()
        self._native_late = [b.refresh() for b in self.natives if b.name not in ft]
        nexts = [
            b.init_info.next_time
            for b in self.fmus
            if b.init_info is not None and b.init_info.next_time is not None
        ]
        self.next_event_time = min(nexts) if nexts else None
        self.integrator: Any = None

    def _set(self, t: float, x: np.ndarray) -> None:
        for b, sl in zip(self.fmus, self.slices):
            b.adapter.set_time(t)
            b.adapter.set_states(x[sl])
        for nb, sl in zip(self.natives, self.slices[len(self.fmus) :]):
            nb.x[:] = x[sl]

    def evaluate(self, t: float, x: np.ndarray) -> None:
        """Set (t, x) everywhere and resolve all values at that point.

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            Stacked states.
        """
        self._set(t, x)
        for s in self.signals:
            s.y[:] = np.asarray(s.sample(np.array([t])), dtype=float).reshape(-1)
        for r in self._plain_refresh:
            r(0, t)
        for call in self._exchange:
            call(0, t)
        for r in self._native_late:
            r(0, t)

    def states(self) -> np.ndarray:
        """Stacked current states.

        Returns
        -------
        ndarray
            The states of every ME FMU, then of every native block.
        """
        parts = [b.adapter.get_states().copy() for b in self.fmus] + [b.x.copy() for b in self.natives]
        return _stack(parts)

    def rate(self, t: float, x: np.ndarray) -> np.ndarray:
        """Stacked derivatives at (t, x).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            Stacked states.

        Returns
        -------
        ndarray
            The derivatives in the order of :meth:`states`.
        """
        self.evaluate(t, x)
        parts = [b.adapter.get_derivatives().copy() for b in self.fmus] + [
            b.xdot.copy() for b in self.natives
        ]
        return _stack(parts)

    def indicators(self, t: float, x: np.ndarray) -> np.ndarray:
        """Stacked event indicators at (t, x).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            Stacked states.

        Returns
        -------
        ndarray
            The event indicators of every ME FMU, concatenated.
        """
        self.evaluate(t, x)
        parts = [b.adapter.get_event_indicators().copy() for b in self.fmus]
        return _stack(parts)

    def commit(self, t: float, x: np.ndarray) -> None:
        """Accept (t, x).

        Parameters
        ----------
        t : float
            Time [s].
        x : ndarray
            Stacked states.
        """
        self.evaluate(t, x)

    def completed_step(self) -> bool:
        """``completedIntegratorStep`` of every ME FMU.

        Returns
        -------
        bool
            True when any FMU asks for an event after this step.
        """
        flags = [b.adapter.completed_step() for b in self.fmus]
        return any(flags)

    def handle_event(self) -> EventInfo:
        """Event iteration of every ME FMU (terminate if any asks; earliest next time event).

        Returns
        -------
        EventInfo
            Termination if any FMU asks for it, and the earliest next time event.
        """
        infos = []
        for b in self.fmus:
            b.adapter.enter_event_mode()
            info = b.adapter.event_iteration()
            if info.terminate:
                t = b.adapter.time
                raise FMUStop(f"{b.name} requested termination at t = {t:.6g} s", "terminate", t, b.name)
            b.adapter.enter_continuous_time_mode()
            infos.append(info)
        nexts = [i.next_time for i in infos if i.next_time is not None]
        return EventInfo(
            False,
            any(i.values_changed for i in infos),
            any(i.nominals_changed for i in infos),
            min(nexts) if nexts else None,
        )

    def nominals(self) -> np.ndarray:
        """Stacked nominal values (ones for native states).

        Returns
        -------
        ndarray
            In the order of :meth:`states`.
        """
        parts = [b.adapter.get_nominals() for b in self.fmus] + [np.ones(b.x.size) for b in self.natives]
        return _stack(parts)


def _stack(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0)
