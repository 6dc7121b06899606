"""What a robustness study returns: every run's outcome and its summary, and the worst case.

:class:`RobustnessResult` holds the study's runs (a :class:`~dmeda_ctrl.models.batch.BatchResult`:
parameters, metrics, divergence) with the distributions and design they were drawn with;
:meth:`RobustnessResult.summary` condenses them (statistics over the runs that did not
diverge, the diverged runs with their parameters and reasons, the truncations).
:class:`WorstCase` is the outcome of :func:`~.robustness.worst_case_search`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.models.batch import BatchResult

from .distributions import Distribution

__all__ = ["RobustnessResult", "WorstCase"]


@dataclass(frozen=True)
class WorstCase:
    """The worst parameter set a search found.

    Attributes
    ----------
    metric : str
        The maximised metric.
    value : float
        Its value there (``inf`` when the run diverged).
    parameters : dict
        Name -> value of the varied parameters.
    diverged : bool
        The worst run diverged.
    reason : str or None
        Its divergence message.
    evaluations : int
        Simulations used.
    algorithm : str
        The optimiser.
    """

    metric: str
    value: float
    parameters: dict[str, float]
    diverged: bool
    reason: str | None
    evaluations: int
    algorithm: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dict.

        Returns
        -------
        dict
            The metric, its worst value and the parameters where it occurs, whether that run
            diverged, the simulations used and the optimiser (JSON-ready).
        """
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class RobustnessResult:
    """Outcome of a Monte Carlo study.

    Attributes
    ----------
    batch : BatchResult
        Parameters, metrics and divergence of every run.
    distributions : dict
        Name -> Distribution of the varied parameters.
    sampling : str
        The design.
    seed : int or None
        The study's seed.
    worst_case : WorstCase or None
        Result of :func:`worst_case_search`, if run.
    meta : dict
        Duration, dt, executor, wall time, runs per second, ...
    bounds : dict
        Name -> physical bounds ``(minimum, maximum)`` of the varied parameters (None:
        unbounded on that side).
    """

    batch: BatchResult
    distributions: dict[str, Distribution]
    sampling: str
    seed: int | None
    worst_case: WorstCase | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, tuple[float | None, float | None]] = field(default_factory=dict)

    def summary(self, metrics: Sequence[str] | None = None) -> dict[str, Any]:
        """Statistics over the runs that did not diverge, and the diverged runs.

        Parameters
        ----------
        metrics : sequence of str, optional
            Metrics to summarise (default: every metric of the runs).

        Returns
        -------
        dict
            ``runs``, ``diverged``, ``diverged_share``, ``metrics`` (name -> mean, p50,
            p95, max, finite count), ``diverged_runs`` (index, parameters, reason),
            ``distributions``, ``parameter_bounds`` (name -> ``[minimum, maximum]``, None:
            unbounded) and ``truncated`` (name -> ``low``, ``high`` and the kept share of
            the normal's probability, for each ``truncnormal``).
        """
        b = self.batch
        ok = ~b.diverged
        stats = {}
        for name in tuple(b.metrics) if metrics is None else metrics:
            v = b.metric(name)[ok]
            v = v[np.isfinite(v)]
            stats[name] = (
                {
                    "mean": float(v.mean()),
                    "p50": float(np.percentile(v, 50)),
                    "p95": float(np.percentile(v, 95)),
                    "max": float(v.max()),
                    "n": int(v.size),
                }
                if v.size
                else {"mean": None, "p50": None, "p95": None, "max": None, "n": 0}
            )
        varied = list(self.distributions)
        idx = [b.parameter_names.index(n) for n in varied]
        failed = [
            {
                "run": int(i),
                "parameters": {n: float(b.parameters[i, j]) for n, j in zip(varied, idx)},
                "reason": b.reasons[i],
            }
            for i in np.flatnonzero(b.diverged)
        ]
        n = len(b)
        return {
            "runs": n,
            "diverged": int(b.diverged.sum()),
            "diverged_share": float(b.diverged.sum() / n) if n else 0.0,
            "metrics": stats,
            "diverged_runs": failed,
            "distributions": {k: str(v) for k, v in self.distributions.items()},
            "parameter_bounds": {k: list(v) for k, v in self.bounds.items()},
            "truncated": {
                k: {"low": v.low, "high": v.high, "kept_probability": v.kept_probability()}
                for k, v in self.distributions.items()
                if v.kind == "truncnormal"
            },
            "sampling": self.sampling,
            "seed": self.seed,
            "worst_case": None if self.worst_case is None else self.worst_case.to_dict(),
            "meta": dict(self.meta),
        }
