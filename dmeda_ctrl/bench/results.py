"""Result containers and statistics of ``dmeda bench`` (tables, figures, notes; mean ± std, Wilcoxon)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import wilcoxon

__all__ = [
    "Table",
    "ExperimentResult",
    "BenchContext",
    "mean_std",
    "wilcoxon_p",
    "fmt",
    "fmt_pm",
    "targets_note",
]


@dataclass
class Table:
    """One table: rows of dicts with the same keys.

    Attributes
    ----------
    name : str
        File stem of the table's CSV (``tables/<name>.csv``).
    title : str
        Heading in the reports.
    rows : list of dict
        The rows (column name -> value).
    timing : bool
        Marks tables of wall-clock / memory measurements: they are written to
        ``*_timing.csv`` files, the only outputs that may differ between two runs with the
        same seed.
    note : str
        A paragraph shown above the table.
    """

    name: str
    title: str
    rows: list[dict[str, Any]]
    timing: bool = False
    note: str = ""

    @property
    def columns(self) -> list[str]:
        """Column names (union over the rows, in first-seen order)."""
        cols: list[str] = []
        for r in self.rows:
            for k in r:
                if k not in cols:
                    cols.append(k)
        return cols


@dataclass
class ExperimentResult:
    """What one experiment returns.

    Attributes
    ----------
    name : str
        Experiment name (``"table1"``, ``"fig9"``...).
    title : str
        Heading in the reports.
    tables : list of Table
        Its tables.
    figures : list of str
        Figure files, relative to the output folder.
    raw : list of dict
        One row per simulation / optimiser / planner run (``raw/<name>_runs.csv``).
    notes : list of str
        Verdicts in plain words (which claims are or are not reproduced).
    data : dict
        Further machine-readable numbers (``results.json``).
    seconds : float
        Wall time of the experiment.
    """

    name: str
    title: str
    tables: list[Table] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    raw: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0


@dataclass
class BenchContext:
    """Settings shared by the experiments of one ``dmeda bench`` call.

    Attributes
    ----------
    out : Path
        Output folder.
    quick : bool
        Small budgets (a quick check that every experiment runs; numbers not comparable
        with the paper's).
    runs : int or None
        ``--runs``: repeats of every stochastic experiment (None: each experiment's default).
    seed : int
        Master seed; each experiment derives its task seeds from it.
    executor : Executor or None
        Where the tasks run (serial, process pool, dask).
    workers : int
        Number of workers of the executor.
    """

    out: Path
    quick: bool = False
    runs: int | None = None
    seed: int = 0
    executor: Any = None
    workers: int = 1

    def repeats(self, full: int = 20, quick: int = 2) -> int:
        """Number of repeats of an experiment.

        Parameters
        ----------
        full : int
            Repeats of a full run (the paper's 20).
        quick : int
            Repeats with ``--quick``.

        Returns
        -------
        int
            ``--runs`` if given, else *full* (or *quick* with ``--quick``).
        """
        if self.runs is not None:
            return int(self.runs)
        return quick if self.quick else full


def _finite(values: Sequence[Any]) -> np.ndarray:
    v = np.array([np.nan if x is None else float(x) for x in values], dtype=float)
    return v[np.isfinite(v)]


def mean_std(values: Sequence[Any]) -> tuple[float, float, int]:
    """Mean and sample standard deviation over the finite values.

    Parameters
    ----------
    values : sequence
        Numbers; ``None`` and non-finite entries are ignored.

    Returns
    -------
    mean, std : float
        ``NaN`` when there is no finite value; ``std`` is 0 for a single value.
    count : int
        Number of finite values used.
    """
    v = _finite(values)
    if v.size == 0:
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size)


def wilcoxon_p(x: Sequence[Any], y: Sequence[Any]) -> float | None:
    """Two-sided Wilcoxon signed-rank p-value of paired samples *x* vs *y*.

    Parameters
    ----------
    x, y : sequence
        Paired samples; pairs with a ``None`` or non-finite member are dropped.

    Returns
    -------
    float or None
        The p-value; 1.0 when every difference is 0, ``None`` with fewer than 2 usable pairs.
    """
    a = np.array([np.nan if v is None else float(v) for v in x], dtype=float)
    b = np.array([np.nan if v is None else float(v) for v in y], dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size < 2:
        return None
    d = a - b
    if np.all(d == 0):
        return 1.0
    return float(wilcoxon(a, b, zero_method="wilcox").pvalue)


def fmt(value: Any, digits: int = 3) -> str:
    """Compact number formatting for the reports.

    Parameters
    ----------
    value : object
        A number, bool, ``None`` or anything printable.
    digits : int
        Significant digits.

    Returns
    -------
    str
        ``"n/a"`` for ``None`` and non-finite numbers, ``"yes"``/``"no"`` for bools,
        scientific notation below 1e-3 and from 1e5 on.
    """
    if value is None:
        return "n/a"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            return "n/a"
        if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
            return f"{value:.{digits}e}"
        return f"{value:.{digits}g}"
    return str(value)


def fmt_pm(mean: float | None, std: float, digits: int = 3) -> str:
    """``mean ± std`` for the reports.

    Parameters
    ----------
    mean : float or None
        The mean.
    std : float
        The standard deviation (2 significant digits).
    digits : int
        Significant digits of the mean.

    Returns
    -------
    str
        ``"n/a"`` when the mean is ``None`` or not finite.
    """
    if mean is None or not math.isfinite(mean):
        return "n/a"
    return f"{fmt(mean, digits)} ± {fmt(std, 2)}"


def targets_note(what: str, missed: list[str]) -> str:
    """The note of a benchmark that checks targets: all met, or the cases that missed them.

    Parameters
    ----------
    what : str
        The targets (``"sampled-data targets"``).
    missed : list of str
        The cases that did not meet them.

    Returns
    -------
    str
        ``"<what>: all met."`` or ``"<what>: NOT met for a, b."``.
    """
    return f"{what}: " + ("all met." if not missed else f"NOT met for {', '.join(missed)}.")
