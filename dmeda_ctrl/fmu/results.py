"""What a system run gives, and the checks during it.

:class:`SystemResult` holds the outputs recorded at every communication point (CSV columns
``time,<instance>.<output>``); :func:`check_finite` raises
:class:`~dmeda_ctrl.errors.DivergenceError` at the first non-finite value and
:func:`wall_check` ends a run beyond its wall-time limit.  Used by :mod:`.runner`, returned
by :meth:`dmeda_ctrl.fmu.system.System.run`.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.errors import DivergenceError, FMUInputError, SimulationError
from dmeda_ctrl.io import atomic_path, open_temporary

from .csvwrite import csv_bytes, csv_chunks
from .values import flat_columns

__all__ = [
    "SystemResult",
    "check_finite",
    "FiniteCheck",
    "wall_check",
    "csv_text",
    "write_columns",
    "result_format",
    "suffix_format",
    "require_finite_columns",
    "RESULT_FORMATS",
]


@dataclass(frozen=True, eq=False)
class SystemResult:
    """Recorded outputs of a system run.

    Attributes
    ----------
    time : ndarray (N,)
        Communication points [s].
    outputs : dict
        ``"instance.output"`` -> array ``(N,)`` or ``(N, *shape)`` (FMI 3 arrays).
    states : dict
        Native block name -> states array ``(N, n)`` (names in ``meta["blocks"]``).
    stopped : dict or None
        ``kind`` (``terminate``/``discard``), ``instance``, ``t``, ``message`` when an FMU
        ended the run early; the arrays then end at the last complete communication point.
    meta : dict
        Steps, step, order, coupling, wall time, steps per second, per-block facts.

    See Also
    --------
    dmeda_ctrl.fmu.system.System.run : Builds it.

    Examples
    --------
    >>> import casadi as ca
    >>> import dmeda_ctrl as dc
    >>> x, u, t, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("t"), ca.SX.sym("p", 0)
    >>> decay = dc.NativeBlock("d", ca.Function("decay", [x, u, t, p], [x, -x]), inputs=[],
    ...                        outputs=["y"], states=["x"], x0=[1.0])
    >>> with dc.System([decay], []) as system:
    ...     result = system.run(1.0, 0.1)
    >>> result.time.size, round(result.final()["d.y"], 4)                  # e^-1 = 0.3679
    (11, 0.3679)
    >>> list(result.columns())
    ['time', 'd.y']
    """

    time: np.ndarray
    outputs: dict[str, np.ndarray]
    states: dict[str, np.ndarray]
    stopped: dict[str, Any] | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        """True when the run reached its stop time."""
        return self.stopped is None

    def columns(self) -> dict[str, np.ndarray]:
        """Flat CSV columns: ``time`` and one per scalar (``y[1]``, ``y[2]`` for arrays).

        Returns
        -------
        dict
            Column name -> ndarray (N,), in the order a CSV writes them.
        """
        return {"time": self.time, **flat_columns(self.outputs.items())}

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`columns` atomically: CSV, ``.npz`` or ``.mat`` by the suffix.

        Every float of the CSV reads back bit for bit (:func:`write_columns`).

        Parameters
        ----------
        path : path
            Target file (``.csv``, ``.npz`` or ``.mat``).
        """
        write_columns(path, self.columns())

    def final(self) -> dict[str, Any]:
        """Last value of every output (lists for arrays).

        Returns
        -------
        dict
            ``"instance.output"`` -> value at the last communication point.
        """
        return {k: _jsonable(v[-1]) for k, v in self.outputs.items()}

    def to_dict(self) -> dict[str, Any]:
        """Run summary (no time series).

        Returns
        -------
        dict
            Start and end time, samples, how the run ended, the final values and ``meta``
            (JSON-ready).
        """
        return {
            "t_start": float(self.time[0]),
            "t_end": float(self.time[-1]),
            "samples": int(self.time.size),
            "complete": self.complete,
            "stopped": self.stopped,
            "final": self.final(),
            "meta": self.meta,
        }


