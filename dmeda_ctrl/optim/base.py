"""Shared interface of the continuous optimisers (pymoo-style Problem / Algorithm / Termination).

* :class:`~dmeda_ctrl.optim.problems.Problem` — what to minimise;
* :class:`Optimizer` — how (subclasses implement :meth:`Optimizer._run`);
* :class:`Termination` — when to stop.

Evaluations are counted centrally by :class:`Run`, which wraps the objective: an algorithm
asks :meth:`Run.evaluate` for a batch of points; once the evaluation budget is spent the
remaining rows of a batch are *not* evaluated and come back as ``+inf``.  So every
algorithm spends exactly the same number of objective evaluations.  One ``seed`` makes one
:class:`numpy.random.Generator`, passed down to the algorithm and to the (noisy) objective:
the same seed gives the same result.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from dmeda_ctrl.errors import ConfigError, PlanningError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.options import from_mapping, replace, require_int
from dmeda_ctrl.registry import Registry
from dmeda_ctrl.rng import make_rng as as_generator
from dmeda_ctrl.terminations import Stagnation, Termination, termination

from .problems import Problem, custom_problem

__all__ = [
    "Termination",
    "termination",
    "OptimizeResult",
    "Run",
    "Optimizer",
    "OPTIMIZERS",
    "ALIASES",
    "register",
    "optimizer",
    "minimize",
    "as_generator",
    "reflect_into_bounds",
    "population_size",
    "require_int",
]


def reflect_into_bounds(X: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Reflect the rows of *X* at the box faces (then clip what is still outside).

    Parameters
    ----------
    X : ndarray
        Points as rows.
    lower, upper : ndarray
        Box bounds.

    Returns
    -------
    ndarray
        The same shape as *X*, every row inside the box.
    """
    X = np.where(lower > X, 2.0 * lower - X, X)
    X = np.where(upper < X, 2.0 * upper - X, X)
    return np.clip(X, lower, upper)


# --------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """Outcome of one optimisation run.

    Attributes
    ----------
    x_best : ndarray (D,)
        Best point evaluated.
    f_best : float
        Its observed objective value (noise included for noisy problems).
    f_true : float
        Its noise-free value (equals ``f_best`` for deterministic problems).
    evaluations, iterations : int
        Objective evaluations spent and iterations (generations) run.
    history : ndarray (iterations, 3)
        Rows ``(iteration, evaluations so far, best-so-far observed value)``.
    algorithm, problem : str
        Names.
    time_s : float
        Wall time of the run.
    stop_reason : str
        Which termination criterion fired.

    See Also
    --------
    minimize : Builds it.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> result = dc.minimize(lambda x: float(abs(x[0] - 2.0)), [0.0], [5.0], max_evaluations=500, seed=3)
    >>> round(float(result.x_best[0]), 2), result.history.shape[1]
    (2.0, 3)
    """

    x_best: np.ndarray
    f_best: float
    f_true: float
    evaluations: int
    iterations: int
    history: np.ndarray = field(repr=False)
    algorithm: str
    problem: str
    time_s: float
    stop_reason: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (history as a list of dicts).

        Returns
        -------
        dict
            Every field; ``history`` rows as ``{"iteration", "evaluations", "best"}``.
        """
        return {
            "algorithm": self.algorithm,
            "problem": self.problem,
            "best": self.f_best,
            "best_true": self.f_true,
            "x_best": [float(v) for v in self.x_best],
            "evaluations": self.evaluations,
            "iterations": self.iterations,
            "history": [
                {"iteration": int(i), "evaluations": int(e), "best": float(b)} for i, e, b in self.history
            ],
            "time_s": self.time_s,
            "stop_reason": self.stop_reason,
        }


