"""Tracking and estimation metrics on sampled time series (pure NumPy).

Inputs are the arrays a simulation produces: times ``t`` (N,), plant states
``states`` (N, 5) = (x, y, θ, v, ω), references ``refs`` (N, 7) =
(x_r, y_r, θ_r, v_r, ω_r, dv_r, dω_r), optionally ESO estimates ``z2`` (N, 2) or (N,)
(the v-channel), the true total disturbance ``xt`` of the same shape, and the velocity
commands ``commands`` (N, 2) = (v_c, ω_c).

Definitions (documented contract of ``dmeda track``)
----------------------------------------------------
* position error ``e_p = |(x_r − x, y_r − y)|``; robot-frame errors (DESIGN §5)
  ``e_x = cos θ Δx + sin θ Δy``, ``e_y = −sin θ Δx + cos θ Δy``, ``e_θ = wrap(θ_r − θ)``
  with ``wrap`` onto (−π, π].
* ``*_max`` are maxima of absolute values; ``*_rms`` are *sample* RMS values (the
  simulator samples on a uniform grid); ``itae_position = ∫ (t − t0) e_p dt``
  (trapezoidal).
* steady-state: samples with ``t − t[0] ≥ settle_time`` (default 5 s).
* disturbance estimation (v channel, ``|z2 − x_t|``): samples inside the start-up window
  ``[t[0], t[0] + startup_window)`` and inside ``[e, e + edge_window)`` after each edge
  ``e`` of the disturbance profile are excluded (both windows 2 s by default); the
  ω-channel maximum is reported likewise when 2 columns are given.
* overshoot: with the initial lateral error ``e_y(t0) = e0`` (|e0| > ``lateral_tolerance``,
  default 1e-6 m), ``overshoot_percent = 100 · max(0, max_t(−sign(e0) e_y(t))) / |e0|``,
  i.e. how far the lateral error swings past zero relative to the initial offset; it is
  0 when there is no initial lateral error.

Non-finite inputs (a diverged run) propagate to NaN/inf metrics, which
:meth:`TrackingMetrics.to_dict` keeps and :func:`dmeda_ctrl.io.to_jsonable` writes as null.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from dmeda_ctrl.errors import AnalysisError

from .kinematic import wrap_angle

__all__ = [
    "TrackingMetrics",
    "wrap_angle",
    "frame_errors",
    "position_error",
    "estimation_mask",
    "overshoot_percent",
    "tracking_metrics",
]


def _series(name: str, values, n: int | None = None) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if n is not None and arr.size != n:
        raise AnalysisError(f"{name} has {arr.size} samples, expected {n}")
    return arr


def frame_errors(x, y, theta, x_r, y_r, theta_r):
    """Robot-frame tracking errors ``(e_x, e_y, e_θ)`` of DESIGN §5 (arrays)."""
    theta = np.asarray(theta, dtype=float)
    dx = np.asarray(x_r, dtype=float) - np.asarray(x, dtype=float)
    dy = np.asarray(y_r, dtype=float) - np.asarray(y, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(np.asarray(theta_r, dtype=float) - theta)


def position_error(t, x, y, x_r, y_r) -> np.ndarray:
    """Euclidean position error ``|(x_r − x, y_r − y)|`` at each sample (N,)."""
    n = _series("t", t).size
    parts = [_series(name, v, n) for name, v in (("x", x), ("y", y), ("x_r", x_r), ("y_r", y_r))]
    return np.hypot(parts[2] - parts[0], parts[3] - parts[1])


def estimation_mask(
    t, edges: Iterable[float] = (), edge_window: float = 2.0, startup_window: float = 2.0
) -> np.ndarray:
    """Boolean mask of samples counted in the estimation error (outside all windows)."""
    t = _series("t", t)
    if edge_window < 0 or startup_window < 0:
        raise AnalysisError("edge_window and startup_window must be >= 0")
    keep = np.ones(t.size, dtype=bool)
    if t.size:
        keep &= ~((t >= t[0]) & (t < t[0] + startup_window))
    for edge in edges:
        keep &= ~((t >= float(edge)) & (t < float(edge) + edge_window))
    return keep


def overshoot_percent(e_y, tolerance: float = 1e-6) -> float:
    """Overshoot of the lateral error past zero relative to its initial value [%]."""
    e_y = np.asarray(e_y, dtype=float).ravel()
    if e_y.size == 0 or not abs(e_y[0]) > tolerance:
        return 0.0
    swing = np.max(-np.sign(e_y[0]) * e_y)
    return float(100.0 * max(0.0, swing) / abs(e_y[0]))


def _max(a) -> float:
    return float(np.max(np.abs(a))) if np.size(a) else float("nan")


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a)))) if np.size(a) else float("nan")


@dataclass(frozen=True)
class TrackingMetrics:
    """Scalar metrics of one tracking run (units: m, rad, m/s, rad/s, m/s², %).

    Estimation fields are ``None`` when no ``z2``/``xt`` were given; command fields are
    ``None`` without ``commands``. See the module docstring for the definitions.
    """

    position_error_max: float
    position_error_rms: float
    position_error_final: float
    steady_position_error_max: float
    steady_position_error_rms: float
    lateral_error_max: float
    lateral_error_rms: float
    steady_lateral_error_max: float
    longitudinal_error_max: float
    heading_error_max: float
    heading_error_rms: float
    velocity_error_rms: float
    angular_velocity_error_rms: float
    overshoot_percent: float
    itae_position: float
    disturbance_estimate_error_max: float | None = None
    disturbance_estimate_error_rms: float | None = None
    disturbance_estimate_error_omega_max: float | None = None
    command_velocity_error_rms: float | None = None
    command_angular_velocity_error_rms: float | None = None
    settle_time: float = 5.0
    edge_window: float = 2.0
    startup_window: float = 2.0

    def to_dict(self) -> dict[str, float | None]:
        """Plain dict of all fields."""
        return dataclasses.asdict(self)


def _columns(name: str, arr, n: int, width: int) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] < width:
        raise AnalysisError(f"{name} must have shape ({n}, >= {width}), got {np.shape(arr)}")
    return a


def tracking_metrics(
    t,
    states,
    refs,
    z2=None,
    xt=None,
    edges: Iterable[float] = (),
    commands=None,
    settle_time: float = 5.0,
    edge_window: float = 2.0,
    startup_window: float = 2.0,
    lateral_tolerance: float = 1e-6,
) -> TrackingMetrics:
    """Compute :class:`TrackingMetrics` from sampled series.

    Parameters
    ----------
    t : array_like (N,)
        Sample times, non-decreasing.
    states : array_like (N, 5)
        ``(x, y, θ, v, ω)``.
    refs : array_like (N, >= 5)
        ``(x_r, y_r, θ_r, v_r, ω_r, ...)``.
    z2, xt : array_like (N,) or (N, 2), optional
        ESO disturbance estimate and true total disturbance (column 0 = v channel).
    edges : iterable of float
        Jump times of the disturbance profile (e.g. ``profile.edges_until(t[-1])``).
    commands : array_like (N, 2), optional
        Kinematic-controller commands ``(v_c, ω_c)``.
    settle_time, edge_window, startup_window : float
        Windows of the steady-state and estimation metrics [s].
    lateral_tolerance : float
        Minimum |e_y(t0)| [m] for an overshoot to be defined.

    Raises
    ------
    AnalysisError
        Inconsistent shapes, fewer than 1 sample, only one of z2/xt, negative windows.
    """
    t = _series("t", t)
    n = t.size
    if n < 1:
        raise AnalysisError("tracking metrics need at least one sample")
    if np.any(np.diff(t) < 0):
        raise AnalysisError("sample times must be non-decreasing")
    if settle_time < 0:
        raise AnalysisError(f"settle_time must be >= 0, got {settle_time}")
    st = _columns("states", states, n, 5)
    rf = _columns("refs", refs, n, 5)
    ep = np.hypot(rf[:, 0] - st[:, 0], rf[:, 1] - st[:, 1])
    ex, ey, eth = frame_errors(st[:, 0], st[:, 1], st[:, 2], rf[:, 0], rf[:, 1], rf[:, 2])
    steady = (t - t[0]) >= settle_time
    rel = t - t[0]
    itae = float(np.sum(0.5 * np.diff(t) * (rel[1:] * ep[1:] + rel[:-1] * ep[:-1]))) if n > 1 else 0.0
    est = {}
    if (z2 is None) != (xt is None):
        raise AnalysisError("give both z2 and xt for the disturbance-estimation metrics")
    if z2 is not None:
        zz, xx = _columns("z2", z2, n, 1), _columns("xt", xt, n, 1)
        if zz.shape[1] != xx.shape[1]:
            raise AnalysisError(f"z2 and xt differ in shape: {zz.shape} vs {xx.shape}")
        keep = estimation_mask(t, edges, edge_window, startup_window)
        err = np.abs(zz - xx)[keep]
        est = {
            "disturbance_estimate_error_max": _max(err[:, 0]),
            "disturbance_estimate_error_rms": _rms(err[:, 0]),
        }
        if zz.shape[1] > 1:
            est["disturbance_estimate_error_omega_max"] = _max(err[:, 1])
    cmd = {}
    if commands is not None:
        cm = _columns("commands", commands, n, 2)
        cmd = {
            "command_velocity_error_rms": _rms(cm[:, 0] - st[:, 3]),
            "command_angular_velocity_error_rms": _rms(cm[:, 1] - st[:, 4]),
        }
    return TrackingMetrics(
        position_error_max=_max(ep),
        position_error_rms=_rms(ep),
        position_error_final=float(ep[-1]),
        steady_position_error_max=_max(ep[steady]),
        steady_position_error_rms=_rms(ep[steady]),
        lateral_error_max=_max(ey),
        lateral_error_rms=_rms(ey),
        steady_lateral_error_max=_max(ey[steady]),
        longitudinal_error_max=_max(ex),
        heading_error_max=_max(eth),
        heading_error_rms=_rms(eth),
        velocity_error_rms=_rms(st[:, 3] - rf[:, 3]),
        angular_velocity_error_rms=_rms(st[:, 4] - rf[:, 4]),
        overshoot_percent=overshoot_percent(ey, lateral_tolerance),
        itae_position=itae,
        settle_time=float(settle_time),
        edge_window=float(edge_window),
        startup_window=float(startup_window),
        **est,
        **cmd,
    )
