"""Simulating an FMU on its own with FMPy (``fmpy.simulate_fmu``), safely.

The archive is checked and extracted with :func:`~dmeda_ctrl.fmu.reader.open_fmu`
(typed one-line errors); start values are checked against the variables (names with "did
you mean", integer ranges, declared min/max, settability); the solver and tolerance are
honoured or refused where they do not apply; a wall-time limit ends a run with an error,
never with a silently short result; a result holding NaN/inf raises
:class:`~dmeda_ctrl.errors.DivergenceError`. FMU log messages are collected instead of
printed.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from dmeda_ctrl.errors import DivergenceError, FMUError, FMUInputError, SimulationError
from dmeda_ctrl.limits import check_limit

from .adapter import VariableInfo, check_value, describe_variables
from .events import solver_reason
from .reader import open_fmu
from .values import flat_columns

__all__ = ["simulate_with_fmpy", "input_table", "check_start_values", "result_columns", "check_result"]


def input_table(t: Any, **signals: Any) -> np.ndarray:
    """FMPy input signal table: structured array with ``time`` and one field per input.

    Parameters
    ----------
    t : array-like
        Times [s].
    **signals
        Input name -> values (broadcast to the times).

    Returns
    -------
    structured ndarray
        What ``fmpy.simulate_fmu(input=…)`` takes.

    See Also
    --------
    simulate_with_fmpy : Takes the table as *input*.
    """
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


def check_start_values(
    variables: Mapping[str, VariableInfo], starts: Mapping[str, Any], source: str
) -> dict[str, Any]:
    """Check and convert start values by name (type, integer range, declared min/max).

    Parameters
    ----------
    variables : mapping
        Name -> :class:`~dmeda_ctrl.fmu.adapter.VariableInfo` of the FMU.
    starts : mapping
        Name -> value as given (strings from the command line are converted).
    source : str
        The FMU's name, for messages.

    Returns
    -------
    dict
        Name -> converted value.
    """
    out = {}
    for name, value in starts.items():
        var = variables.get(name)
        if var is None:
            close = difflib.get_close_matches(name, list(variables), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise FMUInputError(f"{source}: no variable named {name!r}{hint}")
        if not var.settable_start:
            raise FMUInputError(
                f"{source}: start value of {name!r} cannot be set ({var.causality}, initial={var.initial or 'calculated'})"
            )
        if var.size > 1 and isinstance(value, str):
            value = value.replace(",", " ").split()
        out[name] = check_value(var, value, f"{source}: start value of {name!r}")
    return out


def result_columns(res: np.ndarray) -> dict[str, np.ndarray]:
    """CSV columns of an FMPy result: array variables as ``y[1]``, ``y[2]``, ...

    Parameters
    ----------
    res : structured ndarray
        FMPy's result.

    Returns
    -------
    dict
        Column name -> 1-D array.
    """
    return flat_columns((name, res[name]) for name in res.dtype.names or ())


def check_result(res: np.ndarray, source: str) -> None:
    """Raise :class:`DivergenceError` at the earliest non-finite value of a result table (any column).

    Parameters
    ----------
    res : structured ndarray
        FMPy's result.
    source : str
        The FMU's name, for messages.
    """
    times = res["time"]
    first: tuple[int, str, Any] | None = None  # the earliest row with a non-finite value
    for name, col in result_columns(res).items():
        if col.dtype.kind == "f" and not np.all(np.isfinite(col)):
            i = int(np.argmax(~np.isfinite(col)))
            if first is None or i < first[0]:
                first = (i, name, col[i])
    if first is not None:
        i, name, value = first
        t = float(times[i])
        raise DivergenceError(
            f"{source}: diverged at t = {t:.6g} s: {name} is {value}", t=t, reason=f"{name} not finite"
        )


def simulate_with_fmpy(
    path: str | os.PathLike[str],
    duration: float | None = None,
    step: float | None = None,
    solver: str | None = None,
    tolerance: float | None = None,
    start_values: Mapping[str, Any] | None = None,
    input: np.ndarray | None = None,
    output: Sequence[str] | None = None,
    interface: str = "auto",
    timeout: float | None = None,
) -> np.ndarray:
    """Simulate an FMU with FMPy and return its result table (structured array).

    Parameters
    ----------
    path : path
        The FMU.
    duration : float, optional
        Simulated time from the default start time (default: the FMU's DefaultExperiment).
    step : float, optional
        Output interval; for Co-Simulation FMUs also the communication step; for the
        Euler solver also its step.
    solver : {"CVode", "Euler"}, optional
        Model Exchange solver (default CVode); refused for Co-Simulation.
    tolerance : float, optional
        Relative tolerance: of CVode (ME; default 1e-8), or passed to a CS FMU at
        initialisation (its own solver may use it).
    start_values : mapping, optional
        Start values by variable name (checked: type, integer range, declared min/max).
    input : structured array, optional
        Input table (see :func:`input_table`).
    output : list of str, optional
        Variables to record (default: all outputs).
    interface : {"auto", "ME", "CS"}
        Interface to simulate (case-insensitive; ``auto`` prefers CS).
    timeout : float, optional
        Wall-time limit [s]: the simulation runs in a child process that is killed when
        the limit is exceeded (an error, never a silently short result).

    Returns
    -------
    structured ndarray
        ``time`` and one field per recorded variable (sub-arrays for FMI 3 arrays).

    Raises
    ------
    DivergenceError
        When the result holds NaN/inf.

    See Also
    --------
    dmeda_ctrl.fmu.export.export_model : Export a model to simulate (its example calls this
        function on the FMU it builds).
    dmeda_ctrl.fmu.system.System : Several FMUs and native blocks together.

    Examples
    --------
    (Skipped here, it needs an FMU; :func:`~dmeda_ctrl.fmu.export.export_model` runs it.)

    >>> import dmeda_ctrl as dc
    >>> table = dc.simulate_with_fmpy("spring.fmu", duration=1.0, step=0.01)    # doctest: +SKIP
    >>> table.dtype.names                                                      # doctest: +SKIP
    ('time', 'x', 'v')
    """
    _check_arguments(duration, step, tolerance, timeout, solver)
    iface = str(interface).upper() if str(interface).lower() != "auto" else "auto"
    with open_fmu(path, interface=iface) as handle:
        name = handle.path.name
        if handle.interface == "CS" and solver is not None:
            raise FMUInputError(
                f"{name}: --solver applies to Model Exchange only; this FMU is simulated as Co-Simulation "
                "(its own solver; use --interface me to choose one)"
            )
        md = handle.model_description
        starts = check_start_values(describe_variables(md), dict(start_values or {}), name)
        t0, stop, step = _window(handle, duration, step)
        if input is not None:
            input = _complete_inputs(input, md)
        args = (handle, t0, stop, step, solver, tolerance, starts, input, output)
        if timeout is None:
            res = _run_fmpy(*args)
        else:
            res = _with_wall_limit(
                lambda: _run_fmpy(*args), timeout, f"{name}: simulating {t0:g} to {stop:g} s"
            )
    check_result(res, name)
    return res


def _check_arguments(
    duration: float | None,
    step: float | None,
    tolerance: float | None,
    timeout: float | None,
    solver: str | None,
) -> None:
    """Positive finite numbers and a known solver, before the FMU is opened."""
    for name, value in (
        ("duration", duration),
        ("step", step),
        ("tolerance", tolerance),
        ("timeout", timeout),
    ):
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise FMUInputError(f"{name} must be a positive finite number, got {value!r}")
    if solver is not None and solver not in ("CVode", "Euler"):
        raise FMUInputError(f"solver must be CVode or Euler, got {solver!r}")


def _window(handle: Any, duration: float | None, step: float | None) -> tuple[float, float, float | None]:
    """Start, stop and output step from the arguments and the DefaultExperiment (samples limited)."""
    exp = handle.model_description.defaultExperiment
    t0 = float(exp.startTime) if exp is not None and exp.startTime is not None else 0.0
    if duration is None:
        stop = float(exp.stopTime) if exp is not None and exp.stopTime is not None else t0 + 1.0
    else:
        stop = t0 + float(duration)
    if step is None and handle.interface == "CS" and exp is not None and exp.stepSize is not None:
        step = float(exp.stepSize)
    if step is not None:
        what = f"{handle.path.name}: {stop - t0:g} s at an output interval of {step:g} s"
        check_limit("samples", (stop - t0) / step + 1, what)
    return t0, stop, step


def _with_wall_limit(fn: Any, timeout: float, what: str) -> Any:
    """Run *fn* in a forked child process; kill it after *timeout* seconds.

    A wall-time limit must hold even inside one long foreign call (a CS FMU's ``doStep``
    over a huge step), so the work runs where it can be stopped.
    """
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    receive, send = ctx.Pipe(duplex=False)

    def child() -> None:
        try:
            send.send(("ok", fn()))
        except BaseException as exc:  # noqa: BLE001 - every failure is reported to the parent
            send.send(("error", type(exc).__name__, str(exc), getattr(exc, "t", None)))
        finally:
            send.close()

    proc = ctx.Process(target=child, daemon=True)
    proc.start()
    send.close()
    try:
        if not receive.poll(timeout):
            raise SimulationError(f"{what} exceeded the wall-time limit of {timeout:g} s (--timeout)")
        message = receive.recv()
    except EOFError:
        raise FMUError(
            f"{what}: the simulation process ended without a result (crashed in the FMU?)"
        ) from None
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        receive.close()
    if message[0] == "ok":
        return message[1]
    kind, text, t = message[1], message[2], message[3]
    errors = {"FMUInputError": FMUInputError, "LimitError": FMUInputError, "SimulationError": SimulationError}
    if kind == "DivergenceError":
        raise DivergenceError(text, t=t)
    raise errors.get(kind, FMUError)(text)


def _run_fmpy(
    handle: Any,
    t0: float,
    stop: float,
    step: float | None,
    solver: str | None,
    tolerance: float | None,
    starts: dict[str, Any],
    input: np.ndarray | None,
    output: Sequence[str] | None,
) -> np.ndarray:
    import fmpy

    messages: list[str] = []
    me = handle.interface == "ME"
    solver = solver or "CVode"

    def logger(*args: Any) -> None:
        messages.append(
            " ".join(a.decode(errors="replace") if isinstance(a, bytes) else str(a) for a in args[-1:])
        )

    try:
        with _native_stderr_to_exception():
            res = fmpy.simulate_fmu(
                str(handle.directory),
                model_description=handle.model_description,
                start_time=t0,
                stop_time=stop,
                solver=solver,
                step_size=step if me and solver == "Euler" else None,
                relative_tolerance=tolerance if tolerance is not None else (1e-8 if me else None),
                output_interval=step,
                fmi_type="ModelExchange" if me else "CoSimulation",
                start_values=starts,
                input=input,
                output=output,
                logger=logger,
            )
    except Exception as exc:  # noqa: BLE001 - FMPy raises bare Exceptions
        last = f": {messages[-1]}" if messages else ""
        raise FMUError(f"{handle.path.name}: FMPy simulation failed ({solver_reason(exc)}){last}") from None
    return res


#: "in module cvHandleFailure, function /home/runner/work/FMPy/.../cvode.c" of FMPy's CVode errors.
@contextlib.contextmanager
def _native_stderr_to_exception() -> Iterator[None]:
    """Within the block, what native code writes on file descriptor 2 is held back.

    SUNDIALS prints each CVode failure as ``[ERROR][rank 0][<its build path>]...`` before
    FMPy raises it; the raised error carries the same reason, so on failure those lines are
    dropped, and on success they are passed on unchanged.
    """
    try:
        saved = os.dup(2)
    except OSError:  # no file descriptor 2 to redirect
        saved = -1
    if saved < 0:
        yield
        return
    with tempfile.TemporaryFile() as held:
        sys.stderr.flush()
        os.dup2(held.fileno(), 2)
        failed = True
        try:
            yield
            failed = False
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            if not failed:
                held.seek(0)
                text = held.read(2**16).decode(errors="replace")
                if text:
                    sys.stderr.write(text)
