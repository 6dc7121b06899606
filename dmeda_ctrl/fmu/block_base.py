"""The interface every block of a co-simulation :class:`~dmeda_ctrl.fmu.system.System` implements.

- :class:`Port`: one input or output (its type, shape, causality and variability).
- :class:`Block`: the base class: the ports, the direct feedthrough (which inputs an output
  depends on without delay) and the run-time hooks the system calls at each communication
  point (``send``, ``refresh``, ``advance``), each a no-op until a subclass gives it work.

The blocks themselves: :class:`~dmeda_ctrl.fmu.blocks.FMUBlock` (an FMU instance),
:class:`~dmeda_ctrl.fmu.native.NativeBlock` and :class:`~dmeda_ctrl.fmu.native.SignalBlock`
(CasADi blocks).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUInputError

__all__ = ["Port", "Block"]


@dataclass(frozen=True)
class Port:
    """One input or output of a block.

    Attributes
    ----------
    name : str
    type : str
        ``Float64``, ``Int32``, ``Boolean``, ... (see :class:`~dmeda_ctrl.fmu.adapter.VariableInfo`).
    shape : tuple of int
        ``()`` for scalars.
    causality : str
        ``input``, ``output``, ``parameter``, ``local``, ...
    variability : str
    """

    name: str
    type: str = "Float64"
    shape: tuple[int, ...] = ()
    causality: str = "output"
    variability: str = "continuous"

    @property
    def size(self) -> int:
        """Number of scalar values."""
        return int(np.prod(self.shape)) if self.shape else 1


class Block:
    """Base class: ports, feedthrough and the run-time hooks the system calls.

    Parameters
    ----------
    name : str
        Instance name (``"plant"``, ``"ctrl"``).
    """

    kind = "block"

    def __init__(self, name: str) -> None:
        if not name or not name.replace("_", "a").isalnum() or name[0].isdigit():
            raise FMUInputError(f"instance name must be an identifier, got {name!r}")
        self.name = name
        self.variables: dict[str, Port] = {}
        self.stop_time: float | None = None
        #: output -> the inputs it depends on without delay (filled by the subclasses)
        self._deps: dict[str, set[str]] = {}

    # ---- description -------------------------------------------------------------------
    @property
    def inputs(self) -> list[str]:
        """Input names.

        Returns
        -------
        list of str
            The names a connection can target, in the block's order.
        """
        return [n for n, p in self.variables.items() if p.causality == "input"]

    @property
    def outputs(self) -> list[str]:
        """Output names.

        Returns
        -------
        list of str
            The names a connection can read, in the block's order.
        """
        return [n for n, p in self.variables.items() if p.causality == "output"]

    def depends(self, output: str) -> set[str]:
        """Inputs that *output* depends on without delay (direct feedthrough).

        FMU blocks take them from the model structure, native blocks from CasADi's Jacobian
        sparsity; signal blocks have none.

        Parameters
        ----------
        output : str
            Output name.

        Returns
        -------
        set of str
            Empty when *output* only depends on the state (no algebraic loop through it).
        """
        return self._deps.get(output, set())

    @property
    def feedthrough(self) -> bool:
        """Whether any output depends directly on an input."""
        return any(self.depends(o) for o in self.outputs)

    # ---- run time ----------------------------------------------------------------------
    def prepare(
        self, t0: float, t_end: float, h: float, grid: np.ndarray, options: Mapping[str, Any]
    ) -> None:
        """Allocate buffers, instantiate, set parameters/start values, enter initialisation.

        Parameters
        ----------
        t0, t_end, h : float
            Start, stop and communication step [s].
        grid : ndarray
            Communication points.
        options : mapping
            System options (solver, tolerance, ...).
        """

    def output_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The array (and slice) holding output *name* at run time.

        Parameters
        ----------
        name : str
            Output name.

        Returns
        -------
        tuple
            ``(array, slice)``.
        """
        raise NotImplementedError

    def input_array(self, name: str) -> tuple[np.ndarray, slice]:
        """The array (and slice) input *name* is written to at run time.

        Parameters
        ----------
        name : str
            Input name.

        Returns
        -------
        tuple
            ``(array, slice)``.
        """
        raise NotImplementedError

    def send(self) -> Callable[[int, float], None]:
        """A function ``f(k, t)`` pushing the written inputs to the block (after the copies).

        Returns
        -------
        callable
            Called by the master at communication point k, time t.
        """
        return _noop2

    def refresh(self) -> Callable[[int, float], None]:
        """A function ``f(k, t)`` updating the output arrays from the current inputs.

        Returns
        -------
        callable
            Called by the master at communication point k, time t.
        """
        return _noop2

    def advance(self) -> Callable[[int, float, float], None]:
        """A function ``f(k, t, h)`` advancing the block from *t* by *h* (outputs updated).

        Returns
        -------
        callable
            Called by the master with the step h; raises when the block cannot make the
            step.
        """
        return _noop3

    def finish_initialization(self) -> None:
        """Leave Initialization Mode (FMUs)."""

    def last_step(self, h: float) -> None:
        """Called before the last communication step when it is shortened to *h* (stop time).

        Blocks whose step length is built in (native blocks) rebuild it; the others take
        *h* from ``advance``.

        Parameters
        ----------
        h : float
            Length of the last step [s].
        """

    @property
    def variable_step(self) -> bool:
        """Whether the block can take a communication step shorter than the others.

        Returns
        -------
        bool
            True unless the block needs every communication step of the same length.
        """
        return True

    def records(self) -> list[tuple[str, np.ndarray]]:
        """Arrays recorded at each communication point, by column prefix.

        Returns
        -------
        list of (str, ndarray)
            Column prefix and the array whose current values the master copies into the
            result.
        """
        return []

    def summary(self) -> dict[str, Any]:
        """Facts for the run summary.

        Returns
        -------
        dict
            JSON-ready facts (kind, interface, counters) for the run's ``meta``.
        """
        return {"kind": self.kind}

    def close(self) -> None:
        """Release resources (idempotent)."""


def _noop2(k: int, t: float) -> None:
    return None


def _noop3(k: int, t: float, h: float) -> None:
    return None
