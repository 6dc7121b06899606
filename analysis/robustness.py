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
"""

from __future__ import annotations

import difflib
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from scipy.stats import qmc

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.models.batch import METRIC_NAMES, BatchResult, simulate_batch
from dmeda_ctrl.models.reference import Reference, reference_from_spec
from dmeda_ctrl.models.tracking_loop import ClosedLoop, ClosedLoopOptions, closed_loop
from dmeda_ctrl.optim import minimize
from dmeda_ctrl.options import require_int, require_positive
from dmeda_ctrl.rng import make_rng

from .distributions import DISTRIBUTIONS, Distribution, parse_distribution, parse_distribution_list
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

SAMPLINGS = ("lhs", "sobol", "random")


def parse_distributions(specs: Sequence[str], loop: ClosedLoop | None = None) -> dict[str, Distribution]:
    """Parse ``NAME=KIND(A,B)`` specifications; names are checked against *loop*'s parameters.

    Parameters
    ----------
    specs : sequence of str
        The specifications (:mod:`.distributions`).
    loop : ClosedLoop, optional
        Closed loop whose ``parameters`` layout must contain each name; each distribution
        must stay within its parameter's physical bounds (a ``truncnormal`` is truncated
        to them).

    Returns
    -------
    dict
        Name -> Distribution (in the given order).
    """
    out = parse_distribution_list(specs)
    if loop is not None:
        out = _check_names(loop, out)
    return out


def _check_names(loop: ClosedLoop, dists: Mapping[str, Distribution]) -> dict[str, Distribution]:
    """The distributions for *loop*: every name is one of its parameters, no ``scale``
    multiplies a nominal value of 0 (it would vary nothing: every run would get 0), and each
    stays within its parameter's physical bounds (:meth:`Distribution.bounded`: a
    ``truncnormal`` is truncated to them, a distribution leaving them is refused)."""
    valid = list(loop.parameter_names)
    out: dict[str, Distribution] = {}
    for name, dist in dists.items():
        if name not in valid:
            close = difflib.get_close_matches(name, valid, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown parameter {name!r}{hint} valid: {', '.join(valid)}")
        nominal = float(loop.p0[loop.parameters.index(name)])
        if dist.kind == "scale" and nominal == 0.0:
            raise ConfigError(
                f"{name}={dist}: the nominal {name} of this loop is 0, so a scale varies nothing; "
                "give its values, e.g. uniform(low,high)"
            )
        sig = loop.parameters.signal(name)
        out[name] = dist.bounded(name, sig.minimum, sig.maximum, nominal, sig.unit)
    return out


def parameter_bounds(loop: ClosedLoop, names: Sequence[str]) -> dict[str, tuple[float | None, float | None]]:
    """The physical bounds ``(minimum, maximum)`` of parameters of *loop* (None: unbounded).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop.
    names : sequence of str
        Parameter names.

    Returns
    -------
    dict
        Name -> ``(minimum, maximum)``.
    """
    return {n: (loop.parameters.signal(n).minimum, loop.parameters.signal(n).maximum) for n in names}


def _check_span(spec: LoopRecipe, duration: float) -> None:
    span = getattr(spec, "reference_span", None)
    if span is not None and duration > span:
        raise ConfigError(f"runs of {duration:g} s exceed the loop's reference_span of {span:g} s")


def check_metric(spec: LoopRecipe, metric: str) -> None:
    """Refuse a metric the runs of *spec* do not have ("did you mean").

    Parameters
    ----------
    spec : LoopRecipe
        The study's recipe (its ``metric_names``).
    metric : str
        The ranking / worst-case metric.

    Raises
    ------
    ConfigError
        An unknown metric.
    """
    names = tuple(spec.metric_names)
    if metric not in names:
        close = difflib.get_close_matches(metric, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown metric {metric!r}{hint} valid: {', '.join(names)}")


_LOOPS: dict[LoopSpec, ClosedLoop] = {}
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
    """

    config: Config = field(default_factory=default_config)
    reference: str = "circle"
    controller: str = "dme-da"
    disturbance: str = "constant"
    options: ClosedLoopOptions = field(default_factory=ClosedLoopOptions)
    reference_span: float | None = None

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
            One entry per row of *params*: metrics, divergence flag and reason, seeds.
        """
        loop = self.build()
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
            ``controller``, ``reference`` and ``disturbance`` of the loop.
        """
        return {"controller": self.controller, "reference": self.reference, "disturbance": self.disturbance}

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


