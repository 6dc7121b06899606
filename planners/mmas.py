"""MAX–MIN Ant System (Stützle & Hoos 2000) on grid maps — the paper's Eq. 1–5 as corrected in DESIGN.md §6.

Per iteration: ``n_ants`` walks (:mod:`~dmeda_ctrl.planners.antwalk`), then

* evaporation τ ← (1 − ρ) τ (the paper's "(1 + δ)" is a typo),
* one deposit Q/L by the iteration-best (default) or the global-best ant,
* clamping to [τ_min, τ_max] with τ_max = Q/(ρ L_best), τ_min = τ_max / a.

The pheromone starts at τ_max computed from the octile lower bound of the length (an
over-estimate of the final τ_max, as MMAS prescribes) and is re-initialised to τ_max after
``reinit_after`` iterations without improvement.  A given pheromone array warm-starts
the colony (dynamic replanning).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import (
    require_bool,
    require_in_range,
    require_int,
    require_nonnegative,
    require_positive,
)

from .antwalk import Colony
from .base import Planner, PlanningProblem, RawPlan, Termination, check_heuristic
from .grid import octile_distance

__all__ = ["MMASOptions", "MMASPlanner", "mmas_episode", "new_colony"]


@dataclass(frozen=True)
class MMASOptions:
    """Options of :class:`MMASPlanner`.

    Attributes
    ----------
    n_ants : int
        Ants per iteration.
    alpha, beta : float
        Exponents of pheromone and heuristic.
    rho : float
        Evaporation rate in (0, 1).
    q0 : float
        Probability of the greedy (arg-max) choice, in [0, 1).
    q : float
        Deposit constant Q.
    tau_ratio : float
        a in τ_min = τ_max / a (> 1).
    deposit : str
        ``"iteration"`` (iteration-best ant deposits) or ``"global"`` (global best).
    reinit_after : int
        Iterations without improvement before τ is reset to τ_max.
    heuristic : str
        ``local`` (paper), ``goal`` or ``field`` (default; DESIGN.md §10).
    epsilon : float
        ε of the ``field`` heuristic.
    local_search : bool
        Improve the iteration-best ant by line-of-sight shortcutting (rasterised back to a
        legal cell path) before it deposits (off by default: the pure colony).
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
    heuristic: str = "field"
    epsilon: float = 0.1
    local_search: bool = False

    def __post_init__(self) -> None:
        require_int("n_ants", self.n_ants, 1)
        require_int("reinit_after", self.reinit_after, 1)
        require_bool("local_search", self.local_search)
        require_positive("alpha", self.alpha)
        require_nonnegative("beta", self.beta)
        require_in_range("rho", self.rho, 0.0, 1.0, low_open=True, high_open=True)
        require_in_range("q0", self.q0, 0.0, 1.0, high_open=True)
        require_positive("q", self.q)
        require_in_range("tau_ratio", self.tau_ratio, 1.0, math.inf, low_open=True)
        require_positive("epsilon", self.epsilon)
        if self.deposit not in ("iteration", "global"):
            raise ConfigError(f"deposit must be 'iteration' or 'global', got {self.deposit!r}")
        check_heuristic(self.heuristic)


def new_colony(
    problem: PlanningProblem,
    heuristic: str,
    epsilon: float,
    max_ants: int,
    q: float,
    rho: float,
    pheromone: np.ndarray | None,
) -> Colony:
    """A colony whose pheromone starts at τ_max of the octile lower bound (or *pheromone*)."""
    bound = max(octile_distance(problem.start, problem.goal), 1.0)
    return Colony(
        problem.grid,
        problem.start_index,
        problem.goal_index,
        heuristic,
        epsilon,
        max_ants,
        q / (rho * bound),
        pheromone,
    )


def mmas_episode(
    colony: Colony,
    n_iterations: int,
    n_ants: int,
    alpha: float,
    beta: float,
    rho: float,
    q0: float,
    q: float,
    tau_ratio: float,
    deposit: str,
    rng: np.random.Generator,
    local_search: bool = False,
) -> float:
    """Run *n_iterations* MMAS iterations on *colony*; returns the best length found in them.

    Returns ``nan`` when an ant failed (the walk is exhaustive, so the goal is unreachable).
    """
    best = math.inf
    for _ in range(n_iterations):
        a = colony.walk(n_ants, alpha, beta, q0, rng)
        if a < 0 or not np.isfinite(colony.lengths[:n_ants]).all():
            return math.nan
        if local_search:
            colony.improve(a)
        path, dirs, length = colony.ant(a)
        best = min(best, length)
        if deposit == "global":
            path, dirs, length = colony.best_path, colony.best_dirs, colony.best_length
        colony.mmas_update(path, dirs, length, rho, q, tau_ratio)
    return best


class MMASPlanner(Planner):
    """Plain MMAS on the grid (baseline of the paper and the inner loop of DE-MMACO)."""

    name = "mmas"
    Options = MMASOptions
    default_termination = Termination(max_iterations=60, stagnation=12)

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:
        o = self.options
        t0 = time.perf_counter()
        colony = new_colony(problem, o.heuristic, o.epsilon, o.n_ants, o.q, o.rho, pheromone)
        if colony.unreachable:
            return RawPlan(np.zeros(0, dtype=np.int64), pheromone=colony.tau)
        history: list[float] = []
        since, since_reinit, it = 0, 0, 0
        while True:
            it += 1
            before = colony.best_length
            got = mmas_episode(
                colony,
                1,
                o.n_ants,
                o.alpha,
                o.beta,
                o.rho,
                o.q0,
                o.q,
                o.tau_ratio,
                o.deposit,
                rng,
                o.local_search,
            )
            if math.isnan(got):
                return RawPlan(
                    np.zeros(0, dtype=np.int64), iterations=it, history=history, pheromone=colony.tau
                )
            history.append(colony.best_length)
            improved = colony.best_length < before - 1e-12
            since = 0 if improved else since + 1
            since_reinit = 0 if improved else since_reinit + 1
            if since_reinit >= o.reinit_after:
                colony.tau.fill(o.q / (o.rho * colony.best_length))
                since_reinit = 0
            if self.termination.done(it, since, time.perf_counter() - t0):
                break
        return RawPlan(colony.best_path, iterations=it, history=history, pheromone=colony.tau)
