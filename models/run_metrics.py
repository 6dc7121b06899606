"""Tracking metrics accumulated chunk by chunk, from the signals the simulator records.

:class:`MetricsAccumulator` computes the same :class:`~.metrics.TrackingMetrics` as
:func:`~.metrics.tracking_metrics` (same definitions, see :mod:`.metrics`), but

* from the robot-frame errors ``e = (e_x, e_y, e_θ)`` the closed loop already computes
  (the ``e`` output of :attr:`~.closed_loop.ClosedLoop.outputs`, recorded per step by the
  simulator), so no trigonometry is repeated in NumPy, and
* incrementally: samples arrive in consecutive chunks (maxima, sums of squares and counts
  are carried), so a batch of many runs never holds every sample of a run.

Results equal :func:`~.metrics.tracking_metrics` on the whole series up to rounding
(summation order; tested to 1e-12).  Non-finite samples propagate to NaN metrics.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from dmeda_ctrl.errors import AnalysisError

from .metrics import TrackingMetrics

__all__ = ["MetricsAccumulator"]


def _peak(values: np.ndarray) -> float:
    """max |values| without a temporary array (NaN propagates)."""
    return float(max(values.max(), -values.min())) if values.size else -math.inf


def _row_peaks(block: np.ndarray) -> list[float]:
    """max |x| of each row of *block* (NaN propagates)."""
    return np.maximum(block.max(axis=1), -block.min(axis=1)).tolist()  # type: ignore[no-any-return]


def _squares(values: np.ndarray) -> float:
    return float(np.einsum("i,i->", values, values))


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
        Minimum |e_y(t0)| [m] for an overshoot to be defined.
    """

    def __init__(
        self,
        t0: float,
        edges: Iterable[float] = (),
        settle_time: float = 5.0,
        edge_window: float = 2.0,
        startup_window: float = 2.0,
        lateral_tolerance: float = 1e-6,
    ) -> None:
        if edge_window < 0 or startup_window < 0 or settle_time < 0:
            raise AnalysisError("settle_time, edge_window and startup_window must be >= 0")
        self.t0 = float(t0)
        self.edges = tuple(float(e) for e in edges)
        self.settle_time = float(settle_time)
        self.edge_window = float(edge_window)
        self.startup_window = float(startup_window)
        self.lateral_tolerance = float(lateral_tolerance)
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
        s, n = self._s, t.size
        # every signal as one contiguous row: each reduction is one pass over a block of rows
        d = np.empty((10 if z2 is not None and xt is not None else 8, n))
        d[0:3] = errors[:, :3].T  # e_x, e_y, e_θ
        np.multiply(d[0], d[0], out=d[3])
        d[3] += d[1] * d[1]
        np.sqrt(d[3], out=d[3])  # e_p
        np.subtract(states[:, 3], refs[:, 3], out=d[4])
        np.subtract(states[:, 4], refs[:, 4], out=d[5])
        if commands is not None:
            np.subtract(commands[:, 0], states[:, 3], out=d[6])
            np.subtract(commands[:, 1], states[:, 4], out=d[7])
        else:
            d[6:8] = 0.0
        peaks = _row_peaks(d[0:4])  # e_x, e_y, e_θ, e_p
        sq = np.einsum("ij,ij->i", d[1:8], d[1:8])  # e_y, e_θ, e_p, dv, dw, cv, cw
        s["ex"].merge(peaks[0], 0.0, n)
        s["ey"].merge(peaks[1], sq[0], n)
        s["eth"].merge(peaks[2], sq[1], n)
        s["ep"].merge(peaks[3], sq[2], n)
        s["dv"].merge(0.0, sq[3], n)
        s["dw"].merge(0.0, sq[4], n)
        k = _steady_start(t, self.t0, self.settle_time)
        if k < n:
            ep_ss, ey_ss = d[3, k:], d[1, k:]
            s["ep_ss"].merge(_peak(ep_ss), _squares(ep_ss), n - k)
            s["ey_ss"].merge(_peak(ey_ss), 0.0, n - k)
        ep, ey = d[3], d[1]
        self._final = float(ep[-1])
        if self._e0 is None:
            self._e0 = float(ey[0])
        if abs(self._e0) > self.lateral_tolerance:
            swing = float(ey.max() if self._e0 < 0 else -ey.min())
            self._swing = math.nan if math.isnan(swing) else max(self._swing, swing)
        self._add_itae(t, ep)
        if z2 is not None and xt is not None:
            self._estimation = True
            np.subtract(z2[:, 0], xt[:, 0], out=d[8])
            np.subtract(z2[:, 1], xt[:, 1], out=d[9])
            for part in self._kept(t):
                block = d[8:10, part]
                peak = _row_peaks(block)
                s["est"].merge(peak[0], _squares(block[0]), block.shape[1])
                s["est_w"].merge(peak[1], 0.0, block.shape[1])
        if commands is not None:
            self._commands = True
            s["cv"].merge(0.0, sq[5], n)
            s["cw"].merge(0.0, sq[6], n)

    def _add_itae(self, t: np.ndarray, ep: np.ndarray) -> None:
        g = (t - self.t0) * ep
        if self._last is not None:  # the trapezoid between the previous chunk and this one
            t_prev, g_prev = self._last
            self._itae += float(0.5 * (t[0] - t_prev) * (g[0] + g_prev))
        if t.size > 1:
            dt = np.diff(t)
            self._itae += 0.5 * float(np.einsum("i,i->", dt, g[1:]) + np.einsum("i,i->", dt, g[:-1]))
        self._last = (float(t[-1]), float(g[-1]))

    def result(self) -> TrackingMetrics:
        """The metrics of every sample added so far.

        Returns
        -------
        TrackingMetrics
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
