"""What a system run gives, and the checks during it.

:class:`SystemResult` holds the outputs recorded at every communication point (CSV columns
``time,<instance>.<output>``); :func:`check_finite` raises
:class:`~dmeda_ctrl.errors.DivergenceError` at the first non-finite value and
:func:`wall_check` ends a run beyond its wall-time limit.  Used by :mod:`.runner`, returned
by :meth:`dmeda_ctrl.fmu.system.System.run`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import DivergenceError, SimulationError
from dmeda_ctrl.io import atomic_path, atomic_write_text

from .values import flat_columns

__all__ = ["SystemResult", "check_finite", "wall_check", "csv_text", "write_columns"]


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
        """Write :meth:`columns` as CSV — or ``.npz`` when *path* ends so (atomically).

        Parameters
        ----------
        path : path
            Target file.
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


def csv_text(columns: Mapping[str, Any]) -> str:
    """Columns of equal length as CSV text: a header row, then one formatted line per row.

    Floats as ``%.12g``, integers as such, Booleans as 1/0, strings double-quoted (quotes
    doubled). Each row is formatted by one ``%`` of a prepared format (no per-cell calls).

    Parameters
    ----------
    columns : mapping
        Column name -> 1-D array (or sequence).

    Returns
    -------
    str
        Newline-terminated lines (only the header for empty columns).
    """
    fmts, lists = [], []
    for v in columns.values():
        a = np.asarray(v)
        if a.dtype.kind == "f":
            fmts.append("%.12g")
            lists.append(a.astype(float, copy=False).tolist())
        elif a.dtype.kind in "iub":
            fmts.append("%d")
            lists.append(a.astype(np.int64 if a.dtype.kind != "u" else np.uint64, copy=False).tolist())
        else:
            fmts.append("%s")
            lists.append([_cell(x) for x in a.tolist()])
    fmt = ",".join(fmts)
    body = "\n".join([fmt % row for row in zip(*lists)])
    return ",".join(columns) + "\n" + (body + "\n" if body else "")


def write_columns(path: str | os.PathLike[str], columns: Mapping[str, Any]) -> None:
    """Write columns atomically: ``.npz`` (NumPy, one array per column) or else CSV.

    Parameters
    ----------
    path : path
        Target file; the suffix chooses the format.
    columns : mapping
        Column name -> 1-D array.
    """
    if str(path).lower().endswith(".npz"):
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            arrays: dict[str, Any] = {k: np.asarray(v) for k, v in columns.items()}
            np.savez(fh, **arrays)
        return
    atomic_write_text(path, csv_text(columns))


def _cell(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.12g}"
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (str, bytes)):
        text = v.decode("utf-8", "replace") if isinstance(v, bytes) else v
        return '"' + text.replace('"', '""') + '"'
    return str(v)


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


def check_finite(times: np.ndarray, arrays: Mapping[str, np.ndarray], upto: int) -> None:
    """Raise :class:`DivergenceError` at the first non-finite value in rows ``[0, upto]``.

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
    """
    for name, arr in arrays.items():
        block = arr[: upto + 1]
        if block.dtype.kind == "f" and not np.all(np.isfinite(block)):
            row = int(np.argmax(~np.all(np.isfinite(block.reshape(block.shape[0], -1)), axis=1)))
            t = float(times[row])
            raise DivergenceError(
                f"diverged at t = {t:.6g} s: non-finite value of {name}", t=t, reason=f"non-finite {name}"
            )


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
