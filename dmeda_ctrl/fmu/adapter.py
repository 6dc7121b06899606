"""Thin, fast adapters over one FMU instance (FMI 2.0 / 3.0, Model Exchange / Co-Simulation).

One interface for the co-simulation master whatever the FMU is: ``FMUAdapter(handle, name)``
returns the adapter of the FMU's FMI version and interface, as FMPy splits ``fmi2`` and
``fmi3`` and within each the model (ME) and the slave (CS) — :class:`FMI2CoSimulationAdapter`,
:class:`FMI2ModelExchangeAdapter`, :class:`FMI3CoSimulationAdapter`,
:class:`FMI3ModelExchangeAdapter`. Each is made of the parts that vary independently:

- :class:`~dmeda_ctrl.fmu.adapter_base.AdapterBase` (:mod:`.adapter_base`): state, value
  buffers and their getters/setters, log messages, failed statuses, clean-up;
- one FMI version (:mod:`.adapter_fmi2`, :mod:`.adapter_fmi3`): instantiation and callbacks,
  the experiment set-up, the C calls of each value type, the step and event calls;
- one interface (:mod:`.adapter_cs`, :mod:`.adapter_me`): what the master does with the
  instance (``doStep``; or time, states, derivatives, event indicators and event iteration).

Instantiation goes through FMPy's public classes (``FMU2Model``, ``FMU2Slave``, ``FMU3Model``,
``FMU3Slave``: callbacks, resource location); every other FMI call goes through the ``ctypes``
binding of :mod:`.ffi` of the FMU's shared library with the C signatures of the standard, so
no private FMPy attribute is used and the calls do not change with the FMPy version (the
lowest supported one is the lower bound declared in ``pyproject.toml``). Value-reference and
value buffers are ctypes arrays allocated once (:class:`ValueBuffer`), so a communication
step costs a handful of foreign calls.

Statuses are named (``Discard``, ``Error``, ...), never shown as numbers. A terminate request
(FMI 3 ``terminateSimulation``, FMI 2 ``fmi2Discard`` with ``fmi2Terminated``, or an event
update asking to terminate) and a discarded step raise :class:`FMUStop`, which the master
turns into a clean early end of the run. FMU log messages are collected (never printed:
``--json`` keeps stdout clean) and appended to errors.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .adapter_base import AdapterBase, adapter_kind
from .adapter_fmi2 import FMI2CoSimulationCalls, FMI2ModelExchangeCalls
from .adapter_fmi3 import FMI3CoSimulationCalls, FMI3ModelExchangeCalls
from .ffi import STATUS_NAMES, EventInfo, FMUStop
from .reader import FMUHandle
from .values import ValueBuffer, VariableInfo, check_value, describe_variables

__all__ = [
    "FMUAdapter",
    "FMI2CoSimulationAdapter",
    "FMI2ModelExchangeAdapter",
    "FMI3CoSimulationAdapter",
    "FMI3ModelExchangeAdapter",
    "FMUStop",
    "EventInfo",
    "ValueBuffer",
    "VariableInfo",
    "adapter_for",
    "check_value",
    "describe_variables",
    "STATUS_NAMES",
]


class FMUAdapter(AdapterBase):
    """Master-side interface to one FMU instance; ``FMUAdapter(handle, name)`` builds the right one.

    Constructing ``FMUAdapter`` returns an instance of the subclass of the FMU's FMI version
    and interface (as :class:`pathlib.Path` returns a ``PosixPath``), so ``isinstance(a,
    FMUAdapter)`` holds for every adapter.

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

    def __new__(cls, handle: FMUHandle, instance_name: str = "plant") -> FMUAdapter:
        kind = _KINDS[adapter_kind(handle)] if cls is FMUAdapter else cls
        return super().__new__(kind)

    if TYPE_CHECKING:  # the calls of one interface, declared for the type checker only: callers
        # hold an FMUAdapter; at run time the CS and ME classes alone have their calls
        needs_completed_step: bool
        x_view: np.ndarray
        dx_view: np.ndarray
        z_view: np.ndarray
        _do_step: Any

        def do_step(self, t: float, h: float) -> None: ...
        def cs_stepper(self, buf: ValueBuffer) -> Callable[[int, float, float], None]: ...
        def record_time(self, t: float) -> None: ...
        def _cs2_outcome(self, status: int, t: float, h: float) -> None: ...
        def set_time(self, t: float) -> None: ...
        def get_states(self) -> np.ndarray: ...
        def set_states(self, x: np.ndarray) -> None: ...
        def get_derivatives(self) -> np.ndarray: ...
        def get_event_indicators(self) -> np.ndarray: ...
        def get_nominals(self) -> np.ndarray: ...
        def completed_step(self) -> bool: ...
        def enter_event_mode(self) -> None: ...
        def enter_continuous_time_mode(self) -> None: ...
        def event_iteration(self, max_iterations: int = 100) -> EventInfo: ...


class FMI2CoSimulationAdapter(FMI2CoSimulationCalls, FMUAdapter):
    """Adapter of an FMI 2.0 Co-Simulation FMU (see :class:`FMUAdapter`)."""


class FMI2ModelExchangeAdapter(FMI2ModelExchangeCalls, FMUAdapter):
    """Adapter of an FMI 2.0 Model Exchange FMU (see :class:`FMUAdapter`)."""


class FMI3CoSimulationAdapter(FMI3CoSimulationCalls, FMUAdapter):
    """Adapter of an FMI 3.0 Co-Simulation FMU (see :class:`FMUAdapter`)."""


class FMI3ModelExchangeAdapter(FMI3ModelExchangeCalls, FMUAdapter):
    """Adapter of an FMI 3.0 Model Exchange FMU (see :class:`FMUAdapter`)."""


#: The adapter class of each (FMI major version, interface).
_KINDS: dict[tuple[str, str], type[FMUAdapter]] = {
    ("2", "CS"): FMI2CoSimulationAdapter,
    ("2", "ME"): FMI2ModelExchangeAdapter,
    ("3", "CS"): FMI3CoSimulationAdapter,
    ("3", "ME"): FMI3ModelExchangeAdapter,
}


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
