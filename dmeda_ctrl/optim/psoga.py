"""PSO–GA hybrid (the optimiser behind the PSO-GA-PID baseline).

Each iteration the swarm makes one PSO step (:func:`~.pso.pso_step`); then the worst
``replace_fraction`` of the particles (by personal best) are replaced by GA offspring bred
from the personal bests (tournament selection, SBX, polynomial mutation).  The offspring
are evaluated and become those particles' positions (and their personal bests where they
improve on them), with a fresh small random velocity.  So the swarm keeps PSO's fast social convergence while the GA operators
reinject recombined diversity where the swarm does worst.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from dmeda_ctrl.options import from_mapping, require_in_range

from .base import Optimizer, Run, register
from .ga import GAOptions, ga_offspring
from .pso import PSOOptions, init_swarm, progress_of, pso_step

__all__ = ["PSOGA", "PSOGAOptions"]


@dataclass(frozen=True)
class PSOGAOptions:
    """Options of :class:`PSOGA`.

    Parameters
    ----------
    pso : PSOOptions
        Swarm options (``particles`` is the swarm size).
    ga : GAOptions
        Variation operators for the replaced particles (``population``/``elites`` unused).
    replace_fraction : float
        Fraction of the swarm re-bred by the GA each iteration.
    """

    pso: PSOOptions = field(default_factory=PSOOptions)
    ga: GAOptions = field(default_factory=GAOptions)
    replace_fraction: float = 0.2

    def __post_init__(self) -> None:
        if isinstance(self.pso, Mapping):
            object.__setattr__(self, "pso", from_mapping(PSOOptions, self.pso, where="pso-ga pso options"))
        if isinstance(self.ga, Mapping):
            object.__setattr__(self, "ga", from_mapping(GAOptions, self.ga, where="pso-ga ga options"))
        require_in_range("replace_fraction", self.replace_fraction, 0.0, 1.0)


@register
class PSOGA(Optimizer):
    """PSO swarm with GA re-breeding of its worst particles; see the module docstring."""

    name = "pso-ga"
    Options = PSOGAOptions

    def _run(self, run: Run) -> None:
        o = self.options
        p = run.problem
        s = init_swarm(run, o.pso.particles, o.pso.v_max)
        run.next_iteration()
        n = s.X.shape[0]
        n_rep = int(round(o.replace_fraction * n))
        while not run.done():
            pso_step(s, run, o.pso, progress_of(run))
            if n_rep > 0 and not run.done():
                worst = np.argsort(s.fP, kind="stable")[::-1][: run.batch(n_rep)]
                C = ga_offspring(s.P, s.fP, worst.size, run, o.ga)
                fc = run.evaluate(C)
                s.X[worst] = C
                s.V[worst] = (run.rng.random(C.shape) * 2.0 - 1.0) * 0.1 * o.pso.v_max * (p.upper - p.lower)
                keep = fc < s.fP[worst]
                s.P[worst[keep]] = C[keep]
                s.fP[worst[keep]] = fc[keep]
            run.next_iteration()
