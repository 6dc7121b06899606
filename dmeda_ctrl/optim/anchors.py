"""External anchors: scipy's differential evolution and CMA-ES (pycma), at their normal strength.

Both run through the same counted :class:`~.base.Run` as the toolbox's own optimisers, so
they get exactly the same evaluation budget.

``scipy-de``
    :func:`scipy.optimize.differential_evolution` with its default strategy
    (``best1bin``, mutation dithered in (0.5, 1), recombination 0.7), ``polish=False``,
    ``updating="deferred"`` with ``vectorized=True`` (one call per generation), the
    Generator of the run as ``rng``.  The population is a Latin-hypercube sample of
    ``population`` points (default 50 = the paper's ant count; ``None`` uses scipy's own
    ``popsize=15`` × D), and ``maxiter`` is set so that the evaluations equal the budget.
    ``tol=0`` so the budget, not scipy's relative-spread test, ends the run (scipy's default
    ``tol=0.01`` would only stop it earlier).
``cma-es``
    :class:`cma.CMAEvolutionStrategy` ask/tell with pycma's default strategy parameters,
    default population 4 + ⌊3 ln D⌋, its default termination criteria (``tolfun`` 1e-11, ...)
    and box bounds (``BoundTransform``), x0 uniform in the box, σ0 = ``sigma0`` × width.
    When pycma stops before the budget is spent it restarts with a doubled population
    (IPOP, as ``cma.fmin(..., restarts=..., incpopsize=2)``) until the budget is used.
    pycma's random numbers come from the run's Generator (option ``randn``), so the run is
    reproducible without touching numpy's global state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.extras import missing_extra
from dmeda_ctrl.options import require_in_range, require_positive

from .base import Optimizer, Run, register, require_int

__all__ = ["ScipyDE", "ScipyDEOptions", "CMAES", "CMAESOptions"]


@dataclass(frozen=True)
class ScipyDEOptions:
    """Options of :class:`ScipyDE` (passed to :func:`scipy.optimize.differential_evolution`).

    Parameters
    ----------
    population : int or None
        Population size (Latin-hypercube init); None = scipy's ``popsize=15`` × D.
    strategy : str
    mutation : float or (float, float)
    recombination : float
    tol : float
        scipy's relative convergence tolerance (0: run the whole budget).
    """

    population: int | None = 50
    strategy: str = "best1bin"
    mutation: Any = (0.5, 1.0)
    recombination: float = 0.7
    tol: float = 0.0

    def __post_init__(self) -> None:
        if self.population is not None:
            require_int("population", self.population, 5)
        require_in_range("recombination", self.recombination, 0.0, 1.0)
        if self.tol < 0:
            raise ConfigError(f"tol must be >= 0, got {self.tol!r}")
        if isinstance(self.mutation, list):
            object.__setattr__(self, "mutation", tuple(self.mutation))


@register
class ScipyDE(Optimizer):
    """Adapter for :func:`scipy.optimize.differential_evolution`; see the module docstring."""

    name = "scipy-de"
    Options = ScipyDEOptions

    def _run(self, run: Run) -> None:
        from scipy.optimize import differential_evolution
        from scipy.stats import qmc

        o = self.options
        p = run.problem
        n = o.population if o.population is not None else 15 * p.dim
        n = max(5, run.batch(n))
        init = p.lower + qmc.LatinHypercube(d=p.dim, rng=run.rng).random(n) * (p.upper - p.lower)
        budget = run.remaining
        if math.isfinite(budget):
            maxiter = max(1, int(math.ceil((budget - n) / n)))
        else:
            maxiter = int(run.termination.max_iterations or 1000)

        def func(x: np.ndarray) -> np.ndarray:
            X = np.asarray(x, dtype=float).T.reshape(-1, p.dim)
            f = run.evaluate(X)
            run.next_iteration()
            return f

        def callback(intermediate_result: Any) -> bool:
            return run.done()

        differential_evolution(
            func,
            list(zip(p.lower, p.upper)),
            strategy=o.strategy,
            maxiter=maxiter,
            tol=o.tol,
            atol=0.0,
            mutation=o.mutation,
            recombination=o.recombination,
            rng=run.rng,
            callback=callback,
            polish=False,
            init=init,
            updating="deferred",
            vectorized=True,
        )


@dataclass(frozen=True)
class CMAESOptions:
    """Options of :class:`CMAES`.

    Parameters
    ----------
    popsize : int or None
        λ of the first start (None: pycma's default 4 + 3 ln D).
    sigma0 : float
        Initial step size as a fraction of the box width.
    restarts : int
        Maximal IPOP restarts when pycma terminates before the budget is spent.
    incpopsize : float
        Population growth factor per restart.
    cma_options : mapping or None
        Extra :class:`cma.CMAOptions` (e.g. ``{"tolfun": 0}``); defaults are pycma's.
    """

    popsize: int | None = None
    sigma0: float = 0.3
    restarts: int = 9
    incpopsize: float = 2.0
    cma_options: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.popsize is not None:
            require_int("popsize", self.popsize, 2)
        require_positive("sigma0", self.sigma0)
        require_int("restarts", self.restarts, 0)
        require_positive("incpopsize", self.incpopsize)
        if self.cma_options is not None and not isinstance(self.cma_options, Mapping):
            raise ConfigError("cma_options must be a mapping of pycma option names")


@register
class CMAES(Optimizer):
    """CMA-ES via pycma with IPOP restarts; see the module docstring."""

    name = "cma-es"
    Options = CMAESOptions

    def _run(self, run: Run) -> None:
        try:
            import cma
        except ModuleNotFoundError as exc:  # pip install 'dmeda-ctrl[bench]'
            raise missing_extra(exc, "bench", "the cma-es optimiser") from None

        o = self.options
        p = run.problem
        rng = run.rng
        width = float(np.mean(p.upper - p.lower))
        if p.dim == 1:
            raise ConfigError("cma-es needs dim >= 2 (pycma does not support 1-D problems)")
        popsize = o.popsize
        for _restart in range(o.restarts + 1):
            if run.done():
                break
            opts: dict[str, Any] = {
                "bounds": [list(p.lower), list(p.upper)],
                "randn": lambda *shape: rng.standard_normal(shape),
                "seed": np.nan,  # do not reseed numpy's global generator
                "verbose": -9,
                "verb_log": 0,
                "verb_disp": 0,
            }
            if math.isfinite(run.remaining):
                opts["maxfevals"] = int(run.remaining)
            if popsize is not None:
                opts["popsize"] = int(popsize)
            if o.cma_options:
                opts.update(dict(o.cma_options))
            x0 = run.uniform(1)[0]
            es = cma.CMAEvolutionStrategy(x0, o.sigma0 * width, opts)
            while not es.stop() and not run.done():
                X = np.asarray(es.ask(), dtype=float)
                f = run.evaluate(np.clip(X, p.lower, p.upper))
                run.next_iteration()
                if run.done():
                    break
                es.tell(list(X), list(np.where(np.isfinite(f), f, np.finfo(float).max)))
            popsize = int(round(es.popsize * o.incpopsize))
