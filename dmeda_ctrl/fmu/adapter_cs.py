"""The Co-Simulation part of an FMU adapter, common to FMI 2 and FMI 3 (the FMU steps itself).

The version classes (:mod:`.adapter_fmi2`, :mod:`.adapter_fmi3`) make the ``doStep`` call
and read its outcome (a terminate request, a discarded or early-returned step).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .adapter_base import AdapterBase
from .values import ValueBuffer

__all__ = ["CoSimulationCalls"]


class CoSimulationCalls(AdapterBase):
    """Co-Simulation calls of an adapter: the FMU integrates itself between communication points."""

    interface = "CS"
    needs_completed_step = False
    _do_step: Any

    def _bind_calls(self) -> None:
        self._do_step = self._call("DoStep")

    def _after_initialization(self) -> None:
        return None

    def record_time(self, t: float) -> None:
        """Record that the instance reached the communication point *t* by steps made elsewhere.

        :meth:`do_step` and the fused :meth:`cs_stepper` keep :attr:`time` themselves; the
        compiled loop (:mod:`.cloop`) calls ``doStep`` from C and records here where it got to.
        No FMU call.

        Parameters
        ----------
        t : float
            The instance's time after those steps [s].
        """
        self.time = float(t)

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
        raise NotImplementedError  # the version classes make the call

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
        self._accessor(buf, True)  # a type the version lacks, or no instance, fails here
        step, read = self.do_step, self.getter(buf)

        def generic(k: int, t: float, h: float) -> None:
            step(t, h)
            read()

        return generic
