"""Time-domain side of the observer study: the square-wave test on the nonlinear closed loop.

The Fig. 10 test (:ref:`model-experiments`): straight-line tracking with the paper's
constant disturbance plus an added ±10 m/s² square wave (period 100 s) on the v channel,
300 s; the error is |z2 − x_t| on the v channel, its maximum taken outside a 2 s window
after each edge.
This runs the toolbox's closed loop (:mod:`dmeda_ctrl.models.tracking_loop`) with the
linear or the ``fal`` ESO, so it covers what the linear study cannot: friction, the
coupling through the heading, and the ``fal`` nonlinearity.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from dmeda_ctrl.config import Config, ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

from .observer import SquareWaveError

__all__ = ["simulated_square_wave_error", "simulated_sweep", "residual_oscillation", "noise_response"]


def _outside_windows(value: float | None) -> float:
    """The estimation error outside the edge windows, refused when there are no such samples."""
    if value is None:
        raise AnalysisError("the run has no samples outside the 2 s windows after the edges: run it longer")
    return float(value)


def simulated_square_wave_error(
    gains: ESOGains | None = None,
    config: Config | None = None,
    duration: float = 300.0,
    dt: float = 1e-3,
    method: str = "rk4",
) -> tuple[SquareWaveError, Any]:
    """Run the Fig. 10 square-wave scenario and measure the v-channel estimation error.

    Parameters
    ----------
    gains : ESOGains, optional
        Observer gains (default ``config.eso``); ``alpha < 1`` runs the ``fal`` ESO.
    config : Config, optional
        Robot and controller configuration.
    duration, dt, method
        Simulation settings (:func:`dmeda_ctrl.models.simulation.simulate`).

    Returns
    -------
    (SquareWaveError, SimulationResult)
        The error measured on the nonlinear simulation, and the simulation itself.
    """
    config = config or default_config()
    if gains is not None:
        if not isinstance(gains, ESOGains):
            raise AnalysisError(f"gains must be ESOGains, got {type(gains).__name__}")
        config = dataclasses.replace(config, eso=gains)
    loop = closed_loop(config, reference="line", disturbance_spec="square")
    res = simulate(loop, duration, dt=dt, method=method)
    m = res.metrics
    err = res.z2[:, 0] - res.xt[:, 0]
    label = f"simulation ({method}, dt={dt:g} s, {duration:g} s, " + (
        "linear ESO)"
        if config.eso.is_linear
        else f"fal alpha={config.eso.alpha:g} delta={config.eso.delta:g})"
    )
    out = SquareWaveError(
        max_outside_windows=_outside_windows(m.disturbance_estimate_error_max),
        rms=float(np.sqrt(np.mean(err * err))),
        max_error=float(np.abs(err).max()),
        source=label,
    )
    return out, res


def simulated_sweep(
    bandwidths: Sequence[float],
    config: Config | None = None,
    duration: float = 300.0,
    dt: float = 1e-3,
    alpha: float = 1.0,
    delta: float = 0.01,
) -> list[SquareWaveError]:
    """:func:`simulated_square_wave_error` for β1 = 2ω_o, β2 = ω_o² over *bandwidths*.

    Parameters
    ----------
    bandwidths : sequence of float
        Observer bandwidths ω_o [rad/s] (at least one).
    config : Config, optional
        Configuration of the closed loop (default :func:`~dmeda_ctrl.config.default_config`).
    duration : float
        Simulated time of each run [s].
    dt : float
        Fixed RK4 step [s].
    alpha, delta : float
        ``fal`` exponent and linear-zone width of the observer (``alpha = 1``: linear ESO).

    Returns
    -------
    list of SquareWaveError
        One per bandwidth, in order.
    """
    values = np.asarray(bandwidths, dtype=float).ravel()
    if values.size == 0:
        raise AnalysisError("empty sweep of bandwidth")
    return [
        simulated_square_wave_error(
            ESOGains.from_bandwidth(float(w), alpha=alpha, delta=delta), config, duration, dt
        )[0]
        for w in values
    ]


def residual_oscillation(
    gains: ESOGains | None = None,
    config: Config | None = None,
    duration: float = 80.0,
    settle: float = 50.0,
    initial_offset: float = 0.05,
    dt: float = 1e-3,
) -> dict[str, float]:
    """Residual motion on the straight line after the transient (nonlinear check of small-signal stability).

    Starts with a lateral offset, simulates *duration* seconds and measures, for
    t ≥ *settle*, the peak-to-peak lateral error and the peak yaw rate. A small-signal
    unstable loop (see :func:`~.error_models.tracking_error_model`) shows a sustained
    friction limit cycle with |ω| of the order of the friction smoothing v_s; a stable
    one decays to numerical zero.

    Parameters
    ----------
    gains : ESOGains, optional
        Observer gains (default ``config.eso``).
    config : Config, optional
        Configuration of the closed loop (default :func:`~dmeda_ctrl.config.default_config`).
    duration : float
        Simulated time [s].
    settle : float
        Start of the measured window [s] (``0 < settle < duration``).
    initial_offset : float
        Initial lateral offset from the line [m].
    dt : float
        Fixed RK4 step [s].

    Returns
    -------
    dict
        ``lateral_error_peak_to_peak_m``, ``yaw_rate_peak_rad_s`` and
        ``steady_position_error_max_m`` over ``t ≥ settle``.
    """
    if not (0 < settle < duration):
        raise AnalysisError(f"need 0 < settle < duration, got settle={settle}, duration={duration}")
    config = config or default_config()
    if gains is not None:
        config = dataclasses.replace(config, eso=gains)
    loop = closed_loop(config, reference="line")
    res = simulate(loop, duration, dt=dt, method="rk4", initial_offset=initial_offset)
    m = res.t >= settle
    ey = res.errors[m, 1]
    om = res.state("omega")[m]
    return {
        "lateral_error_peak_to_peak_m": float(ey.max() - ey.min()),
        "yaw_rate_peak_rad_s": float(np.abs(om).max()),
        "steady_position_error_max_m": float(res.metrics.steady_position_error_max),
    }


def noise_response(
    gains: ESOGains | None = None,
    config: Config | None = None,
    noise: float = 0.2,
    duration: float = 30.0,
    settle: float = 5.0,
    seed: int = 0,
    dt: float = 1e-3,
) -> dict[str, float]:
    """Straight-line run with multiplicative uniform measurement noise on (v, ω) (Table 2 setting).

    Returns the standard deviation of the v-channel estimation error z2 − x_t and of the
    commanded torque τ_r after *settle* seconds, and the steady position-error maximum:
    the time-domain counterpart of the noise gains (y → z2 and y → u).

    Parameters
    ----------
    gains : ESOGains, optional
        Observer gains (default ``config.eso``).
    config : Config, optional
        Configuration of the closed loop (default :func:`~dmeda_ctrl.config.default_config`).
    noise : float
        Noise level: the measured (v, ω) are multiplied by ``1 + U(−noise, noise)``.
    duration : float
        Simulated time [s].
    settle : float
        Start of the measured window [s].
    seed : int
        Seed of the noise.
    dt : float
        Fixed RK4 step [s].

    Returns
    -------
    dict
        ``z2_error_std``, ``torque_std`` and ``steady_position_error_max_m`` over ``t ≥ settle``.
    """
    config = config or default_config()
    if gains is not None:
        config = dataclasses.replace(config, eso=gains)
    loop = closed_loop(config, reference="line", options=ClosedLoopOptions(noise=noise))
    res = simulate(loop, duration, dt=dt, method="rk4", seed=seed)
    m = res.t >= settle
    return {
        "z2_error_std": float(np.std(res.z2[m, 0] - res.xt[m, 0])),
        "torque_std": float(np.std(res.torque_commands[m, 0])),
        "steady_position_error_max_m": float(res.metrics.steady_position_error_max),
    }