def sample_parameters(
    loop: ClosedLoop,
    distributions: Mapping[str, Distribution],
    runs: int,
    sampling: str = "lhs",
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Parameter matrix ``runs × n_p``: the nominal values with the varied ones sampled.

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop (nominal values and names).
    distributions : mapping
        Name -> Distribution.
    runs : int
        Number of parameter sets.
    sampling : {"lhs", "sobol", "random"}
        Design of the uniform samples (``"sobol"``: *runs* a power of 2).
    rng : Generator or int, optional
        The study's generator.

    Returns
    -------
    ndarray (runs, n_p)
        One row per run, columns in the loop's parameter order.

    Raises
    ------
    ConfigError
        Unknown names or sampling, or ``"sobol"`` with *runs* not a power of 2.

    See Also
    --------
    robustness_study : Runs the samples.
    """
    if sampling not in SAMPLINGS:
        close = difflib.get_close_matches(str(sampling), SAMPLINGS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown sampling {sampling!r}{hint} valid: {', '.join(SAMPLINGS)}")
    distributions = _check_names(loop, distributions)
    gen = make_rng(rng)
    d = len(distributions)
    if sampling == "lhs":
        u = qmc.LatinHypercube(d, rng=gen).random(runs)
    elif sampling == "sobol":
        if runs & (runs - 1):  # scipy would warn that the design loses its balance properties
            lo = 1 << (runs.bit_length() - 1)
            raise ConfigError(
                f"sampling 'sobol' needs a power of 2 runs (its balance properties hold only then), "
                f"got {runs}: use {lo} or {2 * lo} runs, or sampling 'lhs'"
            )
        u = qmc.Sobol(d, scramble=True, rng=gen).random(runs)
    else:
        u = gen.random((runs, d))
    p = np.tile(loop.p0, (runs, 1))
    for j, (name, dist) in enumerate(distributions.items()):
        i = loop.parameters.index(name)
        p[:, i] = dist.values(u[:, j], float(loop.p0[i]))
    return p


@dataclass(frozen=True)
class WorstCase:
    """The worst parameter set a search found.

    Attributes
    ----------
    metric : str
        The maximised metric.
    value : float
        Its value there (``inf`` when the run diverged).
    parameters : dict
        Name -> value of the varied parameters.
    diverged : bool
        The worst run diverged.
    reason : str or None
        Its divergence message.
    evaluations : int
        Simulations used.
    algorithm : str
        The optimiser.
    """

    metric: str
    value: float
    parameters: dict[str, float]
    diverged: bool
    reason: str | None
    evaluations: int
    algorithm: str

    def to_dict(self) -> dict[str, Any]:
        """Plain dict.

        Returns
        -------
        dict
            The metric, its worst value and the parameters where it occurs, whether that run
            diverged, the simulations used and the optimiser (JSON-ready).
        """
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class RobustnessResult:
    """Outcome of a Monte Carlo study.

    Attributes
    ----------
    batch : BatchResult
        Parameters, metrics and divergence of every run.
    distributions : dict
        Name -> Distribution of the varied parameters.
    sampling : str
        The design.
    seed : int or None
        The study's seed.
    worst_case : WorstCase or None
        Result of :func:`worst_case_search`, if run.
    meta : dict
        Duration, dt, executor, wall time, runs per second, ...
    bounds : dict
        Name -> physical bounds ``(minimum, maximum)`` of the varied parameters (None:
        unbounded on that side).
    """

    batch: BatchResult
    distributions: dict[str, Distribution]
    sampling: str
    seed: int | None
    worst_case: WorstCase | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, tuple[float | None, float | None]] = field(default_factory=dict)

    def summary(self, metrics: Sequence[str] | None = None) -> dict[str, Any]:
        """Statistics over the runs that did not diverge, and the diverged runs.

        Parameters
        ----------
        metrics : sequence of str, optional
            Metrics to summarise (default: every metric of the runs).

        Returns
        -------
        dict
            ``runs``, ``diverged``, ``diverged_share``, ``metrics`` (name -> mean, p50,
            p95, max, finite count), ``diverged_runs`` (index, parameters, reason),
            ``distributions``, ``parameter_bounds`` (name -> ``[minimum, maximum]``, None:
            unbounded) and ``truncated`` (name -> ``low``, ``high`` and the kept share of
            the normal's probability, for each ``truncnormal``).
        """
        b = self.batch
        ok = ~b.diverged
        stats = {}
        for name in tuple(b.metrics) if metrics is None else metrics:
            v = b.metric(name)[ok]
            v = v[np.isfinite(v)]
            stats[name] = (
                {
                    "mean": float(v.mean()),
                    "p50": float(np.percentile(v, 50)),
                    "p95": float(np.percentile(v, 95)),
                    "max": float(v.max()),
                    "n": int(v.size),
                }
                if v.size
                else {"mean": None, "p50": None, "p95": None, "max": None, "n": 0}
            )
        varied = list(self.distributions)
        idx = [b.parameter_names.index(n) for n in varied]
        failed = [
            {
                "run": int(i),
                "parameters": {n: float(b.parameters[i, j]) for n, j in zip(varied, idx)},
                "reason": b.reasons[i],
            }
            for i in np.flatnonzero(b.diverged)
        ]
        n = len(b)
        return {
            "runs": n,
            "diverged": int(b.diverged.sum()),
            "diverged_share": float(b.diverged.sum() / n) if n else 0.0,
            "metrics": stats,
            "diverged_runs": failed,
            "distributions": {k: str(v) for k, v in self.distributions.items()},
            "parameter_bounds": {k: list(v) for k, v in self.bounds.items()},
            "truncated": {
                k: {"low": v.low, "high": v.high, "kept_probability": v.kept_probability()}
                for k, v in self.distributions.items()
                if v.kind == "truncnormal"
            },
            "sampling": self.sampling,
            "seed": self.seed,
            "worst_case": None if self.worst_case is None else self.worst_case.to_dict(),
            "meta": dict(self.meta),
        }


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
