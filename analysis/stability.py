"""Stability of linear(ised) models: eigenvalues, damping, time scales, Lyapunov check.

:func:`stability` takes a state matrix (or a :class:`~.linearise.LinearisationResult`, a
``control.StateSpace``) and returns a :class:`StabilityResult` with, per eigenvalue
λ = σ + jω_d: natural frequency |λ|, damping ratio −σ/|λ|, time constant −1/σ, and the
verdict (``"stable"`` if every σ < −tol, ``"marginal"`` if the largest σ is within tol of
0, else ``"unstable"``).  The 2 % settling estimate is 4/|σ_max| (dominant pole).

:func:`lyapunov_check` solves AᵀP + PA = −Q (``scipy.linalg.solve_continuous_lyapunov``)
and reports whether P is symmetric positive definite — an independent certificate of
asymptotic stability for a Hurwitz A (it fails, correctly, for non-Hurwitz A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from dmeda_ctrl.errors import AnalysisError

__all__ = ["StabilityResult", "LyapunovResult", "stability", "lyapunov_check", "state_matrix"]


def state_matrix(model: Any) -> np.ndarray:
    """The A matrix of *model*: an array, a LinearisationResult or a control.StateSpace."""
    A = getattr(model, "A", model)
    try:
        A = np.asarray(A, dtype=float)
    except (TypeError, ValueError):
        raise AnalysisError(f"cannot read a state matrix from {type(model).__name__}") from None
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise AnalysisError(f"state matrix must be square, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise AnalysisError("state matrix contains NaN or infinite entries")
    return A


@dataclass(frozen=True)
class LyapunovResult:
    """Solution of AᵀP + PA = −Q.

    Attributes
    ----------
    P : numpy.ndarray
        The solution (None if the equation is singular).
    min_eigenvalue : float
        Smallest eigenvalue of sym(P) (NaN without a solution).
    certified : bool
        True when P is symmetric positive definite: V(x) = xᵀPx is a Lyapunov function.
    residual : float
        Backward error ‖AᵀP + PA + Q‖ / (2‖A‖‖P‖ + ‖Q‖) (certified only below 1e-8).
    """

    P: np.ndarray | None
    min_eigenvalue: float
    certified: bool
    residual: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (without P)."""
        return {
            "min_eigenvalue_P": self.min_eigenvalue,
            "certified": self.certified,
            "residual": self.residual,
        }


def lyapunov_check(A: Any, Q: np.ndarray | None = None) -> LyapunovResult:
    """Try to certify stability of ẋ = Ax with a quadratic Lyapunov function."""
    A = state_matrix(A)
    n = A.shape[0]
    Q = np.eye(n) if Q is None else np.asarray(Q, dtype=float)
    if Q.shape != (n, n):
        raise AnalysisError(f"Q must be {n}x{n}, got {Q.shape}")
    try:
        P = scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
    except (np.linalg.LinAlgError, ValueError):
        return LyapunovResult(P=None, min_eigenvalue=math.nan, certified=False, residual=math.inf)
    if not np.all(np.isfinite(P)):
        return LyapunovResult(P=None, min_eigenvalue=math.nan, certified=False, residual=math.inf)
    # backward error: residual relative to the size of the terms (robust to ill-conditioned A)
    scale = 2.0 * np.linalg.norm(A) * np.linalg.norm(P) + np.linalg.norm(Q)
    res = float(np.linalg.norm(A.T @ P + P @ A + Q) / max(scale, 1e-300))
    sym = 0.5 * (P + P.T)
    lam = float(np.linalg.eigvalsh(sym).min()) if n else math.inf
    return LyapunovResult(P=P, min_eigenvalue=lam, certified=bool(lam > 0 and res < 1e-8), residual=res)


