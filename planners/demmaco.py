"""DE-MMACO: Differential Evolution over MMAS parameter vectors on one shared pheromone (DESIGN.md §6).

A population of ``population`` vectors θ = (α, β, ρ, q0) lives inside the box
:attr:`DEMMACOOptions.bounds`.  Every vector is evaluated by a short MMAS episode
(:func:`~dmeda_ctrl.planners.mmas.mmas_episode`, ``episode_iterations`` iterations of
``n_ants`` ants) on the **shared** pheromone, so each evaluation also updates the colony;
its fitness is the best raw length the episode found.  Each generation, for every
target i, DE/rand/1/bin builds

    v = θ_r1 + F_g (θ_r2 − θ_r3)          (r1, r2, r3 distinct, ≠ i; v clipped to the box)
    u_j = v_j if U_j < CR_g or j = j_rand else θ_i,j

evaluates u by an episode and keeps it if it is not worse (greedy selection).  The factors
adapt linearly with the generation g of G = ``termination.max_iterations`` (Fig. 3 of the
paper: explore first, exploit late): F_g = F_max − (F_max − F_min) g/G,
CR_g = CR_min + (CR_max − CR_min) g/G.  All random numbers come from the run's Generator,
so a seed fixes the result.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import require_bool, require_in_range, require_int, require_positive

from .base import Planner, PlanningProblem, RawPlan, Termination, check_heuristic
from .mmas import mmas_episode, new_colony

__all__ = ["DEMMACOOptions", "DEMMACOPlanner", "PARAMETER_NAMES"]

#: Names of the entries of a DE vector θ.
PARAMETER_NAMES = ("alpha", "beta", "rho", "q0")


@dataclass(frozen=True)
class DEMMACOOptions:
    """Options of :class:`DEMMACOPlanner`.

    Attributes
    ----------
    population : int
        NP, number of parameter vectors (>= 4 for DE/rand/1).
    n_ants, episode_iterations : int
        Size of the MMAS episode that evaluates one vector.
    bounds : tuple of (low, high)
        Box of (α, β, ρ, q0).
    f_max, f_min : float
        Mutation factor at the first and last generation.
    cr_min, cr_max : float
        Crossover probability at the first and last generation.
    q, tau_ratio, deposit, heuristic, epsilon, local_search
        As in :class:`~dmeda_ctrl.planners.mmas.MMASOptions`.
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
    heuristic: str = "field"
    epsilon: float = 0.1
    local_search: bool = False

    def __post_init__(self) -> None:
        require_int("population", self.population, 4)
        require_bool("local_search", self.local_search)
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
        require_positive("epsilon", self.epsilon)
        if self.deposit not in ("iteration", "global"):
            raise ConfigError(f"deposit must be 'iteration' or 'global', got {self.deposit!r}")
        check_heuristic(self.heuristic)


class DEMMACOPlanner(Planner):
    """DE-MMACO (the paper's planner): DE-tuned MMAS episodes on a shared pheromone."""

    name = "de-mmaco"
    Options = DEMMACOOptions
    default_termination = Termination(max_iterations=20, stagnation=4)

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:
        o = self.options
        t0 = time.perf_counter()
        lo = np.array([b[0] for b in o.bounds])
        hi = np.array([b[1] for b in o.bounds])
        mid_rho = 0.5 * (lo[2] + hi[2])
        colony = new_colony(problem, o.heuristic, o.epsilon, o.n_ants, o.q, mid_rho, pheromone)
        empty = np.zeros(0, dtype=np.int64)
        if colony.unreachable:
            return RawPlan(empty, pheromone=colony.tau)

        def evaluate(theta: np.ndarray) -> float:
            alpha, beta, rho, q0 = (float(v) for v in theta)
            return mmas_episode(
                colony,
                o.episode_iterations,
                o.n_ants,
                alpha,
                beta,
                rho,
                q0,
                o.q,
                o.tau_ratio,
                o.deposit,
                rng,
                o.local_search,
            )

        pop = lo + rng.random((o.population, len(lo))) * (hi - lo)
        fit = np.empty(o.population)
        for i in range(o.population):
            fit[i] = evaluate(pop[i])
            if math.isnan(fit[i]):
                return RawPlan(empty, iterations=0, pheromone=colony.tau)
        history: list[float] = []
        generations = self.termination.max_iterations
        since, gen = 0, 0
        while True:
            gen += 1
            frac = (gen - 1) / max(generations - 1, 1)
            f = o.f_max - (o.f_max - o.f_min) * frac
            cr = o.cr_min + (o.cr_max - o.cr_min) * frac
            before = colony.best_length
            for i in range(o.population):
                others = [j for j in range(o.population) if j != i]
                r1, r2, r3 = rng.choice(others, size=3, replace=False)
                mutant = np.clip(pop[r1] + f * (pop[r2] - pop[r3]), lo, hi)
                cross = rng.random(len(lo)) < cr
                cross[rng.integers(len(lo))] = True
                trial = np.where(cross, mutant, pop[i])
                value = evaluate(trial)
                if value <= fit[i]:
                    pop[i], fit[i] = trial, value
            history.append(colony.best_length)
            since = 0 if colony.best_length < before - 1e-12 else since + 1
            if self.termination.done(gen, since, time.perf_counter() - t0):
                break
        best = int(np.argmin(fit))
        info = {
            "best_parameters": dict(zip(PARAMETER_NAMES, (float(v) for v in pop[best]))),
            "episodes": o.population * (gen + 1),
        }
        return RawPlan(colony.best_path, iterations=gen, history=history, pheromone=colony.tau, info=info)
