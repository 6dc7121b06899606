"""MAX–MIN Ant System (Stützle & Hoos 2000) on grid maps — the paper's Eq. 1–5, corrected (:ref:`model-planners`).

Per iteration: ``n_ants`` walks (:mod:`~dmeda_ctrl.planners.antwalk`), then

* evaporation τ ← (1 − ρ) τ (the paper's "(1 + δ)" is a typo),
* one deposit Q/L by the iteration-best (default) or the global-best ant,
* clamping to [τ_min, τ_max] with τ_max = Q/(ρ L_best), τ_min = τ_max / a.

With ``local_search="window"`` (the default) the ``ls_ants`` best ants of each iteration
are improved by the bounded-window local search of :mod:`~dmeda_ctrl.planners.localsearch`
before the deposit (MMAS with local search, Stützle & Hoos).  The run stops by its
:class:`~dmeda_ctrl.terminations.Termination`; ``max_evaluations`` counts ant walks and is
met exactly (the last iteration sends only the walks that remain).

The pheromone starts at τ_max computed from the octile lower bound of the length (an
over-estimate of the final τ_max, as MMAS prescribes) and is re-initialised to τ_max after
``reinit_after`` iterations without improvement.  A given pheromone array warm-starts
the colony (dynamic replanning).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import (
    require_in_range,
    require_int,
    require_nonnegative,
    require_positive,
)

from .antwalk import Colony
from .base import (
    Planner,
    PlanningProblem,
    RawPlan,
    Termination,
    stagnation_counter,
)
from .grid import octile_distance
from .localsearch import HeuristicOptions, LocalSearchOptions

__all__ = ["MMASOptions", "MMASPlanner", "mmas_iteration", "mmas_episode", "new_colony", "check_window"]


@dataclass(frozen=True)
class MMASOptions(HeuristicOptions):
    """Options of :class:`MMASPlanner`.

    The heuristic and local-search options (``heuristic``, ``epsilon``, ``local_search``,
    ``ls_window``, ``ls_radius``, ``ls_passes``, ``ls_ants``) are those of
    :class:`~dmeda_ctrl.planners.localsearch.HeuristicOptions`, with its defaults.

    Attributes
    ----------
    n_ants : int, default 10
        Ants per iteration.
    alpha : float, default 1.0
        Exponent of the pheromone.
    beta : float, default 3.0
        Exponent of the heuristic.
    rho : float, default 0.2
        Evaporation rate in (0, 1).
    q0 : float, default 0.5
        Probability of the greedy (arg-max) choice, in [0, 1).
    q : float, default 1.0
        Deposit constant Q.
    tau_ratio : float, default 50.0
        a in τ_min = τ_max / a (> 1).
    deposit : str, default "iteration"
        ``"iteration"`` (iteration-best ant deposits) or ``"global"`` (global best).
    reinit_after : int, default 10
        Iterations without improvement before τ is reset to τ_max.

    Raises
    ------
    ConfigError
        A value out of the ranges above or of those of ``HeuristicOptions``.
    """

    n_ants: int = 10
    alpha: float = 1.0
    beta: float = 3.0
    rho: float = 0.2
    q0: float = 0.5
    q: float = 1.0
    tau_ratio: float = 50.0
    deposit: str = "iteration"
    reinit_after: int = 10

    def __post_init__(self) -> None:
        require_int("n_ants", self.n_ants, 1)
        require_int("reinit_after", self.reinit_after, 1)
        require_positive("alpha", self.alpha)
        require_nonnegative("beta", self.beta)
        require_in_range("rho", self.rho, 0.0, 1.0, low_open=True, high_open=True)
        require_in_range("q0", self.q0, 0.0, 1.0, high_open=True)
        require_positive("q", self.q)
        require_in_range("tau_ratio", self.tau_ratio, 1.0, math.inf, low_open=True)
        if self.deposit not in ("iteration", "global"):
            raise ConfigError(f"deposit must be 'iteration' or 'global', got {self.deposit!r}")
        super().__post_init__()


def check_window(options: Any) -> None:
    """Validate (and normalise) the local-search fields (``local_search``, ``ls_*``) of *options*.

    Deprecated (it warns with a :class:`DeprecationWarning`) and removed in the next release:
    the options of every planner with a local search inherit
    :class:`~dmeda_ctrl.planners.localsearch.LocalSearchOptions`, which validates them.

    Parameters
    ----------
    options : frozen dataclass
        Options with those five fields.
    """
    warnings.warn(
        "dmeda_ctrl.planners.mmas.check_window is deprecated: inherit "
        "dmeda_ctrl.planners.localsearch.LocalSearchOptions, which validates the local-search fields",
        DeprecationWarning,
        stacklevel=2,
    )
    LocalSearchOptions.__post_init__(options)


def new_colony(
    problem: PlanningProblem,
    options: Any,
    max_ants: int,
    rho: float,
    pheromone: np.ndarray | None,
) -> Colony:
    """A colony whose pheromone starts at τ_max of the octile lower bound (or *pheromone*).

    Parameters
    ----------
    problem : PlanningProblem
        The query.
    options : MMASOptions or DEMMACOOptions
        Heuristic, ε, Q and local-search settings are read from it.
    max_ants : int
        Largest batch of walks.
    rho : float
        ρ used for the initial τ_max = Q/(ρ L_lb).
    pheromone : numpy.ndarray, optional
        Warm start.

    Returns
    -------
    Colony
        Sized for *max_ants* walks, with the local search of *options*; its
        ``unreachable`` is set when the oracle heuristic finds no path.
    """
    o: Any = options
    bound = max(octile_distance(problem.start, problem.goal), 1.0)
    return Colony(
        problem.grid,
        problem.start_index,
        problem.goal_index,
        o.heuristic,
        o.epsilon,
        max_ants,
        o.q / (rho * bound),
        pheromone,
        o.local_search,
        o.ls_window,
        o.ls_radius,
        o.ls_passes,
    )


def mmas_iteration(
    colony: Colony,
    n_ants: int,
    params: tuple[float, float, float, float],
    o: Any,
    rng: np.random.Generator,
) -> float:
    """One MMAS iteration: walks, local search of the best ``o.ls_ants``, deposit, clamping.

    Parameters
    ----------
    colony : Colony
        The colony (pheromone updated in place).
    n_ants : int
        Walks of this iteration.
    params : tuple
        ``(alpha, beta, rho, q0)``.
    o : MMASOptions or DEMMACOOptions
        Q, a, deposit rule and ``ls_ants``.
    rng : numpy.random.Generator
        Randomness.

    Returns
    -------
    float
        Best length of the iteration (``nan`` if an ant failed: the goal is unreachable).
    """
    alpha, beta, rho, q0 = params
    a = colony.walk(n_ants, alpha, beta, q0, rng)
    lengths = colony.lengths[:n_ants]
    if a < 0 or not np.isfinite(lengths).all():
        return math.nan
    if colony.local_search != "none":
        order = np.argsort(lengths, kind="stable")[: o.ls_ants]
        for k in order:
            colony.improve(int(k))
        a = int(np.argmin(colony.lengths[:n_ants]))
    path, dirs, length = colony.ant(a)
    if o.deposit == "global" and colony.best_path is not None and colony.best_dirs is not None:
        path, dirs, length = colony.best_path, colony.best_dirs, colony.best_length
    colony.mmas_update(path, dirs, length, rho, o.q, o.tau_ratio)
    colony.record()
    return float(colony.lengths[a])


def mmas_episode(
    colony: Colony,
    n_iterations: int,
    n_ants: int,
    params: tuple[float, float, float, float],
    o: Any,
    rng: np.random.Generator,
    budget: int | None = None,
) -> float:
    """Run up to *n_iterations* MMAS iterations; returns the best length found in them.

    Parameters
    ----------
    colony : Colony
        The colony.
    n_iterations, n_ants : int
        Iterations and walks per iteration.
    params : tuple
        ``(alpha, beta, rho, q0)``.
    o : options
        See :func:`mmas_iteration`.
    rng : numpy.random.Generator
        Randomness.
    budget : int, optional
        Total walks the colony may reach (``colony.walks`` never exceeds it).

    Returns
    -------
    float
        Best length (``inf`` if no walk was left, ``nan`` if the goal is unreachable).
    """
    best = math.inf
    for _ in range(n_iterations):
        n = n_ants if budget is None else min(n_ants, budget - colony.walks)
        if n <= 0:
            break
        got = mmas_iteration(colony, n, params, o, rng)
        if math.isnan(got):
            return math.nan
        best = min(best, got)
    return best


class MMASPlanner(Planner):
    """Plain MMAS on the grid (baseline of the paper and the inner loop of DE-MMACO).

    Default termination: ``Termination(max_evaluations=400, stagnation=12)`` (400 ant walks,
    or 12 iterations without a shorter path).

    See Also
    --------
    MMASOptions : its options.
    dmeda_ctrl.planners.demmaco.DEMMACOPlanner : MMAS with parameters tuned by DE.
    dmeda_ctrl.planners.base.planner : builds any planner by name (``"mmas"``).

    Examples
    --------
    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map, planner
    >>> grid = grid_map([[0, 0, 0, 0, 0, 0],
    ...                  [0, 1, 1, 1, 1, 0],
    ...                  [0, 0, 0, 0, 1, 0],
    ...                  [1, 1, 1, 0, 1, 0],
    ...                  [0, 0, 0, 0, 0, 0]])
    >>> problem = PlanningProblem(grid, (0, 2), (0, 4))
    >>> from dmeda_ctrl.planners.mmas import MMASPlanner
    >>> result = MMASPlanner(n_ants=6).solve(problem, seed=0)
    >>> result.found, result.length, planner("astar").solve(problem).length
    (True, 8.0, 8.0)
    >>> result.info["walks"] < 400          # stopped by stagnation before the walk budget
    True
    """

    name = "mmas"
    Options = MMASOptions
    default_termination = Termination(max_evaluations=400, stagnation=12)

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:
        o = self.options
        term = self.termination
        t0 = time.perf_counter()
        colony = new_colony(problem, o, o.n_ants, o.rho, pheromone)
        if colony.unreachable:
            return RawPlan(np.zeros(0, dtype=np.int64), pheromone=colony.tau)
        history: list[float] = []
        walks: list[int] = []
        since, since_reinit, it = 0, 0, 0
        stagnation = stagnation_counter(term)
        params = (o.alpha, o.beta, o.rho, o.q0)
        while True:
            it += 1
            before = colony.best_length
            got = mmas_episode(colony, 1, o.n_ants, params, o, rng, term.max_evaluations)
            if math.isnan(got):
                return RawPlan(
                    np.zeros(0, dtype=np.int64), iterations=it, history=history, pheromone=colony.tau
                )
            history.append(colony.best_length)
            walks.append(colony.walks)
            improved = colony.best_length < before - 1e-12
            since = stagnation.update(colony.best_length)
            since_reinit = 0 if improved else since_reinit + 1
            if since_reinit >= o.reinit_after:
                colony.tau.fill(o.q / (o.rho * colony.best_length))
                since_reinit = 0
            if term.done(it, since, time.perf_counter() - t0, colony.walks, colony.best_length):
                break
        info = colony_info(colony, walks)
        return RawPlan(
            colony.best_or_empty(), iterations=it, history=history, pheromone=colony.tau, info=info
        )


def colony_info(colony: Colony, history_walks: list[int]) -> dict[str, Any]:
    """Walk count and read-cell counts of a finished colony (for :attr:`PlanResult.info`).

    Parameters
    ----------
    colony : Colony
        The colony.
    history_walks : list of int
        Walks spent at each entry of the run's history.

    Returns
    -------
    dict
        ``walks``, ``history_walks``, ``trace_walks``/``trace_best`` (best length after every
        batch of walks), ``local_search_calls`` and ``cells_read`` per part.
    """
    reads = colony.read_cells()
    return {
        "walks": int(colony.walks),
        "history_walks": [int(w) for w in history_walks],
        "trace_walks": [w for w, _ in colony.trace],
        "trace_best": [b for _, b in colony.trace],
        "local_search_calls": int(colony.ls.calls) if colony.ls is not None else 0,
        "cells_read": {k: int(v.sum()) for k, v in reads.items()},
    }
