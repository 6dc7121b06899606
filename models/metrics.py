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

Two ways to the same numbers
----------------------------
:func:`tracking_metrics` takes whole series.  :class:`MetricsAccumulator` (what the
simulators use) computes the same :class:`TrackingMetrics` chunk by chunk from the
robot-frame errors the closed loop already computes (its ``e`` output), so a batch of runs
never holds every sample of a run and no trigonometry is repeated in NumPy.  Each chunk is
reduced to a short vector of sums in one compiled pass (the private fast path
:mod:`._chunk_sums`; NumPy where there is no C compiler).  Results agree up to summation
order (tested to 1e-12).

Step-response figures of any loop (rise and settling time, IAE …) are another topic:
:mod:`.loop_metrics`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.reference_table import REFERENCE_LAYOUT

from ._chunk_sums import SUMS, native_sums, numpy_sums, sums_kernel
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
    "MetricsAccumulator",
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


class _Stat:
    """Running maximum of |x|, sum of squares and count of one signal."""

    __slots__ = ("peak", "squares", "count")

    def __init__(self) -> None:
        self.peak = -math.inf
        self.squares = 0.0
        self.count = 0

    def merge(self, peak: float, squares: float, count: int) -> None:
        """Add *count* samples given by their max |x| and Σx² (NaN propagates)."""
        if count == 0:
            return
        self.peak = math.nan if math.isnan(peak) or math.isnan(self.peak) else max(self.peak, peak)
        self.squares += squares
        self.count += count

    def max(self) -> float:
        return self.peak if self.count else math.nan

    def rms(self) -> float:
        return math.sqrt(self.squares / self.count) if self.count else math.nan


def _steady_start(t: np.ndarray, origin: float, offset: float) -> int:
    """First index with ``t - origin >= offset`` (t sorted), exactly as the boolean test."""
    k = int(np.searchsorted(t, origin + offset, side="left"))
    while k > 0 and t[k - 1] - origin >= offset:
        k -= 1
    while k < t.size and not (t[k] - origin >= offset):
        k += 1
    return k


