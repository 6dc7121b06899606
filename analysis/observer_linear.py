"""Second-order ESO in closed form: its gains, transfer functions and analysis.

Split from :mod:`dmeda_ctrl.analysis.observer` (which re-exports the public names): the
linear ESO of one velocity channel as a ``control`` system (:func:`eso_statespace`), its
transfer functions to the disturbance estimate (:func:`disturbance_transfer`,
:func:`noise_transfer`), the closed-form bandwidth (:func:`analytic_disturbance_bandwidth`),
validated gains (:func:`eso_gains`) and the closed-form analysis that
:func:`~dmeda_ctrl.analysis.observer.analyse_observer` uses for a second-order ESO.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.errors import AnalysisError

from .observer_order import ObserverAnalysis, forward_euler_check
from .square_wave import SquareWaveSpec, square_wave_error_linear

__all__ = [
    "eso_gains",
    "eso_statespace",
    "disturbance_transfer",
    "noise_transfer",
    "analytic_disturbance_bandwidth",
    "control_noise_peak",
]


def eso_gains(
    beta1: float | None = None,
    beta2: float | None = None,
    *,
    bandwidth: float | None = None,
    alpha: float = 1.0,
    delta: float = 0.01,
) -> ESOGains:
    """Validated :class:`ESOGains` from (β1, β2) or from a bandwidth ω_o.

    Parameters
    ----------
    beta1, beta2 : float, optional
        Gains.
    bandwidth : float, optional
        ω_o (β1 = 2ω_o, β2 = ω_o²), instead of the gains.
    alpha, delta : float
        ``fal`` shape.

    Returns
    -------
    ESOGains
        The gains, validated (positive and finite).

    Raises
    ------
    AnalysisError
        Neither or both of (β1, β2) and ``bandwidth`` given.
    ConfigError
        Negative, zero or NaN gains.
    """
    if bandwidth is not None:
        if beta1 is not None or beta2 is not None:
            raise AnalysisError("give either beta1/beta2 or bandwidth, not both")
        return ESOGains.from_bandwidth(bandwidth, alpha=alpha, delta=delta)
    if beta1 is None or beta2 is None:
        raise AnalysisError("both beta1 and beta2 are needed (or a bandwidth)")
    return ESOGains(beta1=beta1, beta2=beta2, alpha=alpha, delta=delta)


def _effective(gains: ESOGains) -> tuple[float, float]:
    return float(gains.beta1), float(gains.linear_zone_beta2)


def eso_statespace(beta1: float, beta2: float) -> Any:
    """Linear ESO of one channel as ``control.StateSpace``: inputs (y, u), outputs (z1, z2).

    Parameters
    ----------
    beta1, beta2 : float
        Observer gains.

    Returns
    -------
    control.StateSpace
        Inputs (y, u), outputs (z1, z2): the observer as a linear system.

    See Also
    --------
    disturbance_transfer, noise_transfer : Its transfer functions to the estimate.
    """
    import control

    A = np.array([[-beta1, 1.0], [-beta2, 0.0]])
    B = np.array([[beta1, 1.0], [beta2, 0.0]])
    return control.ss(
        A,
        B,
        np.eye(2),
        np.zeros((2, 2)),
        states=["z1", "z2"],
        inputs=["y", "u"],
        outputs=["z1", "z2"],
        name="eso",
    )


def disturbance_transfer(beta1: float, beta2: float) -> Any:
    """z2 / x_t = β2 / (s² + β1 s + β2) as ``control.TransferFunction``.

    Parameters
    ----------
    beta1, beta2 : float
        Observer gains.

    Returns
    -------
    control.TransferFunction
        Unit DC gain: a constant disturbance is estimated without error.

    See Also
    --------
    noise_transfer : From the measurement instead.
    analytic_disturbance_bandwidth : Its bandwidth in closed form.
    """
    import control

    return control.tf([beta2], [1.0, beta1, beta2], name="z2_over_xt")


def noise_transfer(beta1: float, beta2: float) -> Any:
    """z2 / y = β2 s / (s² + β1 s + β2): measured velocity to disturbance estimate.

    Parameters
    ----------
    beta1, beta2 : float
        Observer gains.

    Returns
    -------
    control.TransferFunction
        Band-pass: how measurement noise on the velocity reaches the disturbance estimate.

    See Also
    --------
    disturbance_transfer : From the disturbance instead.
    """
    import control

    return control.tf([beta2, 0.0], [1.0, beta1, beta2], name="z2_over_y")


def analytic_disturbance_bandwidth(beta1: float, beta2: float, dbdrop: float | None = -3.0) -> float:
    """Closed-form bandwidth of β2/(s² + β1 s + β2) [rad/s].

    With ω_n = √β2, ζ = β1/(2√β2) and c = 10^(−dbdrop/10) − 1::

        ω_b = ω_n √(1 − 2ζ² + √((1 − 2ζ²)² + c))

    ``dbdrop=None`` gives the half-power point |G| = 1/√2 (c = 1, the textbook form);
    the default −3 dB (c = 0.9953) is what ``control.bandwidth`` computes.

    Parameters
    ----------
    beta1, beta2 : float
        Observer gains.
    dbdrop : float or None
        Level [dB] (negative).

    Returns
    -------
    float
        The frequency [rad/s] where the gain has dropped to 1/√2.
    """
    wn = math.sqrt(beta2)
    zeta = beta1 / (2.0 * wn)
    c = 1.0 if dbdrop is None else 10.0 ** (-float(dbdrop) / 10.0) - 1.0
    if not c > 0:
        raise AnalysisError(f"dbdrop must be negative, got {dbdrop}")
    a = 1.0 - 2.0 * zeta * zeta
    return wn * math.sqrt(a + math.sqrt(a * a + c))


def _analyse_order2(
    gains: ESOGains, sample_time: float | None, square_wave: SquareWaveSpec | None
) -> ObserverAnalysis:
    """The closed-form analysis of the second-order ESO."""
    import control

    b1, b2 = _effective(gains)
    poles = np.roots([1.0, b1, b2]).astype(complex)
    poles = poles[np.argsort(-np.abs(poles.real))]
    stable = bool(np.all(poles.real < 0))
    stable_continuous = stable
    notes = []
    if not gains.is_linear:
        notes.append(
            f"fal ESO (alpha={gains.alpha}, delta={gains.delta}): linear-zone beta2 = "
            f"{b2:.6g}; for |e| > delta the effective gain falls as beta2*|e|^(alpha-1)"
        )
    gd = disturbance_transfer(b1, b2)
    bw = float(control.bandwidth(gd))
    info = control.step_info(gd, SettlingTimeThreshold=0.02)
    radius = None
    if sample_time is not None:
        radius, unstable = forward_euler_check(np.array([[-b1, 1.0], [-b2, 0.0]]), sample_time)
        if unstable:
            stable = False
            notes.append(unstable)
    slow = float(np.max(poles.real))
    return ObserverAnalysis(
        gains=gains,
        beta1=b1,
        beta2=b2,
        poles=poles,
        stable=stable,
        natural_frequency=math.sqrt(b2),
        damping=b1 / (2.0 * math.sqrt(b2)),
        disturbance_bandwidth_rad_s=bw,
        disturbance_bandwidth_analytic_rad_s=analytic_disturbance_bandwidth(b1, b2),
        slowest_time_constant_s=-1.0 / slow,
        settling_time_2pct_s=float(info["SettlingTime"]),
        noise_gain_peak=b2 / b1,
        noise_gain_peak_frequency_rad_s=math.sqrt(b2),
        noise_gain_h2=b2 / math.sqrt(2.0 * b1),
        square_wave=square_wave_error_linear(b1, b2, square_wave),
        sample_time=sample_time,
        discrete_pole_radius=radius,
        notes=tuple(notes),
        stable_continuous=stable_continuous,
        beta=(b1, b2),
    )


def control_noise_peak(kf: float, beta1: float, beta2: float) -> float:
    """‖K S‖∞ of one DME-DA velocity channel: measured-velocity noise to the control signal.

    K(s) = (K_f Δ + β2 s)/(s (s + β1)) is the controller with the ESO (u = −K y), P = 1/s;
    the controller's own direct path gives ‖K S‖∞ → K_f, the ESO adds to it.

    Parameters
    ----------
    kf : float
        Velocity-loop gain K_f.
    beta1, beta2 : float
        Observer gains.

    Returns
    -------
    float
        The peak gain from measured-velocity noise to the control signal (a pure number).
    """
    import control

    s = control.tf("s")
    delta = s * s + beta1 * s + beta2
    K = (kf * delta + beta2 * s) / (s * (s + beta1))
    ks = K / (1 + K / s)
    w = np.logspace(-2, 5, 1500)
    return float(np.abs(ks(1j * w)).max())
