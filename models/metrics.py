"""Tracking and estimation metrics on sampled time series (pure NumPy).

Inputs are the arrays a simulation produces: times ``t`` (N,), plant states
``states`` (N, 5) = (x, y, θ, v, ω), references ``refs`` (N, 7) =
(x_r, y_r, θ_r, v_r, ω_r, dv_r, dω_r), optionally ESO estimates ``z2`` (N, 2) or (N,)
(the v-channel), the true total disturbance ``xt`` of the same shape, and the velocity
commands ``commands`` (N, 2) = (v_c, ω_c).

Definitions (documented contract of ``dmeda track``)
----------------------------------------------------
* position error ``e_p = |(x_r − x, y_r − y)|``; robot-frame errors (as in :mod:`.kinematic`)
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
from numpy.typing import ArrayLike

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

from .kinematic import wrap_angle
from .plant import PLANT_STATES

__all__ = [
    "TrackingMetrics",
    "wrap_angle",
    "frame_errors",
    "position_error",
    "estimation_mask",
    "overshoot_percent",
    "tracking_metrics",
]


def _series(name: str, values: ArrayLike, n: int | None = None) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if n is not None and arr.size != n:
        raise AnalysisError(f"{name} has {arr.size} samples, expected {n}")
    return arr


def frame_errors(
    x: ArrayLike, y: ArrayLike, theta: ArrayLike, x_r: ArrayLike, y_r: ArrayLike, theta_r: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot-frame tracking errors ``(e_x, e_y, e_θ)`` (the numeric twin of
    :func:`~.kinematic.tracking_errors`).

    Parameters
    ----------
    x, y, theta : array_like
        Pose samples [m, m, rad].
    x_r, y_r, theta_r : array_like
        Reference pose samples, same shape.

    Returns
    -------
    e_x, e_y, e_theta : ndarray
        ``e_x = cos θ Δx + sin θ Δy``, ``e_y = −sin θ Δx + cos θ Δy``,
        ``e_θ = wrap(θ_r − θ)`` onto (−π, π].
    """
    theta = np.asarray(theta, dtype=float)
    dx = np.asarray(x_r, dtype=float) - np.asarray(x, dtype=float)
    dy = np.asarray(y_r, dtype=float) - np.asarray(y, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(np.asarray(theta_r, dtype=float) - theta)


def position_error(t: ArrayLike, x: ArrayLike, y: ArrayLike, x_r: ArrayLike, y_r: ArrayLike) -> np.ndarray:
    """Euclidean position error ``|(x_r − x, y_r − y)|`` at each sample.

    Parameters
    ----------
    t : array_like (N,)
        Sample times (only their number is used, to check the other series).
    x, y, x_r, y_r : array_like (N,)
        Position and reference position [m].

    Returns
    -------
    ndarray (N,)
        The distance to the reference [m].
    """
    n = _series("t", t).size
    parts = [_series(name, v, n) for name, v in (("x", x), ("y", y), ("x_r", x_r), ("y_r", y_r))]
    return np.hypot(parts[2] - parts[0], parts[3] - parts[1])


def estimation_mask(
    t: ArrayLike, edges: Iterable[float] = (), edge_window: float = 2.0, startup_window: float = 2.0
) -> np.ndarray:
    """Boolean mask of samples counted in the estimation error (outside all windows).

    Parameters
    ----------
    t : array_like (N,)
        Sample times [s].
    edges : iterable of float
        Jump times of the disturbance profile.
    edge_window : float
        Samples in ``[e, e + edge_window)`` after each edge ``e`` are excluded [s].
    startup_window : float
        Samples in ``[t[0], t[0] + startup_window)`` are excluded [s].

    Returns
    -------
    ndarray of bool (N,)
        True where a sample counts.
    """
    t = _series("t", t)
    if not (edge_window >= 0 and startup_window >= 0):  # NaN too
        raise AnalysisError("edge_window and startup_window must be >= 0")
    keep = np.ones(t.size, dtype=bool)
    if t.size:
        keep &= ~((t >= t[0]) & (t < t[0] + startup_window))
    for edge in edges:
        keep &= ~((t >= float(edge)) & (t < float(edge) + edge_window))
    return keep


def overshoot_percent(e_y: ArrayLike, tolerance: float = 1e-6) -> float:
    """Overshoot of the lateral error past zero relative to its initial value [%].

    Parameters
    ----------
    e_y : array_like (N,)
        Lateral error samples [m], ``e_y[0]`` the initial offset.
    tolerance : float
        Minimum ``|e_y[0]|`` [m] for an overshoot to be defined (else 0); >= 0.

    Returns
    -------
    float
        ``100 · max(0, max_t(−sign(e0) e_y(t))) / |e0|``.
    """
    if not tolerance >= 0:  # a negative one would define an overshoot of e0 = 0 (0/0)
        raise AnalysisError(f"lateral_tolerance must be >= 0, got {tolerance}")
    e_y = np.asarray(e_y, dtype=float).ravel()
    if e_y.size == 0 or not abs(e_y[0]) > tolerance:
        return 0.0
    swing = np.max(-np.sign(e_y[0]) * e_y)
    return float(100.0 * max(0.0, swing) / abs(e_y[0]))


def _max(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if np.size(a) else float("nan")


def _rms(a: np.ndarray) -> float:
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
        """Plain dict of all fields.

        Returns
        -------
        dict
            Field name -> value (``None`` for metrics that were not computed).
        """
        return dataclasses.asdict(self)


def _columns(name: str, arr: ArrayLike, n: int, width: int) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] < width:
        raise AnalysisError(f"{name} must have shape ({n}, >= {width}), got {np.shape(arr)}")
    return a


def _estimation_metrics(
    t: np.ndarray,
    z2: ArrayLike,
    xt: ArrayLike,
    edges: Iterable[float],
    edge_window: float,
    startup_window: float,
) -> dict[str, float]:
    """``|z2 − x_t|`` maximum and RMS (v channel; maximum on ω too) outside the windows."""
    n = t.size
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
    return est


def _command_metrics(commands: ArrayLike, v: np.ndarray, omega: np.ndarray) -> dict[str, float]:
    """RMS of the velocity-loop errors ``v_c − v`` and ``ω_c − ω``."""
    cm = _columns("commands", commands, v.size, 2)
    return {
        "command_velocity_error_rms": _rms(cm[:, 0] - v),
        "command_angular_velocity_error_rms": _rms(cm[:, 1] - omega),
    }


def _sample_times(t: ArrayLike, settle_time: float) -> np.ndarray:
    times = _series("t", t)
    if times.size < 1:
        raise AnalysisError("tracking metrics need at least one sample")
    if np.any(np.diff(times) < 0):
        raise AnalysisError("sample times must be non-decreasing")
    if not settle_time >= 0:  # NaN too
        raise AnalysisError(f"settle_time must be >= 0, got {settle_time}")
    return times


def tracking_metrics(
    t: ArrayLike,
    states: ArrayLike,
    refs: ArrayLike,
    z2: ArrayLike | None = None,
    xt: ArrayLike | None = None,
    edges: Iterable[float] = (),
    commands: ArrayLike | None = None,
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
        Plant states in :data:`~.plant.PLANT_STATES` order ``(x, y, θ, v, ω)``.
    refs : array_like (N, >= 5)
        References in :data:`~dmeda_ctrl.reference_table.REFERENCE_LAYOUT` order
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
        Minimum |e_y(t0)| [m] for an overshoot to be defined (>= 0).

    Returns
    -------
    TrackingMetrics
        The errors (maximum, RMS, final), overshoot, ITAE and disturbance-estimation errors
        of the run.

    Raises
    ------
    AnalysisError
        Inconsistent shapes, fewer than 1 sample, only one of z2/xt, negative or NaN windows
        or lateral tolerance.
    """
    t = _sample_times(t, settle_time)
    st = _columns("states", states, t.size, 5)
    rf = _columns("refs", refs, t.size, 5)
    if (z2 is None) != (xt is None):
        raise AnalysisError("give both z2 and xt for the disturbance-estimation metrics")
    v, w = st[:, PLANT_STATES.index("v")], st[:, PLANT_STATES.index("omega")]
    est = (
        {} if z2 is None or xt is None else _estimation_metrics(t, z2, xt, edges, edge_window, startup_window)
    )
    cmd = {} if commands is None else _command_metrics(commands, v, w)
    return TrackingMetrics(
        **_tracking_errors(t, st, rf, settle_time, lateral_tolerance),
        settle_time=float(settle_time),
        edge_window=float(edge_window),
        startup_window=float(startup_window),
        **est,
        **cmd,
    )


def _tracking_errors(
    t: np.ndarray, st: np.ndarray, rf: np.ndarray, settle_time: float, lateral_tolerance: float
) -> dict[str, float]:
    """The pose and velocity error metrics of :class:`TrackingMetrics`."""
    x, y, th, v, w = (st[:, PLANT_STATES.index(k)] for k in ("x", "y", "theta", "v", "omega"))
    xr, yr, thr, vr, wr = (
        rf[:, REFERENCE_LAYOUT.index(k)] for k in ("x_r", "y_r", "theta_r", "v_r", "omega_r")
    )
    ep = np.hypot(xr - x, yr - y)
    ex, ey, eth = frame_errors(x, y, th, xr, yr, thr)
    rel = t - t[0]
    steady = rel >= settle_time
    itae = float(np.sum(0.5 * np.diff(t) * (rel[1:] * ep[1:] + rel[:-1] * ep[:-1]))) if t.size > 1 else 0.0
    return dict(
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
        velocity_error_rms=_rms(v - vr),
        angular_velocity_error_rms=_rms(w - wr),
        overshoot_percent=overshoot_percent(ey, lateral_tolerance),
        itae_position=itae,
    )