@dataclass(frozen=True)
class StabilityResult:
    """Modal stability summary of a linear model.

    Attributes
    ----------
    eigenvalues : numpy.ndarray
        Sorted by decreasing real part (slowest / least stable first).
    natural_frequencies, damping_ratios, time_constants : numpy.ndarray
        Per eigenvalue: |λ| [rad/s], −Re λ/|λ| (1 for λ = 0 by convention: none), −1/Re λ [s]
        (inf for Re λ = 0, negative for unstable modes).
    verdict : str
        ``"stable"``, ``"marginal"`` or ``"unstable"``.
    spectral_abscissa : float
        max Re λ.
    settling_time_2pct : float
        4/|max Re λ| [s] for a stable model (inf otherwise).
    min_damping : float
        Smallest damping ratio among the oscillatory modes (1.0 if there are none).
    lyapunov : LyapunovResult or None
        Lyapunov certificate (when requested).
    state_names : tuple of str
        Names of the states (for reporting).
    """

    eigenvalues: np.ndarray
    natural_frequencies: np.ndarray
    damping_ratios: np.ndarray
    time_constants: np.ndarray
    verdict: str
    spectral_abscissa: float
    settling_time_2pct: float
    min_damping: float
    lyapunov: LyapunovResult | None = None
    state_names: tuple[str, ...] = ()

    @property
    def stable(self) -> bool:
        """True for an asymptotically stable model."""
        return self.verdict == "stable"

    def modes(self) -> list[dict[str, float]]:
        """One row per eigenvalue (for tables)."""
        return [
            {
                "real": float(l.real),
                "imag": float(l.imag),
                "natural_frequency_rad_s": float(w),
                "damping": float(z),
                "time_constant_s": float(t),
            }
            for l, w, z, t in zip(
                self.eigenvalues, self.natural_frequencies, self.damping_ratios, self.time_constants
            )
        ]

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form."""
        out = {
            "stable": self.stable,
            "verdict": self.verdict,
            "poles": [[float(l.real), float(l.imag)] for l in self.eigenvalues],
            "damping": self.damping_ratios,
            "natural_frequencies_rad_s": self.natural_frequencies,
            "time_constants_s": self.time_constants,
            "spectral_abscissa": self.spectral_abscissa,
            "settling_time_2pct_s": self.settling_time_2pct,
            "min_damping": self.min_damping,
        }
        if self.lyapunov is not None:
            out["lyapunov"] = self.lyapunov.to_dict()
        return out


def stability(model: Any, tol: float = 1e-9, lyapunov: bool = True) -> StabilityResult:
    """Eigenvalue stability analysis of a linear model.

    Parameters
    ----------
    model : array, LinearisationResult or control.StateSpace
        Source of the state matrix A.
    tol : float
        Eigenvalues with |Re λ| <= tol·max(1, ‖A‖) count as on the imaginary axis.
    lyapunov : bool
        Also compute the Lyapunov certificate (:func:`lyapunov_check`).
    """
    A = state_matrix(model)
    if A.shape[0] == 0:
        raise AnalysisError("empty model: no states to analyse")
    ev = np.linalg.eigvals(A)
    ev = ev[np.lexsort((ev.imag, -ev.real))]
    mag = np.abs(ev)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(mag > 0, -ev.real / np.where(mag > 0, mag, 1.0), 1.0)
        tc = np.where(ev.real != 0, -1.0 / np.where(ev.real != 0, ev.real, 1.0), np.inf)
    scale = tol * max(1.0, float(np.linalg.norm(A, 2)))
    sa = float(ev.real.max())
    if sa < -scale:
        verdict = "stable"
    elif sa <= scale:
        verdict = "marginal"
    else:
        verdict = "unstable"
    osc = np.abs(ev.imag) > scale
    min_damping = float(zeta[osc].min()) if np.any(osc) else 1.0
    settle = 4.0 / abs(sa) if verdict == "stable" else math.inf
    if not lyapunov:
        lyap = None
    elif verdict == "stable":
        lyap = lyapunov_check(A)
    else:  # no quadratic Lyapunov function exists for a non-Hurwitz A
        lyap = LyapunovResult(P=None, min_eigenvalue=math.nan, certified=False, residual=math.inf)
    names = tuple(getattr(model, "state_names", ()) or ())
    return StabilityResult(
        eigenvalues=ev,
        natural_frequencies=mag,
        damping_ratios=zeta,
        time_constants=tc,
        verdict=verdict,
        spectral_abscissa=sa,
        settling_time_2pct=settle,
        min_damping=min_damping,
        lyapunov=lyap,
        state_names=names,
    )
