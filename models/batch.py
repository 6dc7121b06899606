"""Many runs of one closed loop with different parameters, on worker threads.

:func:`simulate_batch` integrates N parameter sets of one :class:`~.tracking_loop.ClosedLoop`
(an ``N × n_p`` array, or a sequence of ``{name: value}`` mappings by the loop's
``parameters`` layout) with the same compiled fixed-step chunk as
:func:`~.simulation.simulate`, mapped over groups of runs (``Function.map(…, "serial")``: the
runs of a group share each call).  ``threads`` worker threads take the groups from a common
queue, each with its own buffers: the compiled chunk runs without the GIL (CasADi's
``Function.buffer`` evaluation releases it), so one worker integrates while another feeds
its samples to the monitors and metrics in Python — an overlap CasADi's own ``"thread"``
map, which returns only when every run of the call is done, cannot give.  Each run's numbers
depend only on its own parameters and seed, not on the thread or group that ran it.
Memory stays bounded: a group holds
one chunk of samples per run, every run keeps only its streaming metrics
(:class:`~.metrics.MetricsAccumulator`), its divergence monitor and, if asked, a
decimated trace of a few signals.  The states are bitwise those of single runs (same
compiled code), the metrics equal :func:`~.simulation.simulate`'s up to summation rounding.

A run that diverges (:mod:`.monitor`) is marked ``diverged`` with its reason and time; its
metrics are NaN and the other runs go on.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import DivergenceError, ModelError, RunStopped
from dmeda_ctrl.limits import check_limit, limit_value
from dmeda_ctrl.options import require_int
from dmeda_ctrl.rng import make_rng

from .fixed_step import FixedStepSimulator, fixed_step_simulator, initial_state
from .metrics import MetricsAccumulator, TrackingMetrics
from .monitor import DivergenceMonitor, MonitorOptions, divergence_monitor
from .simulation import check_run
from .tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoop

__all__ = ["BatchResult", "simulate_batch", "parameter_matrix", "METRIC_NAMES"]

#: Default runs per group (per mapped call) of :func:`simulate_batch`.
_RUNS_PER_CALL = 2

#: Scalar metrics kept per run (the :class:`~.metrics.TrackingMetrics` fields that vary).
METRIC_NAMES = tuple(
    f
    for f in TrackingMetrics.__dataclass_fields__
    if f not in ("settle_time", "edge_window", "startup_window")
)


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Metrics (and optional decimated traces) of N runs.

    Attributes
    ----------
    parameters : ndarray (N, n_p)
        Parameter vector of each run.
    parameter_names : tuple of str
        Names of the columns of :attr:`parameters`.
    metrics : dict
        Metric name (:data:`METRIC_NAMES`) -> ndarray (N,) (NaN for diverged runs).
    diverged : ndarray (N,) of bool
        Runs stopped by the divergence monitor.
    reasons : tuple
        The one-line message of each diverged run (None otherwise).
    diverged_at : ndarray (N,)
        Time of the divergence [s] (NaN otherwise).
    seeds : tuple
        Noise seed of each run (None without noise).
    trace_times : ndarray or None
        Times of the decimated traces.
    traces : dict
        Signal name -> ndarray (N, len(trace_times)) (empty without traces).
    meta : dict
        Duration, dt, runs per call, threads, ...

    See Also
    --------
    simulate_batch : Builds it.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> loop = dc.closed_loop(reference="line")
    >>> batch = dc.simulate_batch(loop, [{"kv": 80.0}, {"kv": 120.0}], 0.2, dt=0.002, threads=1)
    >>> batch.metric("position_error_max").shape
    (2,)
    >>> row = batch.rows()[0]
    >>> row["kv"], row["diverged"]
    (80.0, False)
    """

    parameters: np.ndarray
    parameter_names: tuple[str, ...]
    metrics: dict[str, np.ndarray]
    diverged: np.ndarray
    reasons: tuple[str | None, ...]
    diverged_at: np.ndarray
    seeds: tuple[int | None, ...]
    trace_times: np.ndarray | None = None
    traces: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.parameters.shape[0])

    def metric(self, name: str) -> np.ndarray:
        """The values of metric *name* over the runs.

        Parameters
        ----------
        name : str
            One of :data:`METRIC_NAMES`.

        Returns
        -------
        ndarray (N,)
            NaN for the runs that diverged.
        """
        if name not in self.metrics:
            import difflib

            close = difflib.get_close_matches(name, list(self.metrics), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ModelError(f"unknown metric {name!r}{hint} valid: {', '.join(self.metrics)}")
        return self.metrics[name]

    def rows(self) -> list[dict[str, Any]]:
        """One dict per run: parameters by name, metrics, divergence.

        Returns
        -------
        list of dict
            The table a CSV or JSON writer takes.
        """
        out = []
        for i in range(len(self)):
            row: dict[str, Any] = {"run": i}
            row.update(zip(self.parameter_names, (float(v) for v in self.parameters[i])))
            row.update({k: float(v[i]) for k, v in self.metrics.items()})
            row.update(diverged=bool(self.diverged[i]), reason=self.reasons[i], seed=self.seeds[i])
            out.append(row)
        return out


def parameter_matrix(loop: ClosedLoop, parameters: Any) -> np.ndarray:
    """Parameter sets as an ``N × n_p`` array (rows from mappings by name, or an array).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop (its ``parameters`` layout names the columns).
    parameters : array_like or sequence of mapping
        ``N × n_p`` numbers, one ``n_p`` vector, or mappings ``{name: value}`` (the others
        keep their defaults).

    Returns
    -------
    ndarray (N, n_p)
        One row per run, columns in the loop's parameter order.
    """
    if isinstance(parameters, Mapping):
        parameters = [parameters]
    if isinstance(parameters, Sequence) and parameters and isinstance(parameters[0], Mapping):
        rows = np.array([loop.parameter_vector(dict(m)) for m in parameters], dtype=float)
    else:
        rows = np.atleast_2d(np.asarray(parameters, dtype=float))
    n_p = loop.p0.size
    if rows.ndim != 2 or rows.shape[1] != n_p or rows.shape[0] < 1:
        raise ModelError(
            f"parameters must be N x {n_p} numbers ({', '.join(loop.parameter_names)}), got {rows.shape}"
        )
    if not np.isfinite(rows).all():
        bad = int(np.argmax(~np.isfinite(rows).all(axis=1)))
        raise ModelError(f"parameter set {bad} is not finite")
    return rows


def _seeds(seeds: Any, n: int, noisy: bool) -> list[int | None]:
    if not noisy:
        return [None] * n
    if seeds is None or isinstance(seeds, (int, np.integer)):
        base = make_rng(None if seeds is None else int(seeds)).integers(0, 2**32, size=n)
        return [int(s) for s in base]
    out: list[int | None] = [int(s) for s in seeds]
    if len(out) != n:
        raise ModelError(f"seeds must give one seed per run ({n}), got {len(out)}")
    return out


@dataclass
class _Run:
    """The state of one run of a group."""

    index: int
    monitor: DivergenceMonitor | None
    metrics: MetricsAccumulator
    rng: np.random.Generator | None
    trace: dict[str, list[np.ndarray]]
    failed: DivergenceError | None = None


def _group_of(name: str) -> tuple[str, int]:
    idx = CLOSED_LOOP_OUTPUTS.index(name)
    for group, (lo, hi) in CLOSED_LOOP_OUTPUTS.groups.items():
        if lo <= idx < hi:
            return group, idx - lo
    raise ModelError(f"output {name!r} has no group")  # pragma: no cover - every signal has one


def _trace_columns(
    loop: ClosedLoop, sim: FixedStepSimulator, names: Sequence[str]
) -> dict[str, tuple[str, int]]:
    """Signal name -> (record group, column) for the decimated traces."""
    out: dict[str, tuple[str, int]] = {}
    states = loop.states.names[: sim.n_record]
    for name in names:
        if name in states:
            out[name] = ("states", states.index(name))
        elif name == "position_error":
            out[name] = ("e", -1)
        elif name in CLOSED_LOOP_OUTPUTS.names and _group_of(name)[0] != "dvc":
            out[name] = _group_of(name)
        else:
            import difflib

            valid = list(states) + [n for n in CLOSED_LOOP_OUTPUTS.names if _group_of(n)[0] != "dvc"]
            valid.append("position_error")
            close = difflib.get_close_matches(name, valid, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ModelError(f"unknown trace signal {name!r}{hint}")
    return out


class _Group:
    """Buffers of one group of runs evaluated by one mapped chunk call."""

    def __init__(self, sim: FixedStepSimulator, size: int) -> None:
        m = sim.steps_per_chunk
        self.sim, self.size, self.m = sim, size, m
        self.run = sim.evaluator(size)
        self.x = np.zeros((size, sim.n_state))
        self.x_next = np.zeros((size, sim.n_state))
        self.p = np.zeros((size, sim.n_parameters))
        self.noise = np.zeros((size * m, 2))
        self.rec = {name: np.zeros((size * m, width)) for name, width in sim.groups}
        self.records = list(self.rec.values())
        self.extremes = np.zeros((3 * size, sim.n_record))

    def call(self, times: np.ndarray, steps: int) -> None:
        self.run(self.x, times, self.p, self.noise, self.x_next, self.records, self.extremes, steps)
        self.x, self.x_next = self.x_next, self.x


def _start_runs(
    loop: ClosedLoop,
    sim: FixedStepSimulator,
    group: _Group,
    index: Sequence[int],
    params: np.ndarray,
    settings: dict[str, Any],
) -> list[_Run]:
    """Initial states, monitors and accumulators of the runs *index* of a group."""
    runs = []
    x0 = settings["x0"]
    for g in range(group.size):
        i = index[min(g, len(index) - 1)]  # a short last group repeats its last run (ignored)
        p = params[i]
        group.p[g] = p
        group.x[g] = initial_state(loop, sim, x0, p)
        if g >= len(index):
            continue
        mon = None
        if settings["monitor"] is not None:
            mon = divergence_monitor(
                loop, settings["duration"], sim.dt, "rk4", x0, p, bool(sim.n_shift), settings["monitor"]
            )
        seed = settings["seeds"][i]
        run = _Run(
            i,
            mon,
            MetricsAccumulator(loop.t0, settings["edges"]),
            None if seed is None else make_rng(seed),
            {},
        )
        if mon is not None:
            head = group.x[g, loop.n_core : loop.n_core + sim.delay_width] if sim.n_shift else None
            try:
                mon.start(loop.t0, group.x[g, : sim.n_record], head)
            except DivergenceError as exc:
                run.failed = exc
        runs.append(run)
    return runs


def _consume(run: _Run, g: int, group: _Group, times: np.ndarray, k0: int, settings: dict[str, Any]) -> None:
    """Feed the new samples of run *g* of the group to its monitor, metrics and trace."""
    if run.failed is not None:
        return
    m, k = group.m, times.size
    rows = group.sim.signals({name: buf[g * m : g * m + k] for name, buf in group.rec.items()})
    if run.monitor is not None:
        ext = group.extremes[3 * g : 3 * g + 3] if k == m else None
        try:
            run.monitor.check_chunk(times, rows["states"], rows.get("applied"), ext)
        except DivergenceError as exc:
            run.failed = exc
            return
    run.metrics.add(times, rows["states"], rows["ref"], rows["e"], rows["z2"], rows["xt"], rows["vc"])
    every = settings["every"]
    if every:
        first = (-k0) % every
        for name, (grp, col) in settings["traces"].items():
            if col < 0:
                e = rows["e"][first::every]
                values = np.sqrt(e[:, 0] ** 2 + e[:, 1] ** 2)
            else:
                values = rows[grp][first::every, col].copy()
            run.trace.setdefault(name, []).append(values)


def _check_traces(trace_every: int, n: int, n_steps: int) -> int:
    every = require_int("trace_every", trace_every, 0)
    if every:
        check_limit("samples", n * (n_steps // every + 1), f"decimated traces of {n} runs")
    return every


def _initial(loop: ClosedLoop, x0: np.ndarray | None, initial_offset: float) -> np.ndarray:
    x = loop.x0(initial_offset) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x.size != loop.n_states or not np.isfinite(x).all():
        raise ModelError(f"x0 must be {loop.n_states} finite numbers")
    return x


def simulate_batch(
    loop: ClosedLoop,
    parameters: Any,
    duration: float,
    dt: float = 1e-3,
    x0: np.ndarray | None = None,
    initial_offset: float = 0.0,
    seeds: int | Sequence[int] | None = None,
    trace_every: int = 0,
    trace_signals: Sequence[str] = ("x", "y", "position_error"),
    threads: int | None = None,
    runs_per_call: int | None = None,
    monitor: bool | MonitorOptions = True,
    delay_method: str = "shift",
    stop: threading.Event | None = None,
) -> BatchResult:
    """Simulate *loop* once per parameter set (fixed-step RK4, groups of runs on worker threads).

    Parameters
    ----------
    loop : ClosedLoop
        The closed loop (its structure and options are shared by every run).
    parameters : array_like or sequence of mapping
        ``N × n_p`` parameter vectors, or mappings ``{name: value}`` (:func:`parameter_matrix`).
    duration : float
        Simulated time of each run [s].
    dt : float
        Fixed step [s].
    x0 : ndarray, optional
        Initial state of every run (default ``loop.x0(initial_offset)``).
    initial_offset : float
        Lateral initial offset [m] when *x0* is not given.
    seeds : int or sequence of int, optional
        Measurement-noise seeds (only with ``loop.options.noise > 0``; without noise every
        run's seed is None): one per run, or one seed from which N run seeds, integers in
        [0, 2**32), are drawn.
    trace_every : int
        Keep every *trace_every*-th sample of *trace_signals* (0: no traces).
    trace_signals : sequence of str
        State or output names (or ``"position_error"``) to trace.
    threads : int, optional
        Worker threads, each running one group of runs at a time (default: the CPU count,
        at most the ``workers`` limit ``DMEDA_MAX_WORKERS``; at most the number of groups;
        more than the limit is refused).  The results do not depend on it.
    runs_per_call : int, optional
        Runs per group, i.e. per mapped call (default 2, fewer when N is small so that every
        worker gets a group); memory grows with ``threads × runs_per_call``.
    monitor : bool or MonitorOptions
        Divergence monitor per run (default on).
    delay_method : {"shift", "pade"}
        Delay representation.
    stop : threading.Event, optional
        Set by another thread to end the batch early: the workers stop within one chunk of
        steps and :class:`~dmeda_ctrl.errors.RunStopped` is raised (no partial result).

    Returns
    -------
    BatchResult
        Per run: the parameter vector, every metric (NaN where the run diverged), the
        divergence flag and message, the noise seed and the optional traces.

    See Also
    --------
    dmeda_ctrl.models.simulation.simulate : One run with its full time series.
    dmeda_ctrl.analysis.robustness.robustness_study : Monte Carlo over parameter distributions.

    Examples
    --------
    >>> import dmeda_ctrl as dc
    >>> loop = dc.closed_loop(reference="line")
    >>> batch = dc.simulate_batch(loop, [{"mass": 10.0}, {"mass": 14.0}], 0.5, dt=0.002,
    ...                           initial_offset=0.1, threads=1)
    >>> batch.parameters[:, loop.parameters.names.index("mass")].tolist()
    [10.0, 14.0]
    >>> batch.diverged.tolist(), batch.metrics["position_error_max"].round(2).tolist()
    ([False, False], [0.1, 0.1])
    """
    params = parameter_matrix(loop, parameters)
    n = params.shape[0]
    check_limit("batch", n, f"a batch of {n} runs")
    duration, dt, n_steps = check_run(duration, dt, "rk4", loop.options.delay)
    default = min(os.cpu_count() or 1, limit_value("workers"))  # a many-core machine: the limit
    threads = require_int("threads", threads if threads is not None else default, 1)
    if runs_per_call is None:
        size = max(1, min(_RUNS_PER_CALL, -(-n // threads)))
    else:
        size = min(require_int("runs_per_call", runs_per_call, 1), n)
    every = _check_traces(trace_every, n, n_steps)
    x0 = _initial(loop, x0, initial_offset)
    opts = MonitorOptions() if monitor is True else (monitor or None)
    sim = fixed_step_simulator(loop, dt, delay_method)
    settings = {
        "x0": x0,
        "duration": n_steps * dt,
        "monitor": opts,
        "seeds": _seeds(seeds, n, loop.options.noise > 0),
        "edges": loop.disturbance.profile.edges_until(loop.t0 + n_steps * dt),
        "every": every,
        "traces": _trace_columns(loop, sim, trace_signals) if every else {},
        "stop": stop,
        "halt": threading.Event(),
    }
    groups = [list(range(start, min(start + size, n))) for start in range(0, n, size)]
    workers = min(threads, len(groups))
    check_limit("workers", workers, f"{workers} worker threads")
    finished = _run_groups(loop, sim, groups, size, workers, params, n_steps, settings)
    return _collect(
        loop, params, finished, n_steps, dt, settings, {"threads": workers, "runs_per_call": size}
    )


def _run_groups(
    loop: ClosedLoop,
    sim: FixedStepSimulator,
    groups: list[list[int]],
    size: int,
    workers: int,
    params: np.ndarray,
    n_steps: int,
    settings: dict[str, Any],
) -> list[_Run]:
    """Every group of runs, on *workers* threads taking groups from one queue (own buffers).

    When a worker fails, or the caller is interrupted (Ctrl-C, SIGTERM), ``settings["halt"]``
    is set: the other workers stop within one chunk, and the first real error is raised (not
    the :class:`RunStopped` of a worker that was halted).
    """
    pending = iter(groups)
    lock, halt = threading.Lock(), settings["halt"]

    def work() -> list[_Run]:
        group = _Group(sim, size)
        done: list[_Run] = []
        while not halt.is_set():
            with lock:
                index = next(pending, None)
            if index is None:
                break
            done += _run_group(loop, sim, group, index, params, n_steps, settings)
        _check_stop(settings)
        return done

    if workers <= 1:
        return work()
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="dmeda-batch") as pool:
        futures = [pool.submit(work) for _ in range(workers)]
        try:
            finished, _ = wait(futures, return_when=FIRST_EXCEPTION)
            if any(f.exception() is not None for f in finished):
                halt.set()  # a failed worker: the others stop within their current chunk
            wait(futures)
        except BaseException:  # Ctrl-C or SIGTERM while waiting: likewise
            halt.set()
            raise
        errors = [e for e in (f.exception() for f in futures) if e is not None]
        if errors:
            raise next((e for e in errors if not isinstance(e, RunStopped)), errors[0])
        return [run for f in futures for run in f.result()]


def _check_stop(settings: dict[str, Any]) -> None:
    """Raise :class:`RunStopped` when the caller's stop event, or the batch's halt, is set."""
    stop = settings.get("stop")
    if stop is not None and stop.is_set():
        raise RunStopped("the batch was stopped before its runs finished")
    if settings["halt"].is_set():
        raise RunStopped("the batch was halted: another of its workers failed or was interrupted")


def _run_group(
    loop: ClosedLoop,
    sim: FixedStepSimulator,
    group: _Group,
    index: list[int],
    params: np.ndarray,
    n_steps: int,
    settings: dict[str, Any],
) -> list[_Run]:
    runs = _start_runs(loop, sim, group, index, params, settings)
    m, n_samples = group.m, n_steps + 1
    level = loop.options.noise
    for k0 in range(0, n_samples, m):
        _check_stop(settings)
        if all(r.failed is not None for r in runs):
            break
        valid = max(0, min(m, n_steps - k0))
        group.noise[:] = 0.0
        for g, run in enumerate(runs):
            if run.rng is not None:
                group.noise[g * m : g * m + valid] = run.rng.uniform(-level, level, size=(valid, 2))
        times = loop.t0 + sim.dt * np.arange(k0, k0 + m, dtype=float)
        k1 = min(k0 + m, n_samples)
        group.call(times, k1 - k0)
        for g, run in enumerate(runs):
            _consume(run, g, group, times[: k1 - k0], k0, settings)
    return runs


def _collect(
    loop: ClosedLoop,
    params: np.ndarray,
    runs: list[_Run],
    n_steps: int,
    dt: float,
    settings: dict[str, Any],
    extra: dict[str, Any],
) -> BatchResult:
    n = params.shape[0]
    metrics = {name: np.full(n, math.nan) for name in METRIC_NAMES}
    diverged = np.zeros(n, dtype=bool)
    when = np.full(n, math.nan)
    reasons: list[str | None] = [None] * n
    every = settings["every"]
    n_trace = n_steps // every + 1 if every else 0
    traces = {name: np.full((n, n_trace), math.nan) for name in settings["traces"]}
    for run in runs:
        i = run.index
        if run.failed is not None:
            diverged[i], when[i], reasons[i] = (
                True,
                run.failed.t if run.failed.t is not None else math.nan,
                str(run.failed),
            )
        else:
            values = run.metrics.result().to_dict()
            for name in METRIC_NAMES:
                v = values.get(name)
                metrics[name][i] = math.nan if v is None else v
        for name, parts in run.trace.items():
            data = np.concatenate(parts)[:n_trace]
            traces[name][i, : data.size] = data
    meta = {"duration": n_steps * dt, "dt": dt, "runs": n, "controller": loop.controller.name, **extra}
    return BatchResult(
        parameters=params,
        parameter_names=loop.parameter_names,
        metrics=metrics,
        diverged=diverged,
        reasons=tuple(reasons),
        diverged_at=when,
        seeds=tuple(settings["seeds"]),
        trace_times=loop.t0 + dt * every * np.arange(n_trace) if every else None,
        traces=traces,
        meta=meta,
    )
