"""Real-coded genetic algorithm (the optimiser behind the GA-SMC baseline).

Generational GA with elitism: binary tournament selection, bounded simulated binary
crossover (SBX, η_c = 15, p_c = 0.9), polynomial mutation (η_m = 20, p_m = 1/D), and the
``elites`` best individuals copied unchanged into the next generation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import require_in_range, require_positive

from .base import Optimizer, Run, register, require_int
from .operators import polynomial_mutation, sbx, tournament

__all__ = ["GA", "GAOptions", "ga_offspring"]


@dataclass(frozen=True)
class GAOptions:
    """Options of :class:`GA`.

    Parameters
    ----------
    population : int
    elites : int
        Individuals kept unchanged each generation.
    tournament_size : int
    crossover_prob, crossover_eta : float
        SBX probability per pair and distribution index.
    mutation_prob : float or None
        Per-variable mutation probability (None: 1/D).
    mutation_eta : float
    """

    population: int = 50
    elites: int = 2
    tournament_size: int = 2
    crossover_prob: float = 0.9
    crossover_eta: float = 15.0
    mutation_prob: float | None = None
    mutation_eta: float = 20.0

    def __post_init__(self) -> None:
        require_int("population", self.population, 2)
        require_int("elites", self.elites, 0)
        if self.elites >= self.population:
            raise ConfigError(f"elites must be < population, got {self.elites} >= {self.population}")
        require_int("tournament_size", self.tournament_size, 1)
        require_in_range("crossover_prob", self.crossover_prob, 0.0, 1.0)
        require_positive("crossover_eta", self.crossover_eta)
        if self.mutation_prob is not None:
            require_in_range("mutation_prob", self.mutation_prob, 0.0, 1.0)
        require_positive("mutation_eta", self.mutation_eta)


def ga_offspring(Pop: np.ndarray, f: np.ndarray, n: int, run: Run, o: GAOptions) -> np.ndarray:
    """*n* children of population *Pop* (values *f*): tournament, SBX, polynomial mutation.

    Parameters
    ----------
    Pop : ndarray
        Population as rows.
    f : ndarray
        Its objective values.
    n : int
        Number of children.
    run : Run
        The run (problem bounds and generator).
    o : GAOptions
        Operator settings.

    Returns
    -------
    ndarray
        Children as rows, inside the bounds.
    """
    p = run.problem
    rng = run.rng
    half = (n + 1) // 2
    a = tournament(f, half, rng, o.tournament_size)
    b = tournament(f, half, rng, o.tournament_size)
    C1, C2 = sbx(Pop[a], Pop[b], p.lower, p.upper, rng, eta=o.crossover_eta, prob=o.crossover_prob)
    C = np.vstack([C1, C2])[:n]
    return polynomial_mutation(C, p.lower, p.upper, rng, eta=o.mutation_eta, prob=o.mutation_prob)


@register
class GA(Optimizer):
    """Elitist real-coded GA; see the module docstring."""

    name = "ga"
    Options = GAOptions

    def _run(self, run: Run) -> None:
        o = self.options
        Pop = run.uniform(run.batch(o.population))
        f = run.evaluate(Pop)
        run.next_iteration()
        while not run.done():
            n_child = run.batch(Pop.shape[0] - o.elites)
            C = ga_offspring(Pop, f, n_child, run, o)
            fc = run.evaluate(C)
            run.next_iteration()
            elite = np.argsort(f, kind="stable")[: o.elites]
            Pop = np.vstack([Pop[elite], C])
            f = np.concatenate([f[elite], fc])
