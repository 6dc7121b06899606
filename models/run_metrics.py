"""Tracking metrics accumulated chunk by chunk, from the signals the simulator records.

:class:`MetricsAccumulator` computes the same :class:`~.metrics.TrackingMetrics` as
:func:`~.metrics.tracking_metrics` (same definitions, see :mod:`.metrics`), but

* from the robot-frame errors ``e = (e_x, e_y, e_θ)`` the closed loop already computes
  (the ``e`` output of :attr:`~.closed_loop.ClosedLoop.outputs`, recorded per step by the
  simulator), so no trigonometry is repeated in NumPy, and
* incrementally: samples arrive in consecutive chunks (maxima, sums of squares and counts
  are carried), so a batch of many runs never holds every sample of a run, and
* in one compiled pass over each chunk (:mod:`.chunk_sums`; NumPy where there is no C
  compiler), while the chunk is still in the cache.

Results equal :func:`~.metrics.tracking_metrics` on the whole series up to rounding
(summation order; tested to 1e-12).  Non-finite samples propagate to NaN metrics.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np

from dmeda_ctrl.errors import AnalysisError

from .chunk_sums import SUMS, native_sums, numpy_sums, sums_kernel
from .metrics import TrackingMetrics

__all__ = ["MetricsAccumulator"]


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
    """Streaming :func:`~.metrics.tracking_metrics` over consecutive chunks of samples.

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
        Reduce each chunk with the compiled kernel of :mod:`.chunk_sums` (True: required,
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
        edge windows ``[e, e + edge_window)`` (as :func:`~.metrics.estimation_mask`; t sorted)."""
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
            The numbers :func:`~.metrics.tracking_metrics` gives on the whole series, up to
            rounding.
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