#: Result file formats by suffix: CSV (exact text), NumPy ``.npz``, MATLAB v5 ``.mat``.
RESULT_FORMATS = {".csv": "csv", ".npz": "npz", ".mat": "mat"}


def result_format(path: str | os.PathLike[str], option: str = "--csv") -> str:
    """The format a result file's suffix chooses (``csv``, ``npz`` or ``mat``).

    Parameters
    ----------
    path : path
        The result file.
    option : str
        The option that named it, for the message.

    Returns
    -------
    str
        ``"csv"``, ``"npz"`` or ``"mat"`` (the writer that *path*'s suffix selects, any case).

    Raises
    ------
    FMUInputError
        Any other suffix (the message names the valid ones).
    """
    return suffix_format(path, RESULT_FORMATS, "result", option)


def suffix_format(path: str | os.PathLike[str], formats: Mapping[str, str], kind: str, option: str) -> str:
    """The format *path*'s suffix (any case) chooses among *formats*, or a typed refusal.

    Parameters
    ----------
    path : path
        The file.
    formats : mapping
        Lower-case suffix (``".csv"``) -> format name.
    kind : str
        What the file is (``"result"``, ``"figure"``), for the message.
    option : str
        The option that named it, for the message.

    Returns
    -------
    str
        ``formats[suffix]``.

    Raises
    ------
    FMUInputError
        A suffix not in *formats* (the message names the valid ones).
    """
    suffix = Path(path).suffix.lower()
    if suffix not in formats:
        raise FMUInputError(
            f"{option} {os.fspath(path)}: unknown {kind} format {suffix or '(no suffix)'!r}; "
            f"the suffix chooses it: {', '.join(formats)}"
        )
    return formats[suffix]


def csv_text(columns: Mapping[str, Any]) -> str:
    """Columns of equal length as CSV text: a header row, then one line per row.

    Every float is written as Python's ``repr`` writes it, so that it reads back bit for bit
    (:mod:`.csvwrite`: compiled, or ``repr`` itself), integers as such, Booleans as 1/0,
    strings double-quoted (quotes doubled).

    Parameters
    ----------
    columns : mapping
        Column name -> 1-D array (or sequence).

    Returns
    -------
    str
        Newline-terminated lines (only the header for empty columns).

    Raises
    ------
    DivergenceError
        A float column holds a NaN or infinity.
    """
    return csv_bytes(columns).decode()


def write_columns(path: str | os.PathLike[str], columns: Mapping[str, Any]) -> None:
    """Write columns atomically as CSV, ``.npz`` (NumPy) or ``.mat`` (MATLAB v5), by the suffix.

    ``.npz`` holds one array per column under its name; ``.mat`` one variable per column
    under a MATLAB name (``plant.x`` -> ``plant_x``, ``y[1]`` -> ``y_1_``) and
    ``column_names``, the original names in column order (a cell array).

    Parameters
    ----------
    path : path
        Target file; its suffix chooses the format (:func:`result_format`).
    columns : mapping
        Column name -> 1-D array.

    Raises
    ------
    FMUInputError
        An unknown suffix; for ``.mat``, two columns with the same MATLAB name.
    DivergenceError
        A NaN or infinity in a float column: nothing is written.
    """
    fmt = result_format(path)
    if fmt == "csv":
        with atomic_path(path) as tmp, open_temporary(tmp) as fh:
            for piece in csv_chunks(columns):  # a non-finite value raises: the temporary goes
                fh.write(piece)
        return
    arrays: dict[str, Any] = {k: np.asarray(v) for k, v in columns.items()}
    require_finite_columns(arrays)
    if fmt == "mat":
        arrays = _mat_variables(arrays)
    with atomic_path(path) as tmp, open_temporary(tmp) as fh:
        if fmt == "npz":
            np.savez(fh, **arrays)
        else:
            from scipy.io import savemat

            savemat(fh, arrays, format="5", oned_as="column", do_compression=False)


