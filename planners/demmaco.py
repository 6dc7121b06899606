"""DE-MMACO: Differential Evolution over MMAS parameter vectors on one shared pheromone.

A population of ``population`` vectors θ = (α, β, ρ, q0) lives inside the box
:attr:`DEMMACOOptions.bounds`.  Every vector is evaluated by a short MMAS episode
(:func:`~dmeda_ctrl.planners.mmas.mmas_episode`, ``episode_iterations`` iterations of
``n_ants`` ants) on the **shared** pheromone, so each evaluation also updates the colony;
its fitness is the best raw length the episode found.  Each generation, for every
target i, DE/rand/1/bin builds

    v = θ_r1 + F_g (θ_r2 − θ_r3)          (r1, r2, r3 distinct, ≠ i; v clipped to the box)
    u_j = v_j if U_j < CR_g or j = j_rand else θ_i,j

evaluates u by an episode and keeps it if it is not worse (greedy selection).  The factors
adapt linearly with the generation g = 1 … G (G = ``termination.max_iterations``, else the
generations the walk budget allows after the initial population, else 20; Fig. 3 of the
paper: explore first, exploit late): with s = (g − 1)/(G − 1) (s = 1 for a partial last
generation), F_g = F_max − (F_max − F_min) s and
CR_g = CR_min + (CR_max − CR_min) s, so the first generation runs at F_max, CR_min and the
last at F_min, CR_max.  All random numbers come from the run's Generator, so a seed fixes
the result.

Information and budget: the default heuristic is ``detour`` (the goal's position only) with
the bounded-window local search of :mod:`~dmeda_ctrl.planners.localsearch` on the best
ant of every MMAS iteration; ``termination.max_evaluations`` counts ant walks (initial
population included) and is met exactly.  When no ``max_iterations`` is given, G for the
factor schedule is the number of generations the walk budget allows.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import require_in_range, require_int, require_positive

from .antwalk import Colony
from .base import Planner, PlanningProblem, RawPlan, Termination, stagnation_counter
from .localsearch import HeuristicOptions
from .mmas import colony_info, mmas_episode, new_colony

__all__ = ["DEMMACOOptions", "DEMMACOPlanner", "PARAMETER_NAMES"]

#: Names of the entries of a DE vector θ.
PARAMETER_NAMES = ("alpha", "beta", "rho", "q0")


@dataclass(frozen=True)
class DEMMACOOptions(HeuristicOptions):
    """Options of :class:`DEMMACOPlanner`.

    The heuristic and local-search options (``heuristic``, ``epsilon``, ``local_search``,
    ``ls_window``, ``ls_radius``, ``ls_passes``, ``ls_ants``) are those of
    :class:`~dmeda_ctrl.planners.localsearch.HeuristicOptions`, with its defaults, so the
    inner colony reads what an :class:`~dmeda_ctrl.planners.mmas.MMASPlanner` reads.

    Attributes
    ----------
    population : int, default 6
        NP, number of parameter vectors (>= 4 for DE/rand/1).
    n_ants : int, default 6
        Ants per iteration of the MMAS episode that evaluates one vector.
    episode_iterations : int, default 2
        Iterations of that episode.
    bounds : tuple of (low, high), default ((0.5, 3.0), (1.0, 6.0), (0.05, 0.5), (0.0, 0.9))
        Box of (α, β, ρ, q0).
    f_max : float, default 0.9
        Mutation factor F at the first generation.
    f_min : float, default 0.4
        Mutation factor F at the last generation.
    cr_min : float, default 0.3
        Crossover probability CR at the first generation.
    cr_max : float, default 0.9
        Crossover probability CR at the last generation.
    q : float, default 1.0
        Deposit constant Q (as in :class:`~dmeda_ctrl.planners.mmas.MMASOptions`).
    tau_ratio : float, default 50.0
        a in τ_min = τ_max / a (> 1).
    deposit : str, default "iteration"
        ``"iteration"`` or ``"global"``.

    Raises
    ------
    ConfigError
        A value out of the ranges above or of those of ``HeuristicOptions``.
    """

    population: int = 6
    n_ants: int = 6
    episode_iterations: int = 2
    bounds: tuple = ((0.5, 3.0), (1.0, 6.0), (0.05, 0.5), (0.0, 0.9))
    f_max: float = 0.9
    f_min: float = 0.4
    cr_min: float = 0.3
    cr_max: float = 0.9
    q: float = 1.0
    tau_ratio: float = 50.0
    deposit: str = "iteration"

    def __post_init__(self) -> None:
        require_int("population", self.population, 4)
        require_int("n_ants", self.n_ants, 1)
        require_int("episode_iterations", self.episode_iterations, 1)
        try:
            box = tuple((float(lo), float(hi)) for lo, hi in self.bounds)
        except (TypeError, ValueError):
            raise ConfigError(
                f"bounds must be {len(PARAMETER_NAMES)} (low, high) pairs, got {self.bounds!r}"
            ) from None
        if len(box) != len(PARAMETER_NAMES):
            raise ConfigError(f"bounds must have {len(PARAMETER_NAMES)} pairs for {PARAMETER_NAMES}")
        limits = ((1e-6, 10.0), (0.0, 20.0), (1e-6, 1.0 - 1e-6), (0.0, 1.0 - 1e-6))
        for name, (lo, hi), (lmin, lmax) in zip(PARAMETER_NAMES, box, limits):
            if not (lmin <= lo <= hi <= lmax):
                raise ConfigError(
                    f"bounds of {name} must satisfy {lmin} <= low <= high <= {lmax}, got ({lo}, {hi})"
                )
        object.__setattr__(self, "bounds", box)
        for name in ("f_max", "f_min"):
            require_in_range(name, getattr(self, name), 0.0, 2.0, low_open=True)
        for name in ("cr_min", "cr_max"):
            require_in_range(name, getattr(self, name), 0.0, 1.0)
        require_positive("q", self.q)
        require_in_range("tau_ratio", self.tau_ratio, 1.0, math.inf, low_open=True)
        if self.deposit not in ("iteration", "global"):
            raise ConfigError(f"deposit must be 'iteration' or 'global', got {self.deposit!r}")
        super().__post_init__()


class DEMMACOPlanner(Planner):
    """DE-MMACO (the paper's planner): DE-tuned MMAS episodes on a shared pheromone.

    Default termination: ``Termination(max_evaluations=400, stagnation=6)`` (400 ant walks,
    or 6 generations without a shorter path).

    See Also
    --------
    DEMMACOOptions : its options.
    dmeda_ctrl.planners.mmas.MMASPlanner : the colony with fixed parameters.
    dmeda_ctrl.planners.base.planner : builds any planner by name (``"de-mmaco"``).

    Examples
    --------
    On a random 8 x 8 map with 25 % obstacles whose corners are connected (and the A*
    length between them):

    >>> import numpy as np
    >>> from dmeda_ctrl.planners import PlanningProblem
    >>> from dmeda_ctrl.planners.benchmark import random_connected_grid
    >>> from dmeda_ctrl.planners.demmaco import DEMMACOPlanner
    >>> grid, optimum = random_connected_grid((8, 8), 0.25, np.random.default_rng(0))
    >>> problem = PlanningProblem(grid, (0, 0), (7, 7))
    >>> result = DEMMACOPlanner(population=4, n_ants=4).solve(problem, seed=0)
    >>> result.found, round(optimum, 3), abs(result.length - optimum) < 1e-9
    (True, 12.243, True)
    >>> sorted(result.info["best_parameters"])     # the best vector θ of the population
    ['alpha', 'beta', 'q0', 'rho']
    """

    name = "de-mmaco"
    Options = DEMMACOOptions
    default_termination = Termination(max_evaluations=400, stagnation=6)

    def _evaluate(self, colony: Colony, theta: np.ndarray, rng: np.random.Generator) -> float:
        o = self.options
        alpha, beta, rho, q0 = (float(v) for v in theta)
        return mmas_episode(
            colony,
            o.episode_iterations,
            o.n_ants,
            (alpha, beta, rho, q0),
            o,
            rng,
            self.termination.max_evaluations,
        )

    def _generation(
        self, colony: Colony, pop: np.ndarray, fit: np.ndarray, frac: float, rng: np.random.Generator
    ) -> bool:
        """One DE/rand/1/bin generation with greedy selection; False when the goal is unreachable."""
        o = self.options
        lo = np.array([b[0] for b in o.bounds])
        hi = np.array([b[1] for b in o.bounds])
        f = o.f_max - (o.f_max - o.f_min) * frac
        cr = o.cr_min + (o.cr_max - o.cr_min) * frac
        budget = self.termination.max_evaluations
        for i in range(o.population):
            if budget is not None and colony.walks >= budget:
                break
            others = [j for j in range(o.population) if j != i]
            r1, r2, r3 = rng.choice(others, size=3, replace=False)
            mutant = np.clip(pop[r1] + f * (pop[r2] - pop[r3]), lo, hi)
            cross = rng.random(len(lo)) < cr
            cross[rng.integers(len(lo))] = True
            trial = np.where(cross, mutant, pop[i])
            value = self._evaluate(colony, trial, rng)
            if math.isnan(value):
                return False
            if value <= fit[i]:
                pop[i], fit[i] = trial, value
        return True

    def _generations(self) -> int:
        """G of the factor schedule: max_iterations, else what the walk budget allows."""
        o, term = self.options, self.termination
        if term.max_iterations is not None:
            return int(term.max_iterations)
        per_vector = o.n_ants * o.episode_iterations
        if term.max_evaluations is not None:
            return max(1, term.max_evaluations // (per_vector * o.population) - 1)
        return 20

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:
        o = self.options
        term = self.termination
        t0 = time.perf_counter()
        lo = np.array([b[0] for b in o.bounds])
        hi = np.array([b[1] for b in o.bounds])
        colony = new_colony(problem, o, o.n_ants, 0.5 * (lo[2] + hi[2]), pheromone)
        empty = np.zeros(0, dtype=np.int64)
        if colony.unreachable:
            return RawPlan(empty, pheromone=colony.tau)
        pop = lo + rng.random((o.population, len(lo))) * (hi - lo)
        fit = np.full(o.population, math.inf)
        for i in range(o.population):
            fit[i] = self._evaluate(colony, pop[i], rng)
            if math.isnan(fit[i]):
                return RawPlan(empty, iterations=0, pheromone=colony.tau)
        history: list[float] = [colony.best_length]
        walks: list[int] = [colony.walks]
        generations = self._generations()
        since, gen = 0, 0
        stagnation = stagnation_counter(term, colony.best_length)
        while not term.done(gen, since, time.perf_counter() - t0, colony.walks, colony.best_length):
            gen += 1
            frac = min((gen - 1) / max(generations - 1, 1), 1.0)  # a partial last generation stays at 1
            if not self._generation(colony, pop, fit, frac, rng):
                return RawPlan(empty, iterations=gen, history=history, pheromone=colony.tau)
            history.append(colony.best_length)
            walks.append(colony.walks)
            since = stagnation.update(colony.best_length)
        best = int(np.argmin(fit))
        info: dict[str, Any] = colony_info(colony, walks)
        info["best_parameters"] = dict(zip(PARAMETER_NAMES, (float(v) for v in pop[best])))
        info["generations"] = gen
        return RawPlan(
            colony.best_or_empty(), iterations=gen, history=history, pheromone=colony.tau, info=info
        )
