"""Step-response metrics of any closed loop, from sampled series (pure NumPy).

The run starts at the operating point with the output ``y(0) = y0`` and the reference
stepped to ``r`` at t = 0 (step size ``Δ = r − y0``).  Definitions (the contract of
``dmeda track --model``):

* **rise time**: from the first time ``y`` reaches ``y0 + 0.1 Δ`` to the first time it
  reaches ``y0 + 0.9 Δ`` (both linearly interpolated between samples) [s];
* **settling time**: the first sample time after which every sample stays inside the band
  ``|y − r| ≤ 0.02 |Δ|`` (2 %) [s];
* **overshoot**: ``100 · max(0, max_t sign(Δ)(y − r)) / |Δ|`` [%];

  all three are ``None`` when there is no step (``|Δ| ≤ 1e-12 · max(1, |r|)``), and rise
  and settling times are ``None`` when the run ends before they happen;
* **IAE** ``∫ |r − y| dt`` and **ITAE** ``∫ t |r − y| dt`` (trapezoidal, over the whole run);
* **control effort** ``∫ u² dt`` of the controller's command ``u`` and its peak
  ``max |u|`` (the command, before an input disturbance is added to it);
* **estimation errors** (ADRC loops): the peaks of ``|z_{ρ+1} − f|`` (total disturbance
  estimate against the true total disturbance) and ``|z_1 − y|``, over the whole run
  (start-up and the response to the step included).

These are the figures of one set-point step of any SISO loop; the robot's trajectory-tracking
metrics (pose errors along a moving reference, their steady-state and estimation windows)
are :mod:`.metrics`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from dmeda_ctrl.errors import AnalysisError

__all__ = ["StepMetrics", "step_metrics", "RISE_BAND", "SETTLING_BAND"]

#: Fractions of the step between which the rise time is measured.
RISE_BAND = (0.1, 0.9)
#: Half width of the settling band, relative to the step size.
SETTLING_BAND = 0.02


@dataclass(frozen=True)
class StepMetrics:
    """Scalar metrics of one run of a loop (module docstring for the definitions).

    Attributes
    ----------
    step : float
        ``Δ = r − y(0)`` (units of the output).
    rise_time_s, settling_time_s, overshoot_percent : float or None
        Step-response figures (``None``: no step, or not reached in the run).
    iae, itae : float
        Integrals of the absolute error (and time-weighted).
    final_error : float
        ``r − y`` at the last sample.
    control_effort, control_peak : float
        ``∫ u² dt`` and ``max |u|`` of the controller's command.
    estimation_error_max, output_estimation_error_max : float or None
        ESO errors (``None`` for a loop without an ESO).
    """

    step: float
    rise_time_s: float | None
    settling_time_s: float | None
    overshoot_percent: float | None
    iae: float
    itae: float
    final_error: float
    control_effort: float
    control_peak: float
    estimation_error_max: float | None = None
    output_estimation_error_max: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The metrics by name.

        Returns
        -------
        dict
            Every metric by field name (JSON-ready floats).
        """
        return dataclasses.asdict(self)


def _crossing(t: np.ndarray, s: np.ndarray, level: float) -> float | None:
    """First time the (sign-normalised) series *s* reaches *level*, interpolated."""
    above = np.flatnonzero(s >= level)
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(t[0])
    s0, s1 = s[k - 1], s[k]
    return float(t[k - 1] + (level - s0) / (s1 - s0) * (t[k] - t[k - 1]))


def _step_figures(t: np.ndarray, y: np.ndarray, r: float) -> tuple[float | None, ...]:
    """(rise time, settling time, overshoot) of the output *y* stepping to *r*."""
    delta = r - y[0]
    if not abs(delta) > 1e-12 * max(1.0, abs(r)):
        return None, None, None
    s = (y - y[0]) / delta  # 0 at the start, 1 at the reference
    lo, hi = (_crossing(t, s, level) for level in RISE_BAND)
    rise = None if lo is None or hi is None else hi - lo
    outside = np.flatnonzero(np.abs(s - 1.0) > SETTLING_BAND)
    if outside.size == 0:
        settling: float | None = 0.0
    else:
        last = int(outside[-1])
        settling = None if last == t.size - 1 else float(t[last + 1] - t[0])
    overshoot = float(100.0 * max(0.0, float(np.max(s)) - 1.0))
    return rise, settling, overshoot


def _series(name: str, values: ArrayLike, n: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size != n:
        raise AnalysisError(f"{name} has {arr.size} samples, expected {n}")
    if not np.all(np.isfinite(arr)):
        raise AnalysisError(f"{name} has non-finite samples (a diverged run?)")
    return arr


def step_metrics(
    t: ArrayLike,
    y: ArrayLike,
    r: float,
    u: ArrayLike,
    estimation_error: ArrayLike | None = None,
    output_estimation_error: ArrayLike | None = None,
) -> StepMetrics:
    """Metrics of a run whose reference steps to *r* at ``t[0]``.

    Parameters
    ----------
    t : array_like (N,)
        Sample times [s], increasing, N ≥ 2.
    y : array_like (N,)
        Controlled output.
    r : float
        Reference after the step.
    u : array_like (N,)
        Controller command.
    estimation_error, output_estimation_error : array_like (N,), optional
        ``z_{ρ+1} − f`` and ``z_1 − y`` of an ESO.

    Returns
    -------
    StepMetrics
        Rise and settling time [s] and overshoot [%] (None if not reached), IAE, ITAE,
        final error, control effort and the ESO errors (None without an ESO).

    Raises
    ------
    AnalysisError
        Series of the wrong length, fewer than 2 samples, non-finite samples.
    """
    tt = np.asarray(t, dtype=float).ravel()
    n = tt.size
    if n < 2 or not np.all(np.diff(tt) > 0):
        raise AnalysisError("step metrics need at least 2 samples at increasing times")
    yy, uu = _series("y", y, n), _series("u", u, n)
    if not np.isfinite(r):
        raise AnalysisError(f"the reference must be finite, got {r!r}")
    err = np.abs(r - yy)
    rise, settling, overshoot = _step_figures(tt, yy, float(r))
    peaks = [
        None if e is None else float(np.max(np.abs(_series(name, e, n))))
        for name, e in (
            ("estimation_error", estimation_error),
            ("output_estimation_error", output_estimation_error),
        )
    ]
    return StepMetrics(
        step=float(r - yy[0]),
        rise_time_s=rise,
        settling_time_s=settling,
        overshoot_percent=overshoot,
        iae=float(np.trapezoid(err, tt)),
        itae=float(np.trapezoid((tt - tt[0]) * err, tt)),
        final_error=float(r - yy[-1]),
        control_effort=float(np.trapezoid(uu * uu, tt)),
        control_peak=float(np.max(np.abs(uu))),
        estimation_error_max=peaks[0],
        output_estimation_error_max=peaks[1],
    )