def require_finite_columns(arrays: Mapping[str, Any]) -> None:
    """Raise :class:`DivergenceError` at the first NaN or infinity of a float column.

    Parameters
    ----------
    arrays : mapping
        Column name -> 1-D array; ``time``, if present, dates the message.

    Raises
    ------
    DivergenceError
        Naming the column, its value, the row and the time.
    """
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    time_ = arrays.get("time")
    for name, a in arrays.items():
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            row = int(np.argmin(np.isfinite(a)))
            at = f" at t = {float(time_[row]):.6g} s" if time_ is not None and name != "time" else ""
            raise DivergenceError(
                f"non-finite value ({a[row]}) of {name}{at} (row {row + 1}): "
                "nothing is written for a diverged run",
                reason=f"non-finite {name}",
            )


_MAT_NAME_MAX = 63  # MATLAB's namelengthmax


def _mat_variables(arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The columns under MATLAB variable names, and ``column_names`` (refused: a clash)."""
    out: dict[str, Any] = {}
    for name, a in arrays.items():
        var = re.sub(r"\W", "_", name, flags=re.ASCII)
        var = var if var[:1].isalpha() else "c_" + var
        if len(var) > _MAT_NAME_MAX or var in out or var == "column_names":
            why = "is longer than MATLAB's 63 characters" if len(var) > _MAT_NAME_MAX else "clashes"
            raise FMUInputError(
                f"column {name!r}: its MATLAB variable name {var!r} {why}; write .csv or .npz instead"
            )
        out[var] = a
    out["column_names"] = np.array(list(arrays), dtype=object)
    return out


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()]
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v)
    return v


def check_finite(times: np.ndarray, arrays: Mapping[str, np.ndarray], upto: int, start: int = 0) -> None:
    """Raise :class:`DivergenceError` at the earliest non-finite value in rows ``[start, upto]``.

    The one numerical-validity check of the co-simulation master (the simulation
    monitor can take its place).

    Parameters
    ----------
    times : ndarray
        Communication points.
    arrays : mapping
        Name -> float record array ``(N, m)``.
    upto : int
        Last row to check.
    start : int
        First row to check (rows before it were checked already).
    """
    first: tuple[int, str] | None = None  # the earliest bad row over every array
    for name, arr in arrays.items():
        block = arr[start : upto + 1]
        if block.dtype.kind == "f" and not np.all(np.isfinite(block)):
            row = start + int(np.argmax(~np.all(np.isfinite(block.reshape(block.shape[0], -1)), axis=1)))
            if first is None or row < first[0]:
                first = (row, name)
    if first is not None:
        row, name = first
        t = float(times[row])
        raise DivergenceError(
            f"diverged at t = {t:.6g} s: non-finite value of {name}", t=t, reason=f"non-finite {name}"
        )


class FiniteCheck:
    """:func:`check_finite` of a running record, each row checked once.

    A run checks its record every few hundred steps; scanning it from row 0 each time would
    cost O(N²) over a run, so each call checks only the rows written since the last one.

    Parameters
    ----------
    times : ndarray
        Communication points.
    arrays : mapping
        Name -> float record array ``(N, m)``.
    """

    def __init__(self, times: np.ndarray, arrays: Mapping[str, np.ndarray]) -> None:
        self.times, self.arrays, self.done = times, arrays, 0

    def __call__(self, upto: int) -> None:
        """Check rows ``[done, upto]`` (nothing when they were checked already).

        Parameters
        ----------
        upto : int
            Last row to check.
        """
        if upto >= self.done:
            check_finite(self.times, self.arrays, upto, self.done)
            self.done = upto + 1


def wall_check(started: float, timeout: float | None, t: float) -> None:
    """Raise :class:`SimulationError` when the wall-time limit is exceeded.

    Parameters
    ----------
    started : float
        ``time.perf_counter()`` at the start.
    timeout : float or None
        Limit [s].
    t : float
        Simulated time reached [s], for the message.
    """
    if timeout is not None and time.perf_counter() - started > timeout:
        raise SimulationError(
            f"the run exceeded its wall-time limit of {timeout:g} s at t = {t:.6g} s (--timeout)"
        )
