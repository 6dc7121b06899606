"""Result containers and statistics of ``dmeda bench`` (tables, figures, notes; mean ± std, Wilcoxon)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Table", "ExperimentResult", "BenchContext", "mean_std", "wilcoxon_p", "fmt", "fmt_pm"]


@dataclass
class Table:
    """One table: rows of dicts with the same keys.

    ``timing=True`` marks tables of wall-clock / memory measurements: they are written to
    ``*_timing.csv`` files, the only outputs that may differ between two runs with the
    same seed.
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
    """What one experiment returns: tables, figure files (relative names), raw run rows, notes."""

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
    """Settings shared by the experiments of one ``dmeda bench`` call."""

    out: Path
    quick: bool = False
    runs: int | None = None
    seed: int = 0
    executor: Any = None
    workers: int = 1

    def repeats(self, full: int = 20, quick: int = 2) -> int:
        """Number of repeats: ``--runs`` if given, else *full* (or *quick* with --quick)."""
        if self.runs is not None:
            return int(self.runs)
        return quick if self.quick else full


def _finite(values: Sequence[Any]) -> np.ndarray:
    v = np.array([np.nan if x is None else float(x) for x in values], dtype=float)
    return v[np.isfinite(v)]


def mean_std(values: Sequence[Any]) -> tuple[float, float, int]:
    """(mean, sample std, count) over the finite values (NaN, NaN, 0 if none)."""
    v = _finite(values)
    if v.size == 0:
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size)


def wilcoxon_p(x: Sequence[Any], y: Sequence[Any]) -> float | None:
    """Two-sided Wilcoxon signed-rank p-value of paired samples *x* vs *y*.

    Pairs with a non-finite member are dropped.  Returns 1.0 when every difference is 0,
    None with fewer than 2 usable pairs.
    """
    from scipy.stats import wilcoxon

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
    """Compact number formatting for the reports."""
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


def fmt_pm(mean: float, std: float, digits: int = 3) -> str:
    """``mean ± std`` (n/a when not finite)."""
    if mean is None or not math.isfinite(mean):
        return "n/a"
    return f"{fmt(mean, digits)} ± {fmt(std, 2)}"
