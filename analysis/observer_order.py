"""The result type of the observer study and the analysis of an ESO of any order.

:class:`ObserverAnalysis` holds the numbers of one gain choice (poles, disturbance
bandwidth, noise gains, square-wave error, discrete check). :func:`analyse_design`
computes them for an :class:`~dmeda_ctrl.models.eso.ESODesign` of order n = ρ + 1 from
``Δ(s) = s^n + β1 s^(n−1) + … + βn``: disturbance estimate ``z_n/f = βn/Δ``, noise
``z_n/y = βn s^ρ/Δ`` (H2 norm from the controllability Gramian, peak by a refined
frequency search), the exact square-wave error (:func:`.square_wave.square_wave_error_eso`)
and the forward-Euler discretisation. :func:`.observer.analyse_observer` uses the closed
forms of order 2 instead and this for higher orders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.models.discrete import schur_stable
from dmeda_ctrl.models.eso import ESODesign
from dmeda_ctrl.options import require_positive

from .square_wave import SquareWaveError, square_wave_error_eso

__all__ = ["ObserverAnalysis", "analyse_design", "forward_euler_check"]


@dataclass(frozen=True)
class ObserverAnalysis:
    """Linear analysis of one ESO gain choice (one channel; both channels are identical).

    Attributes
    ----------
    gains : ESOGains
        The gains analysed.
    beta1, beta2 : float
        Gains of the linear model (β2 is the linear-zone β2·δ^(α−1) for the fal ESO).
    poles : numpy.ndarray
        Roots of s² + β1 s + β2 (sorted, slowest last).
    stable : bool
        Continuous-time verdict (all poles in the open left half plane); with a
        ``sample_time`` also the forward-Euler discrete observer's verdict.
    natural_frequency, damping : float
        ω_n = √β2 [rad/s], ζ = β1/(2√β2).
    disturbance_bandwidth_rad_s : float
        −3 dB frequency of z2/x_t from ``control.bandwidth``.
    disturbance_bandwidth_analytic_rad_s : float
        The closed form (cross-check).
    slowest_time_constant_s : float
        −1/Re(slowest pole): how long the estimate lags a disturbance change.
    settling_time_2pct_s : float
        2 % settling time of the z2 step response (``control.step_info``).
    noise_gain_peak : float
        ‖β2 s/Δ‖∞ = β2/β1 [1/s]: worst-case amplification of measured-velocity noise into z2.
    noise_gain_peak_frequency_rad_s : float
        Frequency of that peak (√β2).
    noise_gain_h2 : float
        ‖β2 s/Δ‖₂ = β2/√(2β1): RMS of z2 per unit-intensity white velocity noise.
    square_wave : SquareWaveError
        Exact linear square-wave estimation error (the Fig. 10 test).
    sample_time : float or None
        Sample time of the discrete check (forward Euler), if requested.
    discrete_pole_radius : float or None
        Largest |z| of I + T·A_eso (< 1 is stable).
    order : int
        Observer order n (2 for :class:`ESOGains`).
    beta : tuple of float
        The n linear-zone gains (β1, β2 are their first two).
    design : ESODesign or None
        The design analysed, when one was given.
    """

    gains: ESOGains | None
    beta1: float
    beta2: float
    poles: np.ndarray
    stable: bool
    natural_frequency: float
    damping: float
    disturbance_bandwidth_rad_s: float
    disturbance_bandwidth_analytic_rad_s: float
    slowest_time_constant_s: float
    settling_time_2pct_s: float
    noise_gain_peak: float
    noise_gain_peak_frequency_rad_s: float
    noise_gain_h2: float
    square_wave: SquareWaveError
    sample_time: float | None = None
    discrete_pole_radius: float | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    stable_continuous: bool = True
    order: int = 2
    beta: tuple[float, ...] = ()
    design: ESODesign | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON form used by ``dmeda analyse observer``.

        Returns
        -------
        dict
            For a design of order n > 2 ``beta1``/``beta2`` are its first two gains and
            ``beta`` lists all of them.
        """
        alpha: Any
        if self.gains is not None:
            b1, b2, alpha, delta = self.gains.beta1, self.gains.beta2, self.gains.alpha, self.gains.delta
        else:
            d = self.design
            b1, b2 = (d.beta[0], d.beta[1]) if d is not None else (self.beta1, self.beta2)
            alpha = list(d.alpha) if d is not None else 1.0
            delta = d.delta if d is not None else math.nan
        return {
            "order": self.order,
            "beta": list(self.beta or (self.beta1, self.beta2)),
            "beta1": b1,
            "beta2": b2,
            "alpha": alpha,
            "delta": delta,
            "linear_zone_beta2": self.beta2,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "stable": self.stable,
            "stable_continuous": self.stable_continuous,
            "natural_frequency_rad_s": self.natural_frequency,
            "damping": self.damping,
            "disturbance_bandwidth_rad_s": self.disturbance_bandwidth_rad_s,
            "disturbance_bandwidth_analytic_rad_s": self.disturbance_bandwidth_analytic_rad_s,
            "slowest_time_constant_s": self.slowest_time_constant_s,
            "settling_time_2pct_s": self.settling_time_2pct_s,
            "noise_gain_peak": self.noise_gain_peak,
            "noise_gain_peak_frequency_rad_s": self.noise_gain_peak_frequency_rad_s,
            "noise_gain_h2": self.noise_gain_h2,
            "square_wave_error_max_linear": self.square_wave.max_outside_windows,
            "square_wave_error_rms_linear": self.square_wave.rms,
            "sample_time": self.sample_time,
            "discrete_pole_radius": self.discrete_pole_radius,
            "notes": list(self.notes),
        }