# --------------------------------------------------------------------------- run state
class Run:
    """State of one run: counted evaluations, best-so-far, history, termination checks.

    Algorithms use :attr:`rng`, :attr:`problem`, :meth:`evaluate`, :meth:`next_iteration`
    and :meth:`done`; nothing else touches the objective.
    """

    def __init__(self, problem: Problem, term: Termination, rng: np.random.Generator) -> None:
        self.problem = problem
        self.termination = term
        self.rng = rng
        self.evaluations = 0
        self.iterations = 0
        self.best_f = math.inf
        self.best_x = np.full(problem.dim, np.nan)
        self._history: list[tuple[int, int, float]] = []
        self._stagnation = Stagnation(term.stagnation_tol)
        self._stagnant = 0
        self.stop_reason = ""
        self._tol = 1e-9 * (problem.upper - problem.lower)
        self._start = time.perf_counter()

    @property
    def budget(self) -> float:
        """Evaluation budget (``inf`` if unlimited)."""
        m = self.termination.max_evaluations
        return math.inf if m is None else m

    @property
    def remaining(self) -> float:
        """Evaluations left."""
        return self.budget - self.evaluations

    def batch(self, n: int) -> int:
        """Size of the next batch: *n*, shortened to the evaluations left (at least 1).

        Parameters
        ----------
        n : int
            Wanted batch size.

        Returns
        -------
        int
            The number of points to evaluate next, never past the budget.
        """
        rem = self.remaining
        return int(max(1, min(n, rem))) if math.isfinite(rem) else int(n)

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """Evaluate the rows of *X* (counted); rows beyond the budget return ``+inf``.

        Parameters
        ----------
        X : ndarray
            Points as rows.

        Returns
        -------
        ndarray
            Objective values (NaN becomes ``+inf``).

        Raises
        ------
        PlanningError
            If a point lies outside the problem's bounds (an algorithm bug).
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.problem.dim:
            raise PlanningError(f"batch has {X.shape[1]} columns, problem has dim {self.problem.dim}")
        if np.any(self.problem.lower - self._tol > X) or np.any(self.problem.upper + self._tol < X):
            raise PlanningError("optimiser proposed a point outside the bounds")
        X = self.problem.clip(X)
        n = X.shape[0]
        m = int(min(n, max(0, self.remaining)))
        f = np.full(n, np.inf)
        if m > 0:
            fm = self.problem.evaluate(X[:m], self.rng)
            fm = np.where(np.isnan(fm), np.inf, fm)
            f[:m] = fm
            self.evaluations += m
            i = int(np.argmin(fm))
            if fm[i] < self.best_f:
                self.best_f = float(fm[i])
                self.best_x = X[i].copy()
        return f

    def next_iteration(self) -> None:
        """Close an iteration: record the best-so-far value and update stagnation."""
        self.iterations += 1
        self._history.append((self.iterations, self.evaluations, self.best_f))
        self._stagnant = self._stagnation.update(self.best_f)

    def done(self) -> bool:
        """True once a termination criterion holds (sets :attr:`stop_reason`).

        Returns
        -------
        bool
            Whether the algorithm must stop now.
        """
        reason = self.termination.reason(
            self.iterations, self.evaluations, self._stagnant, time.perf_counter() - self._start, self.best_f
        )
        if reason is None:
            return False
        self.stop_reason = reason
        return True

    def uniform(self, n: int) -> np.ndarray:
        """*n* points uniform in the box.

        Parameters
        ----------
        n : int
            Number of points.

        Returns
        -------
        ndarray
            Shape (n, D).
        """
        p = self.problem
        return p.lower + self.rng.random((n, p.dim)) * (p.upper - p.lower)

    def result(self, algorithm: str, time_s: float) -> OptimizeResult:
        """Freeze the run into an :class:`OptimizeResult`.

        Parameters
        ----------
        algorithm : str
            Name of the algorithm, recorded in the result.
        time_s : float
            Wall time of the run [s].

        Returns
        -------
        OptimizeResult
            The best point and value, the evaluations, iterations, history and the stop
            reason.
        """
        if not math.isfinite(self.best_f) and self.evaluations == 0:
            raise PlanningError(f"{algorithm} finished without evaluating a point")
        f_true = self.problem.true_value(self.best_x) if self.problem.noisy else self.best_f
        x = self.best_x.copy()
        x.setflags(write=False)
        hist = np.array(self._history, dtype=float).reshape(-1, 3)
        hist.setflags(write=False)
        return OptimizeResult(
            x_best=x,
            f_best=self.best_f,
            f_true=f_true,
            evaluations=self.evaluations,
            iterations=self.iterations,
            history=hist,
            algorithm=algorithm,
            problem=self.problem.name,
            time_s=time_s,
            stop_reason=self.stop_reason or "algorithm",
        )


# --------------------------------------------------------------------------- Optimizer
#: Option fields that size the population an optimiser holds in memory.
_POPULATION_FIELDS = ("ants", "archive", "particles", "population", "batch")


def population_size(options: Any) -> int:
    """Largest population-sizing option (ants, archive, particles, population, batch), nested ones included.

    Parameters
    ----------
    options : dataclass instance
        An optimiser's options.

    Returns
    -------
    int
        At least 1.
    """
    size = 1
    if not dataclasses.is_dataclass(options) or isinstance(options, type):
        return size
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        if dataclasses.is_dataclass(value):
            size = max(size, population_size(value))
        elif (
            f.name in _POPULATION_FIELDS
            and isinstance(value, (int, np.integer))
            and not isinstance(value, bool)
        ):
            size = max(size, int(value))
    return size


class Optimizer:
    """Base class: ``Optimizer(options).minimize(problem, termination, seed)``.

    Subclasses set :attr:`name`, :attr:`Options` (a frozen dataclass) and implement
    ``_run(run: Run) -> None``, which loops until ``run.done()``.
    """

    name: ClassVar[str] = "optimizer"
    Options: ClassVar[type] = type(None)

    def __init__(self, options: Any = None, **kwargs: Any) -> None:
        if options is not None and isinstance(options, self.Options):
            if kwargs:
                options = replace(options, **kwargs)
            self.options = options
        else:
            if options is not None and not isinstance(options, Mapping):
                raise ConfigError(f"{self.name} options must be a mapping or {self.Options.__name__}")
            self.options = from_mapping(self.Options, options, where=f"{self.name} options", **kwargs)

    def minimize(
        self, problem: Problem, termination: Termination | int, seed: int | np.random.Generator | None = None
    ) -> OptimizeResult:
        """Minimise *problem* until *termination* (an int means ``max_evaluations``).

        The population the options ask for (:func:`population_size` × dimension) is checked
        against the ``population`` limit before anything is allocated.

        Parameters
        ----------
        problem : Problem
            What to minimise.
        termination : Termination or int
            When to stop.
        seed : int, Generator or None
            One seed -> one Generator used for the algorithm and the noise.

        Returns
        -------
        OptimizeResult
            The best point and value, the evaluations and iterations spent and the stop
            reason.
        """
        if isinstance(termination, (int, np.integer)) and not isinstance(termination, bool):
            termination = Termination(max_evaluations=int(termination))
        if not isinstance(termination, Termination):
            raise ConfigError("termination must be a Termination or an evaluation budget")
        if not isinstance(problem, Problem):
            raise ConfigError("problem must be a Problem (see problems.problem / custom_problem)")
        size = population_size(self.options)
        check_limit(
            "population",
            size * problem.dim,
            f"{self.name} with {size} individuals in {problem.dim} dimensions",
        )
        run = Run(problem, termination, as_generator(seed))
        t0 = time.perf_counter()
        self._run(run)
        if run.evaluations == 0:
            raise PlanningError(f"{self.name} did not evaluate any point")
        run.done()
        return run.result(self.name, time.perf_counter() - t0)

    def _run(self, run: Run) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


#: name -> Optimizer subclass (filled by :func:`register` in the algorithm modules, which
#: :func:`optimizer` imports on first use).
OPTIMIZERS: Registry[type[Optimizer]] = Registry("optimizer")
#: alternative names accepted by :func:`optimizer`.
ALIASES: dict[str, str] = {
    "iaco": "acor",
    "aco-r": "acor",
    "demmaco": "de-mmaco",
    "psoga": "pso-ga",
    "cma": "cma-es",
    "cmaes": "cma-es",
    "de": "scipy-de",
    "pso-rrt": "pso",
}


def register(cls: type[Optimizer]) -> type[Optimizer]:
    """Class decorator adding *cls* to :data:`OPTIMIZERS` under ``cls.name`` (with its aliases).

    Parameters
    ----------
    cls : type
        An :class:`Optimizer` subclass.

    Returns
    -------
    type
        *cls*.
    """
    aliases = [a for a, target in ALIASES.items() if target == cls.name]
    OPTIMIZERS.register(
        cls.name,
        cls,
        aliases=aliases,
        replace=True,
        help=(cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else "",
    )
    return cls


def optimizer(name: str, options: Mapping[str, Any] | None = None, **kwargs: Any) -> Optimizer:
    """Build optimiser *name* with *options* (unknown names/options -> ConfigError).

    Parameters
    ----------
    name : str
        ``de-mmaco``, ``acor`` (alias ``iaco``), ``pso``, ``ga``, ``pso-ga``, ``scipy-de``,
        ``cma-es``, ``random-search``.
    options : mapping, optional
        Algorithm options.
    **kwargs
        Option values as keywords.

    Returns
    -------
    Optimizer
        Ready to :meth:`Optimizer.minimize` a problem.
    """
    return OPTIMIZERS[name](options, **kwargs)


def minimize(
    fn: Callable[..., Any],
    lower: Any,
    upper: Any,
    algorithm: str = "de-mmaco",
    max_evaluations: int = 10_000,
    seed: int | np.random.Generator | None = None,
    vectorized: bool = False,
    options: Mapping[str, Any] | None = None,
    **term: Any,
) -> OptimizeResult:
    """Minimise a plain Python objective over a box (convenience for gain tuning).

    Parameters
    ----------
    fn : callable
        ``fn(x) -> float`` on one vector, or ``fn(X) -> (N,)`` if *vectorized*.
    lower, upper : array_like
        Bounds.
    algorithm : str
        Any name accepted by :func:`optimizer`.
    max_evaluations : int
        Budget.
    seed : int or Generator
        Seed of the run.
    vectorized : bool
        Whether *fn* works on a population.
    options : mapping
        Algorithm options.
    **term
        Further :class:`Termination` fields (``target``, ``stagnation``, ...).

    Returns
    -------
    OptimizeResult
        The best point and its value, the evaluations and iterations spent and the criterion
        that stopped the run.

    See Also
    --------
    optimizer : The algorithm objects (ask/tell) behind this function.

    Examples
    --------
    >>> import numpy as np
    >>> import dmeda_ctrl as dc
    >>> result = dc.minimize(lambda x: float(np.sum((x - 1.0) ** 2)), [-5, -5], [5, 5],
    ...                      max_evaluations=2000, seed=1)
    >>> result.x_best.round(3).tolist(), result.evaluations, result.stop_reason
    ([1.0, 1.0], 2000, 'max_evaluations')
    """
    prob = custom_problem(fn, lower, upper, vectorized=vectorized)
    t = from_mapping(Termination, term, where="termination", max_evaluations=max_evaluations)
    return optimizer(algorithm, options).minimize(prob, t, seed)


@register
class RandomSearch(Optimizer):
    """Uniform random search (the null baseline the other optimisers are compared with)."""

    @dataclass(frozen=True)
    class Options:
        """``batch``: points per iteration."""

        batch: int = 50

        def __post_init__(self) -> None:
            require_int("batch", self.batch, 1)

    name = "random-search"

    def _run(self, run: Run) -> None:
        while not run.done():
            run.evaluate(run.uniform(run.batch(self.options.batch)))
            run.next_iteration()
