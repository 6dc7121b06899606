"""Margins of a discrete loop: python-control on the bilinear image, and an own root finding.

Helpers of :mod:`.sampled_loop`: :func:`zoh_matrices` (the hold), :func:`w_plane` (the exact
bilinear image ``w = (2/T)(z − 1)/(z + 1)`` of a discrete StateSpace: ``L_w(jν) = L(e^(jωT))``
with ``ν = (2/T) tan(ωT/2)``), :func:`discrete_margins` (python-control's margins of that image,
frequencies mapped back) and :func:`unit_circle_margins` (root finding on a frequency response:
the independent check).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from dmeda_ctrl.errors import AnalysisError

from .stability_analysis_margins import MARGIN_EPSW, finite_gain_margin

__all__ = ["zoh_matrices", "w_plane", "discrete_margins", "unit_circle_margins"]


def zoh_matrices(A: Any, B: Any, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``Φ = e^(AT)``, ``Γ = ∫_0^T e^(As) ds B`` (one expm).

    Parameters
    ----------
    A, B : array_like
        Continuous state and input matrices.
    period : float
        T [s].

    Returns
    -------
    (ndarray, ndarray)
        ``(Φ, Γ)``: Φ of the shape of *A*, Γ of the shape of *B*.
    """
    A, B = np.atleast_2d(np.asarray(A, dtype=float)), np.atleast_2d(np.asarray(B, dtype=float))
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * period, B * period
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def w_plane(L: Any) -> Any:
    """The continuous system ``L_w`` with ``L_w(jν) = L(e^(jωT))``, ``ν = (2/T) tan(ωT/2)``.

    Parameters
    ----------
    L : control.StateSpace
        Discrete (``dt = T > 0``), without a pole at z = −1.

    Returns
    -------
    control.StateSpace
        ``A_w = α(I − 2M)``, ``B_w = M B``, ``C_w = 2α C M``, ``D_w = D − C M B`` with
        ``M = (I + A)⁻¹``, ``α = 2/T``.

    Raises
    ------
    AnalysisError
        A pole at z = −1 (the bilinear image is at infinity).
    """
    import control

    T = float(L.dt)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    n, a = A.shape[0], 2.0 / T
    I = np.eye(n)
    if np.linalg.cond(I + A) > 1e12:
        raise AnalysisError("the sampled loop has a pole at z = -1 (Nyquist): no margins")
    M = np.linalg.inv(I + A)
    return control.ss(a * (I - 2.0 * M), M @ B, 2.0 * a * C @ M, D - C @ M @ B)


def discrete_margins(L: Any) -> tuple[float, float, float, float, float]:
    """python-control's margins of a discrete *L* on its bilinear image (:func:`w_plane`).

    Parameters
    ----------
    L : control.StateSpace
        SISO, ``dt = T > 0``, negative-feedback loop transfer function.

    Returns
    -------
    (float, float, float, float, float)
        Gain margin (inf above :data:`~.stability_analysis_margins.GAIN_MARGIN_INFINITE`; a phase crossover at
        the Nyquist frequency, where ``L(−1) < 0``, counts), phase margin [deg], phase and
        gain crossovers [rad/s] (NaN if absent) and the delay margin [s] (the minimum of
        PM/ω over every gain crossover).
    """
    import control

    T = float(L.dt)
    Lw = w_plane(L)
    epsw = 2.0 / T * math.tan(min(MARGIN_EPSW * T / 2.0, 1.5))

    def unwarp(nu: Any) -> np.ndarray:
        return 2.0 / T * np.arctan(np.asarray(nu, dtype=float) * T / 2.0)

    gm, pm, _sm, wpc, wgc, _ = control.stability_margins(Lw, epsw=epsw)
    _g, pms, _s, _w, wgcs, _ = control.stability_margins(Lw, epsw=epsw, returnall=True)
    delay = math.inf
    for p, w in zip(np.atleast_1d(pms), unwarp(np.atleast_1d(wgcs))):
        if np.isfinite(p) and np.isfinite(w) and w > 0:
            delay = min(delay, math.radians(p % 360.0) / w)
    gm = finite_gain_margin(gm)
    wpc = math.nan if math.isinf(gm) else float(unwarp(wpc))
    # the Nyquist frequency maps to nu = inf, where the bilinear image finds no crossing:
    # L(-1) is real, and a negative L(-1) is a phase crossover at pi/T
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    at_nyquist = (
        float((C @ np.linalg.solve(-np.eye(A.shape[0]) - A, B) + D)[0, 0]) if A.size else float(D[0, 0])
    )
    if at_nyquist < 0:
        g = finite_gain_margin(1.0 / abs(at_nyquist))
        if math.isfinite(g) and (math.isinf(gm) or abs(math.log(g)) < abs(math.log(gm))):
            gm, wpc = g, math.pi / T
    return gm, float(pm), wpc, float(unwarp(wgc)) if np.isfinite(wgc) else math.nan, float(delay)


def unit_circle_margins(
    response: Callable[[np.ndarray], np.ndarray], period: float, n: int = 20000
) -> tuple[float, float]:
    """Phase margin [deg] and gain crossover [rad/s] from a frequency response, by root finding.

    The independent check of the margins: ``|L(e^(jωT))| = 1`` bracketed on a log grid from
    :data:`~.stability_analysis_margins.MARGIN_EPSW` to π/T and solved by Brent's method; the phase margin is
    python-control's definition (``arg L mod 360 − 180``, the crossover of smallest |PM|).

    Parameters
    ----------
    response : callable
        ``response(omega) -> L`` (e.g. :meth:`SampledLoop.response`).
    period : float
        T [s].
    n : int
        Grid points.

    Returns
    -------
    (float, float)
        ``(inf, nan)`` without a gain crossover.
    """
    hi = math.pi / period
    grid = np.logspace(math.log10(MARGIN_EPSW), math.log10(hi), n)
    grid[-1] = hi

    def mod(w: float) -> float:
        return float(abs(response(np.array([w]))[0]) - 1.0)

    f = np.abs(response(grid)) - 1.0
    best = (math.inf, math.nan)
    for i in np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:])):
        w = brentq(mod, grid[i], grid[i + 1], xtol=1e-14 * grid[i], rtol=4 * np.finfo(float).eps)
        pm = float(np.remainder(np.angle(response(np.array([w]))[0], deg=True), 360.0) - 180.0)
        if abs(pm) < abs(best[0]):
            best = (pm, float(w))
    return best
