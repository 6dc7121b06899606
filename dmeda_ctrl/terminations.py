"""When an iterative algorithm stops: one :class:`Termination` for planners and optimisers.

The criteria are checked after every iteration, whichever holds first stops the run:
an evaluation budget (objective evaluations of an optimiser, ant walks / path constructions
of a planner — the currency of fair comparisons), an iteration limit, a target value,
stagnation (iterations without an improvement larger than ``stagnation_tol``) and a
wall-clock limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .errors import ConfigError
from .options import from_mapping, require_finite, require_int, require_nonnegative

__all__ = ["Termination", "termination", "Stagnation"]


@dataclass(frozen=True)
class Termination:
    """Stopping rule of an iterative run (whichever criterion holds first).

    Parameters
    ----------
    max_evaluations : int or None
        Budget of evaluations (optimisers: objective evaluations; ant planners: ant walks;
        PSO-RRT: path constructions).
    max_iterations : int or None
        Iterations (colony iterations, DE generations, optimiser iterations).
    target : float or None
        Stop once the best value is <= target.
    stagnation : int or None
        Stop after this many consecutive iterations without an improvement of the best
        value by more than ``stagnation_tol``.
    stagnation_tol : float
        Improvement threshold for *stagnation* (absolute, >= 0).
    time_limit : float or None
        Wall-clock limit in seconds (checked between iterations).
    """

    max_evaluations: int | None = None
    max_iterations: int | None = None
    target: float | None = None
    stagnation: int | None = None
    stagnation_tol: float = 0.0
    time_limit: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_evaluations", "max_iterations", "stagnation"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, require_int(f"termination {name}", value, 1))
        if self.max_evaluations is None and self.max_iterations is None and self.time_limit is None:
            raise ConfigError("termination needs max_evaluations, max_iterations or time_limit")
        if self.target is not None:
            object.__setattr__(self, "target", require_finite("termination target", self.target))
        object.__setattr__(
            self, "stagnation_tol", require_nonnegative("termination stagnation_tol", self.stagnation_tol)
        )
        if self.time_limit is not None:
            object.__setattr__(
                self, "time_limit", require_nonnegative("termination time_limit", self.time_limit)
            )

    def reason(
        self,
        iterations: int,
        evaluations: int = 0,
        stagnant: int = 0,
        elapsed: float = 0.0,
        best: float = math.inf,
    ) -> str | None:
        """Which criterion stops the run now, or ``None`` to go on.

        Parameters
        ----------
        iterations : int
            Iterations completed.
        evaluations : int
            Evaluations spent.
        stagnant : int
            Consecutive iterations without improvement.
        elapsed : float
            Seconds since the start.
        best : float
            Best value so far.

        Returns
        -------
        str or None
            ``"max_evaluations"``, ``"max_iterations"``, ``"target"``, ``"stagnation"``,
            ``"time_limit"`` or ``None``.
        """
        if self.max_evaluations is not None and evaluations >= self.max_evaluations:
            return "max_evaluations"
        if self.max_iterations is not None and iterations >= self.max_iterations:
            return "max_iterations"
        if self.target is not None and best <= self.target:
            return "target"
        if self.stagnation is not None and stagnant >= self.stagnation:
            return "stagnation"
        if self.time_limit is not None and elapsed >= self.time_limit:
            return "time_limit"
        return None

    def done(
        self,
        iterations: int,
        stagnant: int = 0,
        elapsed: float = 0.0,
        evaluations: int = 0,
        best: float = math.inf,
    ) -> bool:
        """Whether the run stops after *iterations* iterations (see :meth:`reason`).

        Parameters
        ----------
        iterations : int
            Iterations completed.
        stagnant : int
            Consecutive iterations without improvement.
        elapsed : float
            Seconds since the start.
        evaluations : int
            Evaluations spent.
        best : float
            Best value so far.

        Returns
        -------
        bool
            True once any criterion is met.
        """
        return self.reason(iterations, evaluations, stagnant, elapsed, best) is not None


def termination(max_evaluations: int | None = None, **kwargs: Any) -> Termination:
    """Build a :class:`Termination` from keywords (unknown names raise with "did you mean").

    Parameters
    ----------
    max_evaluations : int, optional
        Evaluation budget.
    **kwargs
        Further :class:`Termination` fields.

    Returns
    -------
    Termination
        The stopping rule, validated.
    """
    return from_mapping(Termination, kwargs, where="termination", max_evaluations=max_evaluations)


class Stagnation:
    """The count :attr:`Termination.stagnation` is checked against: iterations since the best
    value last improved by more than *tol* on the best value of that improvement (so a run of
    small gains, each within *tol*, does not reset it).

    Parameters
    ----------
    tol : float
        Improvement threshold (``Termination.stagnation_tol``; planners pass at least 1e-12,
        below which a path length changes only by rounding).
    best : float
        Best value before the first iteration (``inf``: none yet).
    """

    __slots__ = ("tol", "anchor", "count")

    def __init__(self, tol: float = 0.0, best: float = math.inf) -> None:
        self.tol = float(tol)
        self.anchor = float(best)
        self.count = 0

    def update(self, best: float) -> int:
        """Close an iteration whose best-so-far value is *best*.

        Parameters
        ----------
        best : float
            Best value after the iteration.

        Returns
        -------
        int
            Iterations since the last improvement larger than ``tol`` (0: this one).
        """
        if self.anchor - best > self.tol:
            self.anchor, self.count = float(best), 0
        else:
            self.count += 1
        return self.count
