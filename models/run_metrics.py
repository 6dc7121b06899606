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


class _Stat:
    """Running maximum of |x|, sum of squares and count of one signal."""

    __slots__ = ("peak", "squares", "count")

    def __init__(self) -> None:
        self.peak = -math.inf
        self.squares = 0.0
        self.count = 0

    def add(self, values: np.ndarray, rms: bool = True) -> None:
        if values.size == 0:
            return
        peak = float(np.max(np.abs(values)))
        self.peak = math.nan if math.isnan(peak) or math.isnan(self.peak) else max(self.peak, peak)
        if rms:
            self.squares += float(np.einsum("i,i->", values, values))
        self.count += values.size

    def max(self) -> float:
        return self.peak if self.count else math.nan

    def rms(self) -> float:
        return math.sqrt(self.squares / self.count) if self.count else math.nan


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

    def _keep(self, t: np.ndarray) -> np.ndarray:
        """Samples outside the start-up and edge windows (as :func:`~.metrics.estimation_mask`)."""
        keep = ~((t >= self.t0) & (t < self.t0 + self.startup_window))
        for edge in self.edges:
            keep &= ~((t >= edge) & (t < edge + self.edge_window))
        return keep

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
            Sample times.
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
        s = self._s
        ex, ey, eth = errors[:, 0], errors[:, 1], errors[:, 2]
        ep = np.sqrt(ex * ex + ey * ey)
        steady = (t - self.t0) >= self.settle_time
        s["ep"].add(ep)
        s["ey"].add(ey)
        s["ex"].add(ex, rms=False)
        s["eth"].add(eth)
        if steady.any():
            s["ep_ss"].add(ep[steady])
            s["ey_ss"].add(ey[steady], rms=False)
        s["dv"].add(states[:, 3] - refs[:, 3])
        s["dw"].add(states[:, 4] - refs[:, 4])
        self._final = float(ep[-1])
        if self._e0 is None:
            self._e0 = float(ey[0])
        if abs(self._e0) > self.lateral_tolerance:
            self._swing = float(np.maximum(self._swing, np.max(-np.sign(self._e0) * ey)))
        self._add_itae(t, ep)
        if z2 is not None and xt is not None:
            self._estimation = True
            keep = self._keep(t)
            err = np.abs(z2 - xt)[keep]
            s["est"].add(err[:, 0])
            s["est_w"].add(err[:, 1], rms=False)
        if commands is not None:
            self._commands = True
            s["cv"].add(commands[:, 0] - states[:, 3])
            s["cw"].add(commands[:, 1] - states[:, 4])

    def _add_itae(self, t: np.ndarray, ep: np.ndarray) -> None:
        rel = t - self.t0
        if self._last is not None:
            rel = np.concatenate(([self._last[0] - self.t0], rel))
            tt = np.concatenate(([self._last[0]], t))
            ee = np.concatenate(([self._last[1]], ep))
        else:
            tt, ee = t, ep
        if tt.size > 1:
            self._itae += float(np.sum(0.5 * np.diff(tt) * (rel[1:] * ee[1:] + rel[:-1] * ee[:-1])))
        self._last = (float(t[-1]), float(ep[-1]))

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
