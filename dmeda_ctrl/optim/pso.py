"""Particle swarm optimisation (global-best topology), the optimiser of the PSO-RRT baseline.

Velocity update of particle i, variable d:

    v ← w v + c1 r1 (p_i − x) + c2 r2 (g − x),   x ← x + v,

with two standard parameterisations:

* ``"constriction"`` (Clerc & Kennedy 2002): w = χ = 0.7298, c1 = c2 = χ·2.05 ≈ 1.4962;
* ``"inertia"`` (Shi & Eberhart 1998): w decreasing linearly from ``w_start`` = 0.9 to
  ``w_end`` = 0.4 over the run (by evaluations used), c1 = c2 = 2.

Velocities are clamped to ``v_max`` × (upper − lower); a particle leaving the box is put on
the face and the offending velocity component is zeroed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import require_in_range, require_nonnegative

from .base import Optimizer, Run, register, require_int

__all__ = ["PSO", "PSOOptions", "SwarmState", "pso_step", "init_swarm", "progress_of"]


@dataclass(frozen=True)
class PSOOptions:
    """Options of :class:`PSO`.

    Parameters
    ----------
    particles : int
        Swarm size.
    variant : {"constriction", "inertia"}
    w_start, w_end : float
        Inertia schedule of the ``"inertia"`` variant.
    c1, c2 : float or None
        Cognitive / social coefficients (None: the variant's standard values).
    v_max : float
        Velocity clamp as a fraction of the box width.
    """

    particles: int = 50
    variant: str = "constriction"
    w_start: float = 0.9
    w_end: float = 0.4
    c1: float | None = None
    c2: float | None = None
    v_max: float = 0.2

    def __post_init__(self) -> None:
        require_int("particles", self.particles, 2)
        if self.variant not in ("constriction", "inertia"):
            raise ConfigError(f"variant must be 'constriction' or 'inertia', got {self.variant!r}")
        require_nonnegative("w_start", self.w_start)
        require_nonnegative("w_end", self.w_end)
        for name in ("c1", "c2"):
            if getattr(self, name) is not None:
                require_nonnegative(name, getattr(self, name))
        require_in_range("v_max", self.v_max, 0.0, 1.0, low_open=True)

    def coefficients(self, progress: float) -> tuple[float, float, float]:
        """(w, c1, c2) at run *progress* ∈ [0, 1].

        Parameters
        ----------
        progress : float
            Fraction of the budget used.

        Returns
        -------
        (float, float, float)
            Inertia weight w, cognitive c1 and social c2 at that point of the run.
        """
        if self.variant == "constriction":
            chi = 0.7298
            c = chi * 2.05
            return chi, c if self.c1 is None else self.c1, c if self.c2 is None else self.c2
        w = self.w_start + (self.w_end - self.w_start) * min(max(progress, 0.0), 1.0)
        return w, 2.0 if self.c1 is None else self.c1, 2.0 if self.c2 is None else self.c2


@dataclass
class SwarmState:
    """Mutable swarm: positions, velocities, personal bests and their values."""

    X: np.ndarray
    V: np.ndarray
    P: np.ndarray
    fP: np.ndarray

    @property
    def gbest(self) -> int:
        """Index of the best personal best."""
        return int(np.argmin(self.fP))


def pso_step(s: SwarmState, run: Run, opts: PSOOptions, progress: float) -> None:
    """One PSO move-and-evaluate step of swarm *s* (in place), counted by *run*.

    Parameters
    ----------
    s : SwarmState
        The swarm (changed in place).
    run : Run
        The run.
    opts : PSOOptions
        Coefficients and velocity limit.
    progress : float
        Fraction of the budget used (for the inertia schedule).
    """
    p = run.problem
    rng = run.rng
    n, d = s.X.shape
    w, c1, c2 = opts.coefficients(progress)
    g = s.P[s.gbest]
    r1 = rng.random((n, d))
    r2 = rng.random((n, d))
    vmax = opts.v_max * (p.upper - p.lower)
    s.V = np.clip(w * s.V + c1 * r1 * (s.P - s.X) + c2 * r2 * (g - s.X), -vmax, vmax)
    X = s.X + s.V
    out = (p.lower > X) | (p.upper < X)
    s.V[out] = 0.0
    s.X = np.clip(X, p.lower, p.upper)
    m = run.batch(n)
    f = run.evaluate(s.X[:m])
    better = f < s.fP[:m]
    s.P[:m][better] = s.X[:m][better]
    s.fP[:m][better] = f[better]


def progress_of(run: Run) -> float:
    """Fraction of the budget (evaluations, else iterations) used so far.

    Parameters
    ----------
    run : Run
        The run.

    Returns
    -------
    float
        0 at the start, 1 when the budget is spent.
    """
    t = run.termination
    if t.max_evaluations is not None:
        return run.evaluations / t.max_evaluations
    return run.iterations / t.max_iterations if t.max_iterations else 0.0


def init_swarm(run: Run, n: int, v_max: float) -> SwarmState:
    """Uniform positions, uniform velocities in ±v_max·width, first evaluation.

    Parameters
    ----------
    run : Run
        The run.
    n : int
        Swarm size.
    v_max : float
        Velocity limit as a fraction of the box width.

    Returns
    -------
    SwarmState
        Positions, velocities and personal bests (the first evaluation), from which the
        global best is read.
    """
    p = run.problem
    X = run.uniform(run.batch(n))
    V = (run.rng.random(X.shape) * 2.0 - 1.0) * v_max * (p.upper - p.lower)
    f = run.evaluate(X)
    return SwarmState(X=X, V=V, P=X.copy(), fP=f.copy())


@register
class PSO(Optimizer):
    """Global-best particle swarm optimisation; see the module docstring."""

    name = "pso"
    Options = PSOOptions

    def _run(self, run: Run) -> None:
        s = init_swarm(run, self.options.particles, self.options.v_max)
        run.next_iteration()
        while not run.done():
            pso_step(s, run, self.options, progress_of(run))
            run.next_iteration()
