"""Simulating an FMU on its own with FMPy (``fmpy.simulate_fmu``), safely.

The archive is checked and extracted with :func:`~dmeda_ctrl.fmu.reader.open_fmu`
(typed one-line errors), start values are checked against the variable names, and FMU
log messages are collected instead of printed.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from dmeda_ctrl.errors import FMUError, FMUInputError

from .reader import open_fmu

__all__ = ["simulate_with_fmpy", "input_table"]


def input_table(t, **signals) -> np.ndarray:
    """FMPy input signal table: structured array with ``time`` and one field per input."""
    t = np.asarray(t, dtype=float)
    dtype = [("time", float)] + [(name, float) for name in signals]
    table = np.zeros(t.size, dtype=dtype)
    table["time"] = t
    for name, values in signals.items():
        table[name] = np.broadcast_to(np.asarray(values, dtype=float), t.shape)
    return table


def _complete_inputs(table: np.ndarray, md: Any) -> np.ndarray:
    """Add constant columns (start values) for inputs the table lacks (FMPy would warn)."""
    names = table.dtype.names or ()
    if "time" not in names:
        raise FMUInputError("input table needs a 'time' column")
    inputs = {v.name: v for v in md.modelVariables if v.causality == "input"}
    unknown = [n for n in names if n != "time" and n not in inputs]
    if unknown:
        raise FMUInputError(f"input table column(s) {', '.join(unknown)} are not inputs of the FMU")
    missing = [n for n in inputs if n not in names]
    if not missing:
        return table
    full = np.zeros(table.size, dtype=list(table.dtype.descr) + [(n, float) for n in missing])
    for n in names:
        full[n] = table[n]
    for n in missing:
        start = inputs[n].start
        full[n] = float(start) if start is not None else 0.0
    return full


def simulate_with_fmpy(
    path: str | os.PathLike[str],
    duration: float | None = None,
    step: float | None = None,
    solver: str = "CVode",
    tolerance: float = 1e-8,
    start_values: Mapping[str, float] | None = None,
    input=None,
    output=None,
    interface: str = "auto",
) -> np.ndarray:
    """Simulate an FMU with FMPy and return its result table (structured array).

    Parameters
    ----------
    path : path
        The FMU.
    duration : float, optional
        Simulated time from the default start time (default: the FMU's DefaultExperiment).
    step : float, optional
        Output interval; for Co-Simulation FMUs also the communication step.
    solver : {"CVode", "Euler"}
        Model Exchange solver.
    tolerance : float
        Relative tolerance of CVode.
    start_values : mapping, optional
        Start values by variable name.
    input : structured array, optional
        Input table (see :func:`input_table`).
    output : list of str, optional
        Variables to record (default: all outputs).
    """
    import fmpy

    for name, value in (("duration", duration), ("step", step), ("tolerance", tolerance)):
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise FMUInputError(f"{name} must be a positive finite number, got {value!r}")
    if solver not in ("CVode", "Euler"):
        raise FMUInputError(f"solver must be CVode or Euler, got {solver!r}")
    starts = dict(start_values or {})
    messages: list[str] = []
    with open_fmu(path, interface=interface) as handle:
        md = handle.model_description
        for name, value in starts.items():
            if name not in handle.variables:
                close = difflib.get_close_matches(name, list(handle.variables), n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise FMUInputError(f"{handle.path.name}: no variable named {name!r}{hint}")
            if not math.isfinite(float(value)):
                raise FMUInputError(f"start value of {name!r} is not finite")
        exp = md.defaultExperiment
        t0 = float(exp.startTime) if exp is not None and exp.startTime is not None else 0.0
        if duration is None:
            stop = float(exp.stopTime) if exp is not None and exp.stopTime is not None else t0 + 1.0
        else:
            stop = t0 + float(duration)
        if input is not None:
            input = _complete_inputs(input, md)
        if step is None and handle.interface == "CS" and exp is not None and exp.stepSize is not None:
            step = float(exp.stepSize)

        def logger(*args: Any) -> None:
            messages.append(" ".join(str(a) for a in args[-1:]))

        try:
            return fmpy.simulate_fmu(
                str(handle.directory),
                model_description=md,
                start_time=t0,
                stop_time=stop,
                solver=solver,
                step_size=step if handle.interface == "ME" and solver == "Euler" else None,
                relative_tolerance=tolerance,
                output_interval=step,
                fmi_type="ModelExchange" if handle.interface == "ME" else "CoSimulation",
                start_values=starts,
                input=input,
                output=output,
                logger=logger,
            )
        except FMUInputError:
            raise
        except Exception as exc:  # noqa: BLE001 - FMPy raises bare Exceptions
            last = f": {messages[-1]}" if messages else ""
            raise FMUError(f"{handle.path.name}: FMPy simulation failed ({exc}){last}") from None