def _h2_norm(sys: Any) -> float:
    """H2 norm of a stable, strictly proper SISO system (controllability Gramian)."""
    import control

    ss = control.ss(sys)
    A, B, C = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C))
    gram = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    return float(math.sqrt(max(float((C @ gram @ C.T).item()), 0.0)))


def forward_euler_check(a: np.ndarray, sample_time: float) -> tuple[float, str | None]:
    """The forward-Euler ESO ``I + T A``: its largest pole modulus and, if unstable, the note.

    The verdict is the exact Schur–Cohn test (:func:`~dmeda_ctrl.models.discrete.schur_stable`):
    the eigenvalues' moduli round to either side of 1 near ``|z| = 1``.

    Parameters
    ----------
    a : ndarray (n, n)
        The continuous observer's error matrix.
    sample_time : float
        T [s], positive.

    Returns
    -------
    (float, str or None)
        The largest ``|z|`` (reported), and the note of an unstable observer or None.
    """
    ts = require_positive("sample_time", sample_time)
    ad = np.eye(a.shape[0]) + ts * np.asarray(a, dtype=float)
    radius = float(np.abs(np.linalg.eigvals(ad)).max())
    if schur_stable(ad):
        return radius, None
    return radius, f"forward-Euler ESO with T={ts:g} s is unstable (|z|max={radius:.4g})"


def analyse_design(
    design: ESODesign, sample_time: float | None = None, square_wave: Any = None
) -> ObserverAnalysis:
    """Analyse an ESO design of any order from its (linear-zone) gains.

    Parameters
    ----------
    design : ESODesign
        The observer (:func:`dmeda_ctrl.models.eso.design_eso`).
    sample_time : float, optional
        Also check the forward-Euler discretisation.
    square_wave : SquareWaveSpec, optional
        Square-wave test (default: ``SquareWaveSpec()``, the Fig. 10 test).

    Returns
    -------
    ObserverAnalysis
        ``gains`` is None; ``order``, ``beta`` and ``design`` describe the observer. For
        order 2 the numbers equal the closed forms of :func:`.observer.analyse_observer`.
    """
    import control

    from .loops import peak_gain

    beta = tuple(float(b) for b in design.linear_zone_beta)
    n, rho = design.order, design.relative_degree
    den = [1.0, *beta]
    poles = np.roots(den).astype(complex)
    poles = poles[np.argsort(-np.abs(poles.real))]
    stable = stable_continuous = bool(np.all(poles.real < 0))
    notes = (
        []
        if design.is_linear
        else [f"fal ESO (alpha={list(design.alpha)}, delta={design.delta}): linear-zone gains"]
    )
    gd = control.tf([beta[-1]], den)
    gn = control.tf([beta[-1]] + [0.0] * rho, den)
    scale = float(np.abs(poles).max())
    peak, w_peak = peak_gain(gn, np.logspace(math.log10(scale) - 4, math.log10(scale) + 3, 2000))
    analytic = math.nan
    if design.bandwidth is not None and design.is_linear:  # βn/(s + ω)^n: |G| = (1 + (w/ω)²)^(−n/2)
        analytic = design.bandwidth * math.sqrt(10.0 ** (3.0 / (10.0 * n)) - 1.0)
    radius = None
    if sample_time is not None:
        radius, unstable = forward_euler_check(design.matrices()[0], sample_time)
        if unstable:
            stable = False
            notes.append(unstable)
    slow = float(np.max(poles.real))
    return ObserverAnalysis(
        gains=None,
        beta1=beta[0],
        beta2=beta[1],
        poles=poles,
        stable=stable,
        natural_frequency=float(beta[-1] ** (1.0 / n)),
        damping=float(np.min(-poles.real / np.abs(poles))),
        disturbance_bandwidth_rad_s=float(control.bandwidth(gd)),
        disturbance_bandwidth_analytic_rad_s=analytic,
        slowest_time_constant_s=-1.0 / slow if slow < 0 else math.inf,
        settling_time_2pct_s=float(control.step_info(gd, SettlingTimeThreshold=0.02)["SettlingTime"]),
        noise_gain_peak=peak,
        noise_gain_peak_frequency_rad_s=w_peak,
        noise_gain_h2=_h2_norm(gn),
        square_wave=square_wave_error_eso(beta, square_wave),
        sample_time=sample_time,
        discrete_pole_radius=radius,
        notes=tuple(notes),
        stable_continuous=stable_continuous,
        order=n,
        beta=beta,
        design=design,
    )
