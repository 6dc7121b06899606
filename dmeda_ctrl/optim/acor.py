"""ACO_R — ant colony optimisation for continuous domains (Socha & Dorigo, EJOR 185, 2008).

The pheromone is a *solution archive* of the k best solutions found, ranked by objective
value.  Archive solution l (rank 1 = best) has the Gaussian-kernel weight

    ω_l = exp(−(l − 1)² / (2 q² k²)) / (q k √(2π)),

an ant picks a guide l with probability ω_l / Σω, and samples each coordinate i from
N(s_l^i, σ_l^i) with σ_l^i = ξ Σ_e |s_e^i − s_l^i| / (k − 1) (ξ plays the role of the
evaporation rate).  The new solutions are merged into the archive and the worst are
dropped.  This is the axis-aligned ACO_R; Socha & Dorigo's defaults for unimodal
functions are q = 1e-4, ξ = 0.85, k = 50.

In this toolbox ACO_R is the **continuous "IACO" baseline** of the paper's Table 1 /
Fig. 7: the paper's IACO is an improved *grid* ant colony, whose continuous-domain
counterpart is ACO_R (the same archive-as-pheromone idea without DE and without the
MMAS-style bounds of DE-MMACO); ``optimizer("iaco")`` is an alias of ``"acor"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.options import require_positive

from .base import Optimizer, Run, reflect_into_bounds, register, require_int

__all__ = ["ACOR", "ACOROptions", "kernel_weights"]


def kernel_weights(k: int, q: float) -> np.ndarray:
    """ACO_R rank weights ω_l, l = 1..k, normalised to sum 1.

    Parameters
    ----------
    k : int
        Archive size.
    q : float
        Locality of the search (small: weight on the best solutions).

    Returns
    -------
    ndarray
        Shape (k,).
    """
    ranks = np.arange(k, dtype=float)
    w = np.exp(-(ranks**2) / (2.0 * (q * k) ** 2))
    if not np.isfinite(w).all() or w.sum() <= 0.0:  # q tiny: all mass on the best
        w = np.zeros(k)
        w[0] = 1.0
    return w / w.sum()


@dataclass(frozen=True)
class ACOROptions:
    """Options of :class:`ACOR`.

    Parameters
    ----------
    archive : int
        Archive size k.
    ants : int
        New solutions per iteration m.
    q : float
        Locality of the rank kernel (small = greedy).
    xi : float
        Width factor ξ of the sampling Gaussians.
    """

    archive: int = 50
    ants: int = 50
    q: float = 1e-4
    xi: float = 0.85

    def __post_init__(self) -> None:
        require_int("archive", self.archive, 2)
        require_int("ants", self.ants, 1)
        require_positive("q", self.q)
        require_positive("xi", self.xi)


@register
class ACOR(Optimizer):
    """ACO_R of Socha & Dorigo (2008); see the module docstring."""

    name = "acor"
    Options = ACOROptions

    def _run(self, run: Run) -> None:
        o = self.options
        p = run.problem
        rng = run.rng
        S = run.uniform(run.batch(o.archive))
        f = run.evaluate(S)
        run.next_iteration()
        order = np.argsort(f, kind="stable")
        S, f = S[order], f[order]
        w = kernel_weights(S.shape[0], o.q)
        while not run.done():
            k = S.shape[0]
            if w.size != k:
                w = kernel_weights(k, o.q)
            m = run.batch(o.ants)
            guide = rng.choice(k, size=m, p=w)
            # sigma_l^i = xi * mean_e |s_e^i - s_l^i| over the other k-1 members
            sigma = o.xi * np.abs(S[None, :, :] - S[guide][:, None, :]).sum(axis=1) / max(k - 1, 1)
            X = S[guide] + sigma * rng.standard_normal((m, p.dim))
            X = reflect_into_bounds(X, p.lower, p.upper)
            fx = run.evaluate(X)
            run.next_iteration()
            S = np.vstack([S, X])
            f = np.concatenate([f, fx])
            order = np.argsort(f, kind="stable")[: o.archive]
            S, f = S[order], f[order]
