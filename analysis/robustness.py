"""Robustness of a tracking design to parameter uncertainty: Monte Carlo and worst case.

A study varies closed-loop parameters by name (the ``parameters`` layout of
:class:`~dmeda_ctrl.models.tracking_loop.ClosedLoop`: plant ``mass``, ``inertia``,
``friction_theta``, ``disturbance_x``, …, and the gains) with one distribution each::

    mass=normal(20,2)             mean 20, standard deviation 2
    mass=truncnormal(20,10)       the same normal truncated to the physical bounds of mass
    friction_theta=uniform(1.5,2.5)
    disturbance_x=scale(0.8,1.2)  the nominal value times U(0.8, 1.2)
    kv=loguniform(50,200)

A distribution must stay within its parameter's physical bounds (mass > 0, friction
levels >= 0, gains > 0: the bounds of the parameter layout, those ``--config`` is checked
against): ``mass=uniform(-30,-10)`` or ``mass=normal(20,100)`` is refused, not simulated
and counted as diverged; ``truncnormal`` truncates explicitly, and the summary reports it.

The controllers keep their nominal design (they use the configured robot model); only the
simulated plant (and any varied gain) changes.  Samples are a Latin hypercube, a scrambled
Sobol sequence (:mod:`scipy.stats.qmc`) or plain random, mapped through each distribution's
quantile function; one seed gives one :class:`numpy.random.Generator`, which draws the design
and the per-run noise seeds, so a study is reproducible and identical whatever executes it.

Runs are evaluated in tasks of :func:`~dmeda_ctrl.models.batch.simulate_batch` (CasADi map
over threads) by an executor: ``serial``, ``thread``, ``process`` (a local process pool) or
``dask`` (a ``dask.distributed`` scheduler address, or a ``Client``).  Only metrics are kept per
run (bounded memory).  :func:`worst_case_search` maximises a metric over the parameter box
with a continuous optimiser of :mod:`dmeda_ctrl.optim`.

The design (names, bounds, samples) is :mod:`.robustness_design`, the result
:mod:`.robustness_result`, the robot's recipe :mod:`.robot_sweep`; their names are
re-exported here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.optim import minimize
from dmeda_ctrl.options import require_int, require_positive
from dmeda_ctrl.rng import make_rng

from .distributions import DISTRIBUTIONS, Distribution, parse_distribution
from .robot_sweep import LoopSpec
from .robustness_design import (
    SAMPLINGS,
    _check_names,
    check_metric,
    parameter_bounds,
    parse_distributions,
    sample_parameters,
)
from .robustness_result import RobustnessResult, WorstCase
from .robustness_tasks import EXECUTORS, TASK_RUNS, LoopRecipe, check_executor, evaluate_study

__all__ = [
    "DISTRIBUTIONS",
    "SAMPLINGS",
    "EXECUTORS",
    "Distribution",
    "parse_distribution",
    "parse_distributions",
    "parameter_bounds",
    "LoopSpec",
    "LoopRecipe",
    "check_metric",
    "sample_parameters",
    "RobustnessResult",
    "WorstCase",
    "robustness_study",
    "worst_case_search",
    "sweep_benchmark",
]


def _check_span(spec: LoopRecipe, duration: float) -> None:
    span = getattr(spec, "reference_span", None)
    if span is not None and duration > span:
        raise ConfigError(f"runs of {duration:g} s exceed the loop's reference_span of {span:g} s")


def robustness_study(
    spec: LoopRecipe,
    distributions: Mapping[str, Distribution] | Sequence[str],
    runs: int = 100,
    duration: float = 30.0,
    dt: float = 1e-3,
    sampling: str = "lhs",
    seed: int | None = 0,
    executor: str = "serial",
    workers: int | None = None,
    scheduler: Any = None,
    task_runs: int = TASK_RUNS,
    threads: int = 1,
    initial_offset: float = 0.0,
) -> RobustnessResult:
    """Monte Carlo study of *spec* under the parameter *distributions*.

    Parameters
    ----------
    spec : LoopRecipe
        The closed loop: a :class:`LoopSpec` (the robot) or a
        :class:`~.model_sweep.ModelLoopSpec` (a ``--model`` loop).
    distributions : mapping or sequence of str
        Name -> Distribution, or ``NAME=KIND(A,B)`` strings.
    runs : int
        Number of runs.
    duration, dt : float
        Simulated time and fixed step of each run [s].
    sampling : {"lhs", "sobol", "random"}
        Design.
    seed : int, optional
        Seed of the study (design and noise seeds).
    executor : {"serial", "thread", "process", "dask"}
        Where the tasks run.
    workers : int, optional
        Threads / processes of the local pools (default 2; at most one per task, and at
        most the ``workers`` limit, ``DMEDA_MAX_WORKERS``).
    scheduler : str or distributed.Client, optional
        The dask scheduler (``executor="dask"``).
    task_runs : int
        Runs per task.
    threads : int
        Threads of each task's mapped simulation.
    initial_offset : float
        Lateral initial offset of every run [m].

    Returns
    -------
    RobustnessResult
        Every run's parameters, metrics and divergence (``batch``), the distributions and
        design it was drawn with, and the run's metadata; :meth:`RobustnessResult.summary`
        condenses it.

    See Also
    --------
    dmeda_ctrl.models.batch.simulate_batch : The runs, for given parameter sets.
    worst_case_search : The worst parameter set, found by an optimiser.

    Examples
    --------
    Four runs with the mass drawn uniformly in [9, 11] kg (a Latin hypercube):

    >>> import dmeda_ctrl as dc
    >>> from dmeda_ctrl.analysis.robustness import LoopSpec
    >>> study = dc.robustness_study(LoopSpec(reference="line"), ["mass=uniform(9,11)"], runs=4,
    ...                             duration=0.2, dt=0.002, seed=1)
    >>> summary = study.summary()
    >>> summary["runs"], summary["diverged"], summary["distributions"]
    (4, 0, {'mass': 'uniform(9, 11)'})
    >>> masses = study.batch.parameters[:, study.batch.parameter_names.index("mass")]
    >>> bool(((9 <= masses) & (masses <= 11)).all())
    True
    """
    loop = spec.build()
    dists = _check_names(
        loop, distributions if isinstance(distributions, Mapping) else parse_distributions(distributions)
    )
    runs = require_int("runs", runs, 1)
    check_limit("batch", runs, f"a sweep of {runs} runs")
    require_positive("duration", duration)
    _check_span(spec, duration)
    w, size = check_executor(executor, workers, task_runs, runs)
    check_limit("workers", require_int("threads", threads, 1), f"{threads} threads per task")
    gen = make_rng(seed)
    params = sample_parameters(loop, dists, runs, sampling, gen)
    seeds: list[int | None] = [int(s) for s in gen.integers(0, 2**32, size=runs)]
    settings = {"duration": duration, "dt": dt, "initial_offset": initial_offset, "threads": threads}
    start = time.perf_counter()
    batch = evaluate_study(
        spec,
        params,
        seeds,
        settings,
        {"executor": executor, "workers": w, "scheduler": scheduler, "task_runs": size},
    )
    wall = time.perf_counter() - start
    meta = dict(settings, executor=executor, workers=w if executor in ("thread", "process") else None)
    meta.update(wall_time_s=wall, runs_per_second=runs / wall if wall > 0 else None)
    meta.update(spec.describe())
    return RobustnessResult(batch, dists, sampling, seed, None, meta, parameter_bounds(loop, list(dists)))


def worst_case_search(
    spec: LoopRecipe,
    distributions: Mapping[str, Distribution],
    metric: str = "position_error_max",
    evaluations: int = 200,
    duration: float = 30.0,
    dt: float = 1e-3,
    algorithm: str = "pso",
    seed: int | None = 0,
    threads: int = 1,
    initial_offset: float = 0.0,
) -> WorstCase:
    """Maximise *metric* over the box of the varied parameters (a :mod:`dmeda_ctrl.optim` optimiser).

    Each population is one :func:`~dmeda_ctrl.models.batch.simulate_batch`.  A diverged run
    counts as worse than any finite value.

    Parameters
    ----------
    spec : LoopRecipe
        The closed loop (:func:`robustness_study`).
    distributions : mapping
        Name -> Distribution (their :meth:`Distribution.bounds` form the box).
    metric : str
        A name of the recipe's ``metric_names``
        (:data:`~dmeda_ctrl.models.batch.METRIC_NAMES` for the robot).
    evaluations : int
        Simulation budget.
    duration, dt : float
        Simulated time and step [s].
    algorithm : str
        Optimiser name (:func:`dmeda_ctrl.optim.optimizer`).
    seed : int, optional
        Seed of the optimiser.
    threads : int
        Threads of the mapped simulation.
    initial_offset : float
        Lateral initial offset [m].

    Returns
    -------
    WorstCase
        The worst parameter set found, its metric value and the optimiser's record.

    See Also
    --------
    robustness_study : Sampling instead of optimising.
    """
    check_metric(spec, metric)
    _check_span(spec, duration)
    loop = spec.build()
    distributions = _check_names(loop, distributions)
    names = list(distributions)
    idx = [loop.parameters.index(n) for n in names]
    box = np.array([distributions[n].bounds(float(loop.p0[i])) for n, i in zip(names, idx)])
    penalty = 1e12

    settings = {"duration": duration, "dt": dt, "initial_offset": initial_offset, "threads": threads}

    def cost(X: np.ndarray) -> np.ndarray:
        p = np.tile(loop.p0, (X.shape[0], 1))
        p[:, idx] = X
        b = spec.run_batch(p, settings)
        v = np.where(b.diverged, penalty, b.metric(metric))
        return -np.nan_to_num(v, nan=penalty)

    res = minimize(
        cost,
        box[:, 0],
        box[:, 1],
        algorithm=algorithm,
        max_evaluations=require_int("evaluations", evaluations, 1),
        seed=seed,
        vectorized=True,
    )
    best = np.tile(loop.p0, (1, 1))
    best[0, idx] = res.x_best
    final = spec.run_batch(best, dict(settings, threads=1))
    diverged = bool(final.diverged[0])
    value = math.inf if diverged else float(final.metric(metric)[0])
    params = {n: float(v) for n, v in zip(names, res.x_best)}
    return WorstCase(metric, value, params, diverged, final.reasons[0], int(res.evaluations) + 1, algorithm)


def sweep_benchmark(
    runs: int = 32, duration: float = 60.0, dt: float = 1e-3, executor: str = "serial", threads: int = 2
) -> dict[str, Any]:
    """Runs per second of a robustness study (the ``dmeda bench speed`` entry).

    Three varied parameters (mass, yaw friction, ε_d along x), Latin hypercube, paper
    configuration on the circle.

    Parameters
    ----------
    runs : int
        Runs of the study.
    duration, dt : float
        Simulated time and step of each run [s].
    executor : str
        Executor (:data:`EXECUTORS`; ``dask`` needs a scheduler and is not used here).
    threads : int
        Threads of each task's mapped simulation.

    Returns
    -------
    dict
        ``sweep_runs``, ``sweep_wall_s``, ``sweep_runs_per_s``, ``sweep_diverged``.
    """
    spec = LoopSpec()
    dists = parse_distributions(
        ["mass=normal(20,2)", "friction_theta=uniform(1.5,2.5)", "disturbance_x=scale(0.8,1.2)"]
    )
    spec.build()  # the build (and the simulator's compilation) is not part of the rate
    robustness_study(spec, dists, 2, duration, dt, executor=executor, threads=threads)
    res = robustness_study(
        spec, dists, runs, duration, dt, executor=executor, threads=threads, task_runs=max(1, runs // 2)
    )
    return {
        "sweep_runs": runs,
        "sweep_duration_s": duration,
        "sweep_wall_s": res.meta["wall_time_s"],
        "sweep_runs_per_s": res.meta["runs_per_second"],
        "sweep_diverged": int(res.batch.diverged.sum()),
        "sweep_executor": executor,
        "sweep_threads": threads,
    }
