"""Robustness of a tracking design to parameter uncertainty: Monte Carlo and worst case.

A study varies closed-loop parameters by name (the ``parameters`` layout of
:class:`~dmeda_ctrl.models.closed_loop.ClosedLoop`: plant ``mass``, ``inertia``,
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
:mod:`.robustness_result`; their names are re-exported here.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.models.batch import METRIC_NAMES, BatchResult, simulate_batch
from dmeda_ctrl.models.closed_loop import ClosedLoop, ClosedLoopOptions, closed_loop
from dmeda_ctrl.models.discrete_robot import discretise_dme_da
from dmeda_ctrl.models.reference import Reference, reference_from_spec
from dmeda_ctrl.models.sampled_loop import samples_per_period
from dmeda_ctrl.models.sampled_robot import sampled_robot_batch, sampled_robot_result, simulate_sampled_robot
from dmeda_ctrl.models.simulate import simulate
from dmeda_ctrl.optim import minimize
from dmeda_ctrl.options import require_int, require_positive
from dmeda_ctrl.rng import make_rng

from .distributions import DISTRIBUTIONS, Distribution, parse_distribution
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


_LOOPS: dict[LoopSpec, ClosedLoop] = {}
_CONTROLLERS: dict[LoopSpec, Any] = {}
_LOOPS_LOCK = threading.Lock()


@dataclass(frozen=True)
class LoopSpec:
    """A picklable recipe of a closed loop (what a worker process rebuilds).

    Parameters
    ----------
    config : Config
        Robot, kinematic, dynamic and ESO configuration.
    reference : str
        ``"line"``, ``"circle"`` or a reference file.
    controller : str
        Velocity controller name.
    disturbance : str
        ``"none"``, ``"constant"`` or ``"square"``.
    options : ClosedLoopOptions
        Torque limit, delay, noise, ...
    reference_span : float, optional
        Seconds of a file reference the runs need: only those samples are interpolated
        (:func:`~dmeda_ctrl.models.reference.load_reference`); a study may not run longer.
        Default: the whole file.
    period : float, optional
        Run the discrete DME-DA at this sample period [s] instead of the continuous
        controller: every run is ``dmeda track --period``'s
        (:func:`~dmeda_ctrl.models.sampled_robot.sampled_robot_batch`; ``dt`` must divide it,
        only the plant's parameters may vary, no noise, delay or other controller).
    method, form : str
        With *period*: the ESO's discretisation and form.
    delay_samples : int
        With *period*: the computation delay [samples].
    """

    config: Config = field(default_factory=default_config)
    reference: str = "circle"
    controller: str = "dme-da"
    disturbance: str = "constant"
    options: ClosedLoopOptions = field(default_factory=ClosedLoopOptions)
    reference_span: float | None = None
    period: float | None = None
    method: str = "zoh"
    form: str = "predictive"
    delay_samples: int = 0

    #: Metrics of the runs, and those drawn as histograms.
    metric_names: ClassVar[tuple[str, ...]] = METRIC_NAMES
    histogram_metrics: ClassVar[tuple[str, ...]] = (
        "position_error_max",
        "steady_position_error_max",
        "disturbance_estimate_error_max",
        "overshoot_percent",
    )
    default_metric: ClassVar[str] = "position_error_max"

    def run_batch(
        self,
        params: np.ndarray,
        settings: dict[str, Any],
        seeds: list[int | None] | None = None,
        stop: threading.Event | None = None,
    ) -> BatchResult:
        """The runs of *params* (:func:`~dmeda_ctrl.models.batch.simulate_batch`).

        Parameters
        ----------
        params : ndarray (k, n_p)
            Parameter sets.
        settings : dict
            ``duration``, ``dt``, ``initial_offset``, ``threads`` (and ``runs_per_call``).
        seeds : list, optional
            Noise seeds per run (used when the loop has noise).
        stop : threading.Event, optional
            Ends the batch early.

        Returns
        -------
        BatchResult
        """
        loop = self.build()
        if self.period is not None:
            return sampled_robot_batch(
                loop,
                self.discrete_controller(),
                params,
                settings["duration"],
                substeps=samples_per_period(self.period, settings["dt"]),
                initial_offset=settings["initial_offset"],
                stop=stop,
            )
        noisy = loop.options.noise > 0
        return simulate_batch(
            loop,
            params,
            settings["duration"],
            settings["dt"],
            initial_offset=settings["initial_offset"],
            seeds=[int(s) for s in seeds if s is not None] if noisy and seeds is not None else None,
            threads=settings["threads"],
            runs_per_call=settings.get("runs_per_call"),
            stop=stop,
        )

    def describe(self) -> dict[str, Any]:
        """The study's settings of this loop (``meta`` of the summary).

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {
            "controller": self.controller,
            "reference": self.reference,
            "disturbance": self.disturbance,
        }
        if self.period is not None:
            out.update(
                period=self.period,
                discretisation=self.method,
                form=self.form,
                delay_samples=self.delay_samples,
            )
        return out

    def discrete_controller(self) -> Any:
        """The discrete DME-DA of :attr:`period` (built once per process and spec).

        Returns
        -------
        DiscreteDmeDa

        Raises
        ------
        ModelError
            No period, a controller other than DME-DA, noise or an actuation delay (what the
            discrete controller does not model), bad method, form or delay.
        """
        with _LOOPS_LOCK:
            ctrl = _CONTROLLERS.get(self)
        if ctrl is None:
            if self.period is None:
                raise ModelError("the loop has no sample period: its controller is continuous")
            o = self.options
            for what, bad, why in (
                (
                    f"--controller {self.controller}",
                    self.controller != "dme-da",
                    "the discrete controller is DME-DA",
                ),
                ("--noise", o.noise > 0, "the discrete run has no measurement noise"),
                ("--delay", o.delay > 0, "use --delay-samples N"),
            ):
                if bad:
                    raise ModelError(f"{what} is not an option of --period ({why})")
            ctrl = discretise_dme_da(
                self.period,
                self.method,
                self.form,
                config=self.config,
                torque_limit=o.torque_limit,
                delay_samples=self.delay_samples,
            )
            with _LOOPS_LOCK:
                _CONTROLLERS[self] = ctrl
        return ctrl

    def check_runs(self, duration: float, dt: float, varied: Sequence[str] = ()) -> None:
        """Refuse sampled runs that cannot start, before any work (nothing to check without :attr:`period`).

        Parameters
        ----------
        duration, dt : float
            The study's times [s] (*dt* must divide the period).
        varied : sequence of str
            The varied parameters: with a period only the plant's.

        Raises
        ------
        ModelError
            Naming the problem.
        """
        if self.period is None:
            return
        self.discrete_controller()
        samples_per_period(self.period, dt)
        if duration < self.period:
            raise ModelError(
                f"--duration {duration:g} s is shorter than one sample (--period {self.period:g} s)"
            )
        plant = self.build().parameters.group("plant").names
        other = [n for n in varied if n not in plant]
        if other:
            raise ModelError(
                f"{other[0]}: the discrete controller keeps the design of its configuration, so with "
                f"--period only the plant's parameters can vary ({', '.join(plant)})"
            )

    def rerun(
        self, p: np.ndarray, seed: int | None, duration: float, dt: float, initial_offset: float
    ) -> Any:
        """One run with its traces (the report's worst runs): continuous, or at :attr:`period`.

        Parameters
        ----------
        p : ndarray (n_p,)
            The run's parameter vector.
        seed : int or None
            Its noise seed.
        duration, dt : float
            The study's times [s].
        initial_offset : float
            Lateral initial offset [m].

        Returns
        -------
        SimulationResult

        Raises
        ------
        DivergenceError
            The run diverges.
        """
        loop = self.build()
        if self.period is None:
            return simulate(loop, duration, dt, p=p, seed=seed, initial_offset=initial_offset)
        ctrl = self.discrete_controller()
        steps = samples_per_period(self.period, dt)
        run = simulate_sampled_robot(loop, ctrl, duration, substeps=steps, x0=loop.x0(initial_offset), p=p)
        return sampled_robot_result(loop, ctrl, run, self.describe(), p=p)

    def build(self) -> ClosedLoop:
        """The closed loop (built once per process and spec).

        Returns
        -------
        ClosedLoop
            The loop of this recipe (the same object for an equal spec in one process).
        """
        with _LOOPS_LOCK:
            loop = _LOOPS.get(self)
        if loop is None:
            ref: str | Reference = self.reference
            if self.reference_span is not None:
                ref = reference_from_spec(self.reference, span=self.reference_span)
            loop = closed_loop(self.config, ref, self.disturbance, self.controller, self.options)
            with _LOOPS_LOCK:
                _LOOPS[self] = loop
        return loop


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
