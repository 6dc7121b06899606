"""Many runs of one ``--model`` loop with different parameters (one :func:`simulate_loop` each).

:func:`simulate_loop_batch` is the batch of a resolved loop (:class:`~.entry.ModelLoop`, not
the robot): each row of an ``N × n_p`` parameter array replaces the loop's parameter vector
and runs :func:`~.loop_run.simulate_loop` from the same operating point (the controller keeps
its nominal design; only the simulated loop's parameters change), with the same set-point
step and input disturbance for every run.  A run whose checks fail
(:class:`~dmeda_ctrl.errors.DivergenceError`) is marked ``diverged`` with its reason and time,
its metrics NaN, and the others go on.  The runs are serial within a batch (no CasADi map
over runs); a study spreads batches over its executor.  Each run's numbers depend only on its
own parameters, so the result does not depend on how the runs are split.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError, RunStopped

from .batch import BatchResult
from .loop_metrics import StepMetrics
from .loop_run import InputDisturbance, simulate_loop

__all__ = ["LOOP_METRIC_NAMES", "simulate_loop_batch"]

#: Scalar metrics kept per run of a ``--model`` loop (:class:`~.loop_metrics.StepMetrics`
#: without the step size, which every run shares).
LOOP_METRIC_NAMES = tuple(f for f in StepMetrics.__dataclass_fields__ if f != "step")


def simulate_loop_batch(
    ml: Any,
    parameters: Any,
    duration: float,
    dt: float,
    *,
    setpoint: float | None = None,
    disturbance: InputDisturbance | None = None,
    stop: threading.Event | None = None,
) -> BatchResult:
    """Run *ml* once per parameter set.

    Parameters
    ----------
    ml : ModelLoop
        A resolved loop other than the robot.
    parameters : array_like (N, n_p)
        Full parameter vectors by the loop's ``parameters`` layout.
    duration, dt : float
        Simulated time and fixed RK4 step of each run [s].
    setpoint : float, optional
        The reference from t = 0 (:func:`~.loop_run.simulate_loop`).
    disturbance : InputDisturbance, optional
        The input disturbance of every run.
    stop : threading.Event, optional
        Set to end the batch between two runs (raises :class:`~dmeda_ctrl.errors.RunStopped`).

    Returns
    -------
    BatchResult
        Metrics :data:`LOOP_METRIC_NAMES` (NaN where a metric is undefined, e.g. a rise time
        not reached, and for diverged runs); no noise seeds.

    Raises
    ------
    ModelError
        The robot, or parameter vectors of the wrong width.
    """
    if getattr(ml, "is_robot", False) or getattr(ml, "loop", None) is None:
        raise ModelError("simulate_loop_batch runs a --model loop; the robot has simulate_batch()")
    names = tuple(ml.loop.parameters.names)
    p = np.atleast_2d(np.asarray(parameters, dtype=float))
    if p.ndim != 2 or p.shape[1] != len(names):
        raise ModelError(f"parameter sets must be N x {len(names)} ({', '.join(names)}), got shape {p.shape}")
    n = p.shape[0]
    metrics = {k: np.full(n, np.nan) for k in LOOP_METRIC_NAMES}
    diverged = np.zeros(n, dtype=bool)
    at = np.full(n, np.nan)
    reasons: list[str | None] = [None] * n
    for i in range(n):
        if stop is not None and stop.is_set():
            raise RunStopped("the batch was stopped")
        try:
            run = simulate_loop(
                dataclasses.replace(ml, p0=p[i].copy()),
                duration,
                dt,
                setpoint=setpoint,
                disturbance=disturbance,
            )
        except DivergenceError as exc:
            diverged[i], reasons[i] = True, str(exc)
            at[i] = np.nan if exc.t is None else float(exc.t)
            continue
        values = run.metrics.to_dict()
        for k in LOOP_METRIC_NAMES:
            metrics[k][i] = np.nan if values[k] is None else float(values[k])
    meta = {"duration": float(duration), "dt": float(dt), "runs": n, "setpoint": setpoint}
    meta["disturbance"] = None if disturbance is None else disturbance.describe()
    return BatchResult(p, names, metrics, diverged, tuple(reasons), at, (None,) * n, meta=meta)