class MetricsAccumulator:
    """Streaming :func:`tracking_metrics` over consecutive chunks of samples.

    Parameters
    ----------
    t0 : float
        Time of the first sample of the run (start of the steady-state and start-up windows).
    edges : iterable of float
        Jump times of the disturbance profile.
    settle_time, edge_window, startup_window : float
        Windows of the steady-state and estimation metrics [s].
    lateral_tolerance : float
        Minimum |e_y(t0)| [m] for an overshoot to be defined (>= 0).
    native : bool, optional
        Reduce each chunk with the compiled kernel of :mod:`._chunk_sums` (True: required,
        :class:`~dmeda_ctrl.errors.AnalysisError` if it cannot be built), with NumPy (False),
        or with the kernel when it can be built (None, the default).
    """

    def __init__(
        self,
        t0: float,
        edges: Iterable[float] = (),
        settle_time: float = 5.0,
        edge_window: float = 2.0,
        startup_window: float = 2.0,
        lateral_tolerance: float = 1e-6,
        native: bool | None = None,
    ) -> None:
        if not (edge_window >= 0 and startup_window >= 0 and settle_time >= 0):  # NaN too
            raise AnalysisError("settle_time, edge_window and startup_window must be >= 0")
        if not lateral_tolerance >= 0:
            raise AnalysisError(f"lateral_tolerance must be >= 0, got {lateral_tolerance}")
        self.t0 = float(t0)
        self.edges = tuple(float(e) for e in edges)
        self.settle_time = float(settle_time)
        self.edge_window = float(edge_window)
        self.startup_window = float(startup_window)
        self.lateral_tolerance = float(lateral_tolerance)
        self.native = native
        names = ("ep", "ep_ss", "ey", "ey_ss", "ex", "eth", "dv", "dw", "est", "est_w", "cv", "cw")
        self._s = {n: _Stat() for n in names}
        self._final = math.nan
        self._e0: float | None = None
        self._swing = -math.inf
        self._itae = 0.0
        self._last: tuple[float, float] | None = None
        self._estimation = False
        self._commands = False

    def _kept(self, t: np.ndarray) -> list[slice]:
        """Slices of the samples outside the start-up window ``[t0, t0 + startup)`` and the
        edge windows ``[e, e + edge_window)`` (as :func:`estimation_mask`; t sorted)."""
        windows = [(self.t0, self.t0 + self.startup_window), *((e, e + self.edge_window) for e in self.edges)]
        cuts = []
        for lo, hi in windows:  # each window is one index range of the sorted times
            a, b = int(np.searchsorted(t, lo, "left")), int(np.searchsorted(t, hi, "left"))
            if b > a:
                cuts.append((a, b))
        kept, start = [], 0
        for a, b in sorted(cuts):
            if a > start:
                kept.append(slice(start, a))
            start = max(start, b)
        if start < t.size:
            kept.append(slice(start, t.size))
        return kept

    def add(
        self,
        t: np.ndarray,
        states: np.ndarray,
        refs: np.ndarray,
        errors: np.ndarray,
        z2: np.ndarray | None = None,
        xt: np.ndarray | None = None,
        commands: np.ndarray | None = None,
    ) -> None:
        """Add the next chunk of samples (in time order, after the previous chunk).

        Parameters
        ----------
        t : ndarray (k,)
            Sample times (increasing).
        states : ndarray (k, >= 5)
            ``(x, y, θ, v, ω, ...)`` (only v and ω are read).
        refs : ndarray (k, >= 5)
            References ``(x_r, y_r, θ_r, v_r, ω_r, ...)`` (only v_r and ω_r are read).
        errors : ndarray (k, 3)
            Robot-frame errors ``(e_x, e_y, e_θ)`` with e_θ wrapped onto (−π, π].
        z2, xt : ndarray (k, 2), optional
            ESO disturbance estimate and true lumped disturbance.
        commands : ndarray (k, 2), optional
            Kinematic commands ``(v_c, ω_c)``.
        """
        if t.size == 0:
            return
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite samples: NaN metrics, no warning
            self._add(t, states, refs, errors, z2, xt, commands)

    def _add(
        self,
        t: np.ndarray,
        states: np.ndarray,
        refs: np.ndarray,
        errors: np.ndarray,
        z2: np.ndarray | None,
        xt: np.ndarray | None,
        commands: np.ndarray | None,
    ) -> None:
        n = t.size
        k_ss = _steady_start(t, self.t0, self.settle_time)
        estimation = z2 is not None and xt is not None
        kept = self._kept(t) if estimation else []
        kernel = self._kernel()
        if kernel is not None:
            o = native_sums(kernel, t, self.t0, states, refs, errors, commands, z2, xt, k_ss, kept)
        else:
            o = numpy_sums(t, self.t0, states, refs, errors, commands, z2, xt, k_ss, kept)
        v = dict(zip(SUMS, o.tolist()))
        s = self._s
        s["ex"].merge(v["peak_ex"], 0.0, n)
        s["ey"].merge(v["peak_ey"], v["sq_ey"], n)
        s["eth"].merge(v["peak_eth"], v["sq_eth"], n)
        s["ep"].merge(v["peak_ep"], v["sq_ep"], n)
        s["dv"].merge(0.0, v["sq_dv"], n)
        s["dw"].merge(0.0, v["sq_dw"], n)
        s["ep_ss"].merge(v["peak_ep_ss"], v["sq_ep_ss"], n - k_ss)
        s["ey_ss"].merge(v["peak_ey_ss"], 0.0, n - k_ss)
        self._final = v["ep_last"]
        if self._e0 is None:
            self._e0 = v["ey_first"]
        if abs(self._e0) > self.lateral_tolerance:
            swing = v["max_ey"] if self._e0 < 0 else v["max_neg_ey"]
            self._swing = math.nan if math.isnan(swing) else max(self._swing, swing)
        if self._last is not None:  # the trapezoid between the previous chunk and this one
            t_prev, g_prev = self._last
            self._itae += float(0.5 * (t[0] - t_prev) * (v["g_first"] + g_prev))
        self._itae += v["itae"]
        self._last = (float(t[-1]), v["g_last"])
        if estimation:
            self._estimation = True
            s["est"].merge(v["peak_est"], v["sq_est"], int(v["n_est"]))
            s["est_w"].merge(v["peak_est_w"], 0.0, int(v["n_est"]))
        if commands is not None:
            self._commands = True
            s["cv"].merge(0.0, v["sq_cv"], n)
            s["cw"].merge(0.0, v["sq_cw"], n)

    def _kernel(self) -> Callable[..., int] | None:
        if self.native is False:
            return None
        kernel = sums_kernel()
        if kernel is None and self.native:
            raise AnalysisError("native=True: the chunk-sums kernel cannot be compiled or loaded here")
        return kernel

    def result(self) -> TrackingMetrics:
        """The metrics of every sample added so far.

        Returns
        -------
        TrackingMetrics
            Equal to :func:`tracking_metrics` on the concatenated samples up to rounding.
        """
        s = self._s
        if s["ep"].count == 0:
            raise AnalysisError("tracking metrics need at least one sample")
        e0 = self._e0 if self._e0 is not None else 0.0
        overshoot = 0.0
        if abs(e0) > self.lateral_tolerance:
            overshoot = float(100.0 * max(0.0, self._swing) / abs(e0))
        extra: dict[str, float] = {}
        if self._estimation:
            extra.update(
                disturbance_estimate_error_max=s["est"].max(),
                disturbance_estimate_error_rms=s["est"].rms(),
                disturbance_estimate_error_omega_max=s["est_w"].max(),
            )
        if self._commands:
            extra.update(
                command_velocity_error_rms=s["cv"].rms(), command_angular_velocity_error_rms=s["cw"].rms()
            )
        return TrackingMetrics(
            position_error_max=s["ep"].max(),
            position_error_rms=s["ep"].rms(),
            position_error_final=self._final,
            steady_position_error_max=s["ep_ss"].max(),
            steady_position_error_rms=s["ep_ss"].rms(),
            lateral_error_max=s["ey"].max(),
            lateral_error_rms=s["ey"].rms(),
            steady_lateral_error_max=s["ey_ss"].max(),
            longitudinal_error_max=s["ex"].max(),
            heading_error_max=s["eth"].max(),
            heading_error_rms=s["eth"].rms(),
            velocity_error_rms=s["dv"].rms(),
            angular_velocity_error_rms=s["dw"].rms(),
            overshoot_percent=overshoot,
            itae_position=self._itae,
            settle_time=self.settle_time,
            edge_window=self.edge_window,
            startup_window=self.startup_window,
            **extra,
        )
