"""Stability of linear(ised) models: eigenvalues, damping, time scales, Lyapunov check, margins.

:func:`stability` takes a state matrix (or a :class:`~.linearisation_result.LinearisationResult`, a
``control.StateSpace`` such as :func:`~.linearisation.linearise` returns) and returns a :class:`StabilityResult` with, per eigenvalue
λ = σ + jω_d: natural frequency |λ|, damping ratio −σ/|λ|, time constant −1/σ, and the
verdict (``"stable"`` if every σ < −tol, ``"marginal"`` if the largest σ is within tol of
0, else ``"unstable"``).  The 2 % settling estimate is 4/|σ_max| (dominant pole).

:func:`lyapunov_check` solves AᵀP + PA = −Q (``scipy.linalg.solve_continuous_lyapunov``)
and reports whether P is symmetric positive definite — an independent certificate of
asymptotic stability for a Hurwitz A (it fails, correctly, for non-Hurwitz A).

:func:`stability_margins` reads the classical margins of any SISO loop transfer function
L (a ``control.StateSpace`` or ``TransferFunction``, negative feedback ``u = −L e``): gain
and phase margin, crossovers, the delay margin PM/ω_gc, the stability margin 1/Ms and the
number of open-loop right-half-plane poles (with a tolerance relative to the pole scale, so
a numerically split double integrator at ±1e-9 is not counted).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from dmeda_ctrl.errors import AnalysisError

# moved to stability_analysis_margins; they stay importable from here
from .stability_analysis_margins import GAIN_MARGIN_INFINITE as GAIN_MARGIN_INFINITE
from .stability_analysis_margins import MARGIN_EPSW as MARGIN_EPSW
from .stability_analysis_margins import MarginResult as MarginResult
from .stability_analysis_margins import _siso
from .stability_analysis_margins import delay_margin as delay_margin
from .stability_analysis_margins import finite_gain_margin as finite_gain_margin
from .stability_analysis_margins import gain_margin_json as gain_margin_json
from .stability_analysis_margins import rhp_pole_count as rhp_pole_count

__all__ = [
    "StabilityResult",
    "LyapunovResult",
    "stability",
    "lyapunov_check",
    "state_matrix",
    "stability_margins",
    "stability_reason",
]


def state_matrix(model: Any) -> np.ndarray:
    """The A matrix of *model*: an array, a LinearisationResult or a control.StateSpace.

    Parameters
    ----------
    model : array_like, LinearisationResult or control.StateSpace
        Source of A.

    Returns
    -------
    ndarray
        The square, finite state matrix.
    """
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
        """Plain-dict form (without P).

        Returns
        -------
        dict
            Whether the certificate holds, the smallest eigenvalue of P and the residual.
        """
        return {
            "min_eigenvalue_P": self.min_eigenvalue,
            "certified": self.certified,
            "residual": self.residual,
        }


def lyapunov_check(A: Any, Q: np.ndarray | None = None) -> LyapunovResult:
    """Try to certify stability of ẋ = Ax with a quadratic Lyapunov function.

    Parameters
    ----------
    A : array_like or model
        State matrix (or a model it is read from, :func:`state_matrix`).
    Q : ndarray, optional
        Positive-definite right-hand side (default I).

    Returns
    -------
    LyapunovResult
        P solving AᵀP + PA = −Q and whether it certifies stability (P positive definite,
        small residual).

    See Also
    --------
    stability : Eigenvalue analysis, with this certificate.
    """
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

    See Also
    --------
    stability : Builds it.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> result = dc.stability([[0.0, 1.0], [-4.0, -0.5]])
    >>> mode = result.modes()[0]
    >>> round(mode["damping"], 3), round(mode["time_constant_s"], 3)     # 1 / |Re λ| = 4 s
    (0.125, 4.0)
    >>> result.lyapunov.certified
    True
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
        """One row per eigenvalue (for tables).

        Returns
        -------
        list of dict
            Eigenvalue, natural frequency, damping ratio and time constant of each mode.
        """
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
        """Plain-dict form.

        Returns
        -------
        dict
            The eigenvalues and their numbers, the verdict and the Lyapunov certificate
            (JSON-ready).
        """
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

    Returns
    -------
    StabilityResult
        With the state names of a named model (``state_names`` or python-control's
        ``state_labels``).

    See Also
    --------
    stability_margins : Gain, phase and delay margins of a loop.
    dmeda_ctrl.analysis.linearisation.linearise : A model's state-space form.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> result = dc.stability([[0.0, 1.0], [-4.0, -0.5]])     # a damped oscillator
    >>> result.verdict, round(result.min_damping, 3)
    ('stable', 0.125)
    >>> result.natural_frequencies.round(6).tolist()          # √(k/m) = 2 rad/s
    [2.0, 2.0]
    >>> dc.stability([[0.0, 1.0], [4.0, 0.0]]).verdict
    'unstable'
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
    min_damping = float(zeta[osc].min()) + 0.0 if np.any(osc) else 1.0  # + 0.0: no "-0" for poles on the axis
    settle = 4.0 / abs(sa) if verdict == "stable" else math.inf
    if not lyapunov:
        lyap = None
    elif verdict == "stable":
        lyap = lyapunov_check(A)
    else:  # no quadratic Lyapunov function exists for a non-Hurwitz A
        lyap = LyapunovResult(P=None, min_eigenvalue=math.nan, certified=False, residual=math.inf)
    names = tuple(getattr(model, "state_names", ()) or getattr(model, "state_labels", ()) or ())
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


#: A state "is fed back" unless its column of A is zero to this relative size.
_FEEDBACK_TOL = 1e-12


def _dominant_state(vec: np.ndarray, names: tuple[str, ...]) -> int:
    return int(np.argmax(np.abs(vec))) if len(names) else 0


def stability_reason(A: Any, result: StabilityResult) -> str:
    """One line saying why *result* has its verdict.

    Stable: the slowest pole and its time constant. Marginal or unstable: every pole on the axis or to its right,
    each with the state its eigenvector lives on (largest component) and ``(not fed back)``
    when nothing in the loop depends on that state (its column of A is zero): an
    uncontrolled integrator such as a motor angle that is not measured.

    Parameters
    ----------
    A : array_like
        The closed-loop state matrix.
    result : StabilityResult
        Its :func:`~.stability_analysis.stability` (with state names).

    Returns
    -------
    str
        For example ``"stable: slowest pole -1±3j (time constant 1 s)"``.
    """
    A = np.asarray(A, dtype=float)
    names = result.state_names or tuple(f"x{i}" for i in range(A.shape[0]))
    ev, vecs = np.linalg.eig(A)
    scale = 1e-9 * max(1.0, float(np.linalg.norm(A, 2)))

    def where(lam: complex) -> str:
        k = int(np.argmin(np.abs(ev - lam)))
        j = _dominant_state(vecs[:, k], names)
        col = np.abs(A[:, j]).max(initial=0.0)
        free = col <= _FEEDBACK_TOL * max(1.0, float(np.abs(A).max(initial=0.0)))
        if abs(lam) <= scale:
            pole = "0"
        elif abs(lam.imag) > scale:
            pole = f"{lam.real:.4g}±{abs(lam.imag):.4g}j"
        else:
            pole = f"{lam.real:.4g}"
        return f"pole {pole} from {names[j]}" + (" (not fed back)" if free else "")

    if result.verdict == "stable":
        slow = result.eigenvalues[0]
        pole = where(slow).split(" from ")[0]  # a stable mode has no one state to blame
        return f"stable: slowest {pole} (time constant {-1.0 / slow.real:.4g} s)"
    bad = [lam for lam in result.eigenvalues if lam.real > -scale and lam.imag >= -scale]
    label = "marginally stable" if result.verdict == "marginal" else "unstable"
    return f"{label}: " + "; ".join(where(lam) for lam in bad)


def stability_margins(
    loop: Any, input: str | int | None = None, output: str | int | None = None, epsw: float = MARGIN_EPSW
) -> MarginResult:
    """Gain, phase, delay and stability margins of a SISO loop transfer function.

    Parameters
    ----------
    loop : control.StateSpace or control.TransferFunction
        Loop transfer function L (negative-feedback convention: the loop closes as
        ``L/(1 + L)``). A MIMO system is reduced to the channel ``(output, input)``.
    input, output : str or int, optional
        Channel of a MIMO *loop* (names as in ``input_labels``/``output_labels``).
    epsw : float
        Frequencies below this [rad/s] count as static gain (see :data:`~.stability_analysis_margins.MARGIN_EPSW`).

    Returns
    -------
    MarginResult
        The margins with their crossover frequencies, the delay and stability (``1/‖S‖∞``)
        margins, and whether the closed loop ``L/(1 + L)`` is stable (from its poles, not
        from the margins).

    Raises
    ------
    AnalysisError
        Not a python-control system, or an unknown / ambiguous channel.

    See Also
    --------
    stability : Eigenvalues of the closed loop.
    dmeda_ctrl.analysis.loops.loop_analysis : The robot's loops cut one channel at a time.

    Examples
    --------
    >>> import control as ct
    >>> import dmeda_ctrl as dc
    >>> margins = dc.stability_margins(ct.tf([10.0], [1.0, 2.0, 0.0]))    # L = 10 / (s (s + 2))
    >>> print(f"PM {margins.phase_margin_deg:.1f} deg at {margins.gain_crossover_rad_s:.2f} rad/s, "
    ...       f"delay margin {margins.delay_margin_s:.3f} s")
    PM 34.9 deg at 2.86 rad/s, delay margin 0.213 s
    >>> margins.gain_margin, margins.closed_loop_stable                   # phase never reaches -180
    (inf, True)
    """
    import control

    siso, iname, oname = _siso(loop, input, output)
    gm, pm, sm, wpc, wgc, _wms = control.stability_margins(siso, epsw=epsw)
    ss = control.ss(siso)
    closed = control.feedback(ss, 1)
    cl_poles = np.linalg.eigvals(closed.A) if closed.A.size else np.zeros(0)
    scale = max(1.0, float(np.abs(cl_poles).max(initial=0.0)))
    if math.isinf(finite_gain_margin(gm)):
        gm, wpc = math.inf, math.nan  # no genuine phase crossover
    return MarginResult(
        gain_margin=gm,
        phase_margin_deg=float(pm),
        gain_crossover_rad_s=float(wgc),
        phase_crossover_rad_s=float(wpc),
        delay_margin_s=delay_margin(siso, epsw),
        stability_margin=float(sm),
        open_loop_rhp_poles=rhp_pole_count(np.linalg.eigvals(ss.A) if ss.A.size else [], None),
        closed_loop_stable=bool(
            rhp_pole_count(cl_poles, scale, rtol=1e-9) == 0 and np.all(cl_poles.real < 0)
        ),
        input=str(iname),
        output=str(oname),
        closed_loop_reason=_closed_reason(loop, closed.A),
    )


def _closed_reason(loop: Any, A: np.ndarray) -> str:
    """:func:`stability_reason` of the closed loop with the loop's state names (python-control
    drops them on indexing and feedback; the states are the same, in the same order)."""
    if A.size == 0:
        return ""
    st = stability(A, lyapunov=False)
    labels = tuple(getattr(loop, "state_labels", ()) or ())
    if len(labels) == A.shape[0]:
        st = dataclasses.replace(st, state_names=labels)
    return stability_reason(A, st)
