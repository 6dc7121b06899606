"""IACO baseline: improved ant colony with a goal-directed heuristic and adaptive evaporation.

A representative of the "improved ACO" family the paper compares with:

* the heuristics and the local search of the other ant planners (default ``detour`` and the
  bounded-window search, so that comparisons share information), any of
  :data:`~dmeda_ctrl.planners.base.HEURISTICS` may be chosen;
* Ant-System deposit: every successful ant k adds Q/L_k on its edges, plus an elitist
  deposit ``elite``·Q/L_best on the global-best path;
* adaptive evaporation: ρ starts at ``rho_max`` and decays geometrically
  (ρ ← max(ρ_min, ``rho_decay``·ρ)) while the colony improves, so the search settles;
  after ``stagnation_reset`` iterations without improvement ρ jumps back to ``rho_max``
  to forget stale trails (diversification);
* τ has a floor ``tau_floor``·τ0 so no edge becomes unreachable; no upper bound (not MMAS);
* ``local_search`` on the ``ls_ants`` best ants of an iteration before the deposit (as in MMAS);
* ``termination.max_evaluations`` counts ant walks and is met exactly.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.options import (
    require_in_range,
    require_int,
    require_nonnegative,
    require_positive,
)

from .antwalk import Colony, deposit_many
from .base import Planner, PlanningProblem, RawPlan, Termination, stagnation_counter
from .grid import octile_distance
from .localsearch import HeuristicOptions
from .mmas import colony_info

__all__ = ["IACOOptions", "IACOPlanner"]


@dataclass(frozen=True)
class IACOOptions(HeuristicOptions):
    """Options of :class:`IACOPlanner` (the rules are in the module docstring).

    The heuristic and local-search options (``heuristic``, ``epsilon``, ``local_search``,
    ``ls_window``, ``ls_radius``, ``ls_passes``, ``ls_ants``) are those of
    :class:`~dmeda_ctrl.planners.localsearch.HeuristicOptions`, with its defaults.

    Attributes
    ----------
    n_ants : int, default 10
        Ants per iteration.
    alpha : float, default 1.0
        Exponent of the pheromone.
    beta : float, default 4.0
        Exponent of the heuristic.
    q0 : float, default 0.2
        Probability of the greedy (arg-max) choice, in [0, 1).
    q : float, default 1.0
        Deposit constant Q.
    elite : float, default 2.0
        Weight of the elitist deposit on the global-best path.
    rho_max : float, default 0.5
        Evaporation rate at the start and after a reset.
    rho_min : float, default 0.1
        Floor of the decaying evaporation rate.
    rho_decay : float, default 0.9
        Factor of ρ per improving iteration.
    stagnation_reset : int, default 6
        Iterations without improvement before ρ jumps back to ``rho_max``.
    tau_floor : float, default 0.001
        Pheromone floor, as a fraction of τ0.

    Raises
    ------
    ConfigError
        A value out of the ranges above or of those of ``HeuristicOptions``.
    """

    n_ants: int = 10
    alpha: float = 1.0
    beta: float = 4.0
    q0: float = 0.2
    q: float = 1.0
    elite: float = 2.0
    rho_max: float = 0.5
    rho_min: float = 0.1
    rho_decay: float = 0.9
    stagnation_reset: int = 6
    tau_floor: float = 1e-3

    def __post_init__(self) -> None:
        require_int("n_ants", self.n_ants, 1)
        require_int("stagnation_reset", self.stagnation_reset, 1)
        require_positive("alpha", self.alpha)
        require_nonnegative("beta", self.beta)
        require_in_range("q0", self.q0, 0.0, 1.0, high_open=True)
        require_positive("q", self.q)
        require_nonnegative("elite", self.elite)
        require_in_range("rho_max", self.rho_max, 0.0, 1.0, low_open=True, high_open=True)
        require_in_range("rho_min", self.rho_min, 0.0, self.rho_max, low_open=True)
        require_in_range("rho_decay", self.rho_decay, 0.0, 1.0, low_open=True)
        require_in_range("tau_floor", self.tau_floor, 0.0, 1.0, low_open=True)
        super().__post_init__()


class IACOPlanner(Planner):
    """IACO baseline (Ant System + elitism + adaptive evaporation).

    Default termination: ``Termination(max_evaluations=400, stagnation=15)`` (400 ant walks,
    or 15 iterations without a shorter path).

    See Also
    --------
    IACOOptions : its options.
    dmeda_ctrl.planners.mmas.MMASPlanner : the MAX-MIN colony.
    dmeda_ctrl.planners.base.planner : builds any planner by name (``"iaco"``).

    Examples
    --------
    Around a wall, from its left end to its right end (a map written as text):

    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map
    >>> from dmeda_ctrl.planners.iaco import IACOPlanner
    >>> from dmeda_ctrl.planners.mapio import parse_text_grid
    >>> grid = grid_map(parse_text_grid("......\\n.####.\\n......\\n"))
    >>> result = IACOPlanner(n_ants=6).solve(PlanningProblem(grid, (0, 1), (5, 1)), seed=0)
    >>> result.found, result.length
    (True, 7.0)
    >>> 0.1 <= result.info["final_rho"] <= 0.5     # ρ stays in [rho_min, rho_max]
    True
    """

    name = "iaco"
    Options = IACOOptions
    default_termination = Termination(max_evaluations=400, stagnation=15)

    def _iteration(self, colony: Colony, n: int, rho: float, tau0: float, rng: np.random.Generator) -> bool:
        """Walks, local search, Ant-System + elitist deposit; False if the goal is unreachable."""
        o = self.options
        a = colony.walk(n, o.alpha, o.beta, o.q0, rng)
        if a < 0 or not np.isfinite(colony.lengths[:n]).all():
            return False
        if colony.local_search != "none":
            for k in np.argsort(colony.lengths[:n], kind="stable")[: o.ls_ants]:
                colony.improve(int(k))
        amounts = o.q / colony.lengths[:n]
        deposit_many(
            colony.tau, rho, colony.paths[:n], colony.dirs[:n], colony.lens[:n], amounts, o.tau_floor * tau0
        )
        if o.elite > 0 and colony.best_path is not None and colony.best_dirs is not None:
            bp, bd = colony.best_path, colony.best_dirs
            colony.tau[bp[:-1], bd[:-1]] += o.elite * o.q / colony.best_length
        colony.record()
        return True

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:
        o, term = self.options, self.termination
        t0 = time.perf_counter()
        tau0 = o.q / max(octile_distance(problem.start, problem.goal), 1.0)
        colony = Colony(
            problem.grid,
            problem.start_index,
            problem.goal_index,
            o.heuristic,
            o.epsilon,
            o.n_ants,
            tau0,
            pheromone,
            o.local_search,
            o.ls_window,
            o.ls_radius,
            o.ls_passes,
        )
        empty = np.zeros(0, dtype=np.int64)
        if colony.unreachable:
            return RawPlan(empty, pheromone=colony.tau)
        rho = o.rho_max
        history: list[float] = []
        walks: list[int] = []
        rhos: list[float] = []
        since, since_reset, it = 0, 0, 0
        stagnation = stagnation_counter(term, colony.best_length)
        while True:
            it += 1
            before = colony.best_length
            n = (
                o.n_ants
                if term.max_evaluations is None
                else min(o.n_ants, term.max_evaluations - colony.walks)
            )
            if not self._iteration(colony, n, rho, tau0, rng):
                return RawPlan(empty, iterations=it, history=history, pheromone=colony.tau)
            history.append(colony.best_length)
            walks.append(colony.walks)
            rhos.append(rho)
            improved = colony.best_length < before - 1e-12
            since = stagnation.update(colony.best_length)
            since_reset = 0 if improved else since_reset + 1
            if since_reset >= o.stagnation_reset:
                rho, since_reset = o.rho_max, 0
            else:
                rho = max(o.rho_min, o.rho_decay * rho)
            if term.done(it, since, time.perf_counter() - t0, colony.walks, colony.best_length):
                break
        info = colony_info(colony, walks)
        info.update(final_rho=rho, mean_rho=float(np.mean(rhos)) if rhos else math.nan)
        return RawPlan(
            colony.best_or_empty(), iterations=it, history=history, pheromone=colony.tau, info=info
        )
