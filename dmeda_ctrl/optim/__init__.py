"""Continuous optimisers: DE-MMACO (ACO_R + MMAS bounds + DE), ACO_R, PSO, GA, PSO-GA, scipy DE and CMA-ES.

Problem / Optimizer / Termination are split as in pymoo::

    from dmeda_ctrl.optim import problem, optimizer, Termination
    res = optimizer("de-mmaco").minimize(problem("schwefel12", 30), Termination(max_evaluations=25_000), seed=0)

or, for a plain Python objective (e.g. controller-gain tuning)::

    from dmeda_ctrl.optim import minimize
    res = minimize(cost, lower, upper, algorithm="pso-ga", max_evaluations=2000, seed=1)
"""

from .acor import ACOR, ACOROptions
from .anchors import CMAES, CMAESOptions, ScipyDE, ScipyDEOptions
from .base import (
    ALIASES,
    OPTIMIZERS,
    Optimizer,
    OptimizeResult,
    RandomSearch,
    Run,
    Termination,
    minimize,
    optimizer,
    termination,
)
from .demmaco import DEMMACO, DEMMACOOptions
from .ga import GA, GAOptions
from .problems import PROBLEMS, Problem, custom_problem, problem
from .pso import PSO, PSOOptions
from .psoga import PSOGA, PSOGAOptions

__all__ = [
    "Problem",
    "problem",
    "custom_problem",
    "PROBLEMS",
    "Optimizer",
    "optimizer",
    "OPTIMIZERS",
    "ALIASES",
    "Termination",
    "termination",
    "OptimizeResult",
    "Run",
    "minimize",
    "RandomSearch",
    "DEMMACO",
    "DEMMACOOptions",
    "ACOR",
    "ACOROptions",
    "PSO",
    "PSOOptions",
    "GA",
    "GAOptions",
    "PSOGA",
    "PSOGAOptions",
    "ScipyDE",
    "ScipyDEOptions",
    "CMAES",
    "CMAESOptions",
]
