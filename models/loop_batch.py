"""Many runs of one ``--model`` loop with different parameters, mapped by CasADi.

:func:`simulate_loop_batch` is the batch of a resolved loop (:class:`~.entry.ModelLoop`, not
the robot): each row of an ``N × n_p`` parameter array is the parameter vector of one run of
:func:`~.loop_run.simulate_loop` from the same operating point (the controller keeps its
nominal design; only the simulated loop's parameters change), with the same set-point step
and input disturbance for every run.  The run is built once
(:func:`~.loop_run.prepare_loop_run`) and its RK4 ``mapaccum`` mapped over groups of
:data:`RUNS_PER_CALL` runs (``Function.map``, serial); every run is then checked and its
metrics computed exactly as :func:`~.loop_run.simulate_loop` does.  A run whose checks fail
(:class:`~dmeda_ctrl.errors.DivergenceError`) is marked ``diverged`` with its reason and time,
its metrics NaN, and the others go on.  Each run's numbers depend only on its own parameters
(the mapped function evaluates each column alone), so the result does not depend on how the
runs are split into groups or tasks.

With a sample ``period`` every run is :func:`~.sampled_loop.simulate_sampled_loop`'s (the
loop's ADRC controller discretised once, held between samples on the continuous plant): the
run is built once (:func:`~.sampled_loop.prepare_sampled_loop_run`) and simulated per
parameter set, each run exactly the one ``dmeda track --model … --period T`` makes with those
parameters; a run the sampled loop makes diverge is marked ``diverged`` the same way.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError, RunStopped
from dmeda_ctrl.limits import limit_value

from .batch import BatchResult
from .loop_metrics import StepMetrics
from .loop_run import InputDisturbance, prepare_loop_run
from .sampled_loop import prepare_sampled_loop_run

__all__ = ["LOOP_METRIC_NAMES", "RUNS_PER_CALL", "simulate_loop_batch"]

#: Runs integrated by one mapped call at most (bounds the memory: this many runs' samples at
#: once, fewer when their samples would exceed the ``samples`` limit together).
RUNS_PER_CALL = 8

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
    period: float | None = None,
    method: str = "zoh",
    form: str = "predictive",
    delay_samples: int = 0,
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
        Set to end the batch between two groups of runs (raises
        :class:`~dmeda_ctrl.errors.RunStopped`).
    period : float, optional
        Run the controller discretely at this sample period [s] (*dt* must divide it).
    method, form, delay_samples
        The discrete controller (:func:`~.sampled_loop.simulate_sampled_loop`; with *period*).

    Returns
    -------
    BatchResult
        Metrics :data:`LOOP_METRIC_NAMES` (NaN where a metric is undefined, e.g. a rise time
        not reached, and for diverged runs); no noise seeds.

    Raises
    ------
    ModelError
        The robot, parameter vectors of the wrong width, or (with *period*) the refusals of
        :func:`~.sampled_loop.simulate_sampled_loop`.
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
    runs = _BatchRuns(metrics, diverged, at, reasons)
    if period is None:
        _continuous_runs(ml, p, duration, dt, setpoint, disturbance, stop, runs)
    else:
        prep = prepare_sampled_loop_run(
            ml,
            duration,
            dt,
            period,
            method=method,
            form=form,
            delay_samples=delay_samples,
            setpoint=setpoint,
            disturbance=disturbance,
        )
        for i in range(n):
            if stop is not None and stop.is_set():
                raise RunStopped("the batch was stopped")
            runs.record(i, partial(prep.simulate, p[i]))
    meta = {"duration": float(duration), "dt": float(dt), "runs": n, "setpoint": setpoint}
    meta["disturbance"] = None if disturbance is None else disturbance.describe()
    if period is not None:
        meta.update(period=float(period), discretisation=method, form=form, delay_samples=int(delay_samples))
    return BatchResult(p, names, metrics, diverged, tuple(reasons), at, (None,) * n, meta=meta)


@dataclass(frozen=True)
class _BatchRuns:
    """The per-run records of a batch, filled run by run."""

    metrics: dict[str, np.ndarray]
    diverged: np.ndarray
    at: np.ndarray
    reasons: list[str | None]

    def record(self, i: int, simulate: Callable[[], Any]) -> None:
        """Run *simulate* as run *i*: its metrics, or its divergence (reason, time)."""
        try:
            run = simulate()
        except DivergenceError as exc:
            self.diverged[i], self.reasons[i] = True, str(exc)
            self.at[i] = np.nan if exc.t is None else float(exc.t)
            return
        values = run.metrics.to_dict()
        for name in LOOP_METRIC_NAMES:
            self.metrics[name][i] = np.nan if values[name] is None else float(values[name])


def _continuous_runs(
    ml: Any,
    p: np.ndarray,
    duration: float,
    dt: float,
    setpoint: float | None,
    disturbance: InputDisturbance | None,
    stop: threading.Event | None,
    runs: _BatchRuns,
) -> None:
    """The continuous runs: RK4 ``mapaccum`` mapped over groups of :data:`RUNS_PER_CALL`."""
    prep = prepare_loop_run(ml, duration, dt, setpoint=setpoint, disturbance=disturbance)
    steps = prep.times.size - 1
    per_run = (steps + 1) * (ml.loop.states.size + 1)  # a run alone is within the limit
    size = max(1, min(RUNS_PER_CALL, limit_value("samples") // per_run))
    for a in range(0, p.shape[0], size):
        if stop is not None and stop.is_set():
            raise RunStopped("the batch was stopped")
        rows = p[a : a + size]
        k = rows.shape[0]
        p_steps = np.repeat(rows.T, steps, axis=1)  # the run's p is per step: one block of steps per run
        traj = np.asarray(prep.run.map(k)(prep.x0, prep.times[None, :-1], p_steps, prep.u), dtype=float)
        for j in range(k):
            runs.record(a + j, partial(prep.finish, traj[:, j * steps : (j + 1) * steps], rows[j]))
