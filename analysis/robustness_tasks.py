"""Tasks and executors of a robustness study (:mod:`.robustness`).

A study's runs are split into tasks of :func:`~dmeda_ctrl.models.batch.simulate_batch`;
:func:`map_tasks` evaluates them serially, in a thread or process pool, or on a
``dask.distributed`` cluster, and returns them in task order, so the merged result
(:func:`merge_batches`) does not depend on the executor.  :func:`batch_task` is a module-level
function of picklable arguments: worker processes and dask workers import it and rebuild
the closed loop from its :class:`~.robustness.LoopSpec`.

An interrupt (Ctrl-C, SIGTERM) or a failed task stops the map at once: queued tasks are
cancelled, the workers of a process pool are ended, the running tasks of a thread pool stop
within one chunk of steps (their stop event), and the futures of a dask client are
cancelled; nothing of the unfinished study is returned.  The pools never have more workers
than tasks, nor more than the ``workers`` limit (:mod:`dmeda_ctrl.limits`).
"""

from __future__ import annotations

import difflib
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, Future, ThreadPoolExecutor, wait
from typing import Any, Protocol, TypeVar

import numpy as np

from dmeda_ctrl.errors import AnalysisError, ConfigError
from dmeda_ctrl.limits import check_limit
from dmeda_ctrl.models.batch import BatchResult
from dmeda_ctrl.options import require_int
from dmeda_ctrl.workers import process_pool

__all__ = [
    "EXECUTORS",
    "LoopRecipe",
    "TASK_RUNS",
    "batch_task",
    "map_tasks",
    "merge_batches",
    "evaluate_study",
    "check_executor",
    "built_once",
]

_T = TypeVar("_T")
_BUILT_LOCK = threading.Lock()


def built_once(cache: dict[Any, _T], key: Any, build: Callable[[], _T]) -> _T:
    """``cache[key]``, made by *build* the first time: what a recipe builds once per process.

    The lock guards the dictionary only; *build* runs outside it (two threads that miss at once
    both build, and the last stored is kept).

    Parameters
    ----------
    cache : dict
        The process's objects by recipe.
    key : hashable
        The recipe.
    build : callable
        ``build() -> object``, called on a miss.

    Returns
    -------
    object
        The cached or the newly built object.
    """
    with _BUILT_LOCK:
        obj = cache.get(key)
    if obj is None:
        obj = build()
        with _BUILT_LOCK:
            cache[key] = obj
    return obj


class LoopRecipe(Protocol):
    """What a study needs of its closed loop: a picklable recipe that builds it and runs it.

    :class:`~dmeda_ctrl.analysis.robustness.LoopSpec` is the robot's recipe,
    :class:`~dmeda_ctrl.analysis.model_sweep.ModelLoopSpec` a ``--model`` loop's.  The
    class attributes ``metric_names`` (the metrics of its runs), ``histogram_metrics`` and
    ``default_metric`` name what a study reports.
    """

    @property
    def metric_names(self) -> tuple[str, ...]:
        """The metrics of the runs (the keys of :attr:`BatchResult.metrics`)."""
        ...

    @property
    def histogram_metrics(self) -> tuple[str, ...]:
        """The metrics drawn as histograms."""
        ...

    @property
    def default_metric(self) -> str:
        """The ranking / worst-case metric without ``--metric``."""
        ...

    def build(self) -> Any:
        """The loop of this recipe: ``parameters`` (a Layout), ``p0``, ``parameter_names``.

        Returns
        -------
        object
            Built once per process and recipe (a worker rebuilds it from the pickled recipe).
        """
        ...

    def run_batch(
        self,
        params: np.ndarray,
        settings: dict[str, Any],
        seeds: list[int | None] | None = None,
        stop: threading.Event | None = None,
    ) -> BatchResult:
        """The runs of the parameter sets *params*.

        Parameters
        ----------
        params : ndarray (k, n_p)
            Rows of full parameter vectors (by the loop's ``parameters`` layout).
        settings : dict
            ``duration``, ``dt`` and the recipe's own settings (:func:`batch_task`).
        seeds : list, optional
            Noise seeds per run (a recipe without noise ignores them).
        stop : threading.Event, optional
            Set to end the runs early.

        Returns
        -------
        BatchResult
            One entry per row of *params*: metrics, divergence flag and reason, seeds.
        """
        ...

    def describe(self) -> dict[str, Any]:
        """The loop's settings recorded in the study's ``meta``.

        Returns
        -------
        dict
            Names and values of the recipe's settings (JSON-ready).
        """
        ...

    @property
    def summary_metrics(self) -> tuple[str, ...]:
        """The metrics of the study's text summary (besides the ranking metric)."""
        ...

    def check_runs(self, duration: float, dt: float, varied: Sequence[str] = ()) -> None:
        """Refuse runs that cannot start (times, limits, the varied parameters), before any work.

        Parameters
        ----------
        duration, dt : float
            The study's times [s].
        varied : sequence of str
            The names of the varied parameters.
        """
        ...


#: Where the tasks of a study run.
EXECUTORS = ("serial", "thread", "process", "dask")

#: Seconds between two looks at the futures of a dask study.
DASK_POLL_S = 0.05

#: Runs per task of a study (default).
TASK_RUNS = 32


def batch_task(
    spec: LoopRecipe,
    params: np.ndarray,
    seeds: list[int | None],
    settings: dict[str, Any],
    stop: threading.Event | None = None,
) -> BatchResult:
    """One task of a study (module level: it runs in worker processes and on dask workers).

    The recipe's :meth:`LoopRecipe.run_batch` (the robot's mapped
    :func:`~dmeda_ctrl.models.batch.simulate_batch`, a model loop's
    :func:`~dmeda_ctrl.models.loop_batch.simulate_loop_batch`).

    Parameters
    ----------
    spec : LoopRecipe
        The closed loop to (re)build.
    params : ndarray (k, n_p)
        The task's parameter sets.
    seeds : list
        Their noise seeds (None without noise).
    settings : dict
        ``duration``, ``dt``, ``initial_offset``, ``threads`` (and ``runs_per_call``).
    stop : threading.Event, optional
        Set to end the task early (:func:`~dmeda_ctrl.models.batch.simulate_batch`).

    Returns
    -------
    BatchResult
        The metrics and divergence of the task's runs.
    """
    return spec.run_batch(params, settings, seeds, stop)


def map_tasks(
    executor: str, fn: Any, tasks: list[tuple[Any, ...]], workers: int, scheduler: Any
) -> list[Any]:
    """Evaluate ``fn(*task)`` for each task; results in task order.

    Parameters
    ----------
    executor : {"serial", "thread", "process", "dask"}
        Where the tasks run.
    fn : callable
        A module-level function (picklable for processes and dask); under the thread
        executor it is called with a keyword ``stop``, a :class:`threading.Event` set when
        the map is abandoned.
    tasks : list of tuple
        Positional arguments of each call.
    workers : int
        Threads / processes of the local pools.
    scheduler : str or distributed.Client
        The dask scheduler (``executor="dask"``).

    Returns
    -------
    list
        ``fn(*task)`` per task, in task order.
    """
    if executor == "serial":
        return [fn(*t) for t in tasks]
    if executor == "thread":
        return _map_threads(fn, tasks, workers)
    if executor == "process":
        with process_pool(workers) as pool:  # on an exception the pool ends its workers
            return _results([pool.submit(fn, *t) for t in tasks])
    return _map_dask(fn, tasks, scheduler)


def _results(futures: list[Future]) -> list[Any]:
    """The futures' results in order; the first failure is raised as soon as it happens."""
    done, _ = wait(futures, return_when=FIRST_EXCEPTION)
    for f in futures:
        exc = f.exception() if f in done else None
        if exc is not None:
            raise exc
    return [f.result() for f in futures]


def _map_threads(fn: Any, tasks: list[tuple[Any, ...]], workers: int) -> list[Any]:
    stop = threading.Event()
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="dmeda-sweep")
    try:
        return _results([pool.submit(fn, *t, stop=stop) for t in tasks])
    except BaseException:  # Ctrl-C, SIGTERM or a failed task: the running tasks stop too
        stop.set()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _map_dask(fn: Any, tasks: list[tuple[Any, ...]], scheduler: Any) -> list[Any]:
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - optional dependency
        raise ConfigError(
            "--executor dask needs dask.distributed (pip install 'dask[distributed]')"
        ) from None
    if scheduler is None:
        raise ConfigError("--executor dask needs --scheduler ADDRESS")
    own = isinstance(scheduler, str)
    try:
        client = Client(scheduler, timeout="10s") if own else scheduler
    except (OSError, TimeoutError) as exc:
        raise AnalysisError(f"cannot connect to the dask scheduler {scheduler}: {exc}") from None
    futures: list[Any] = []
    try:
        for t in tasks:  # one by one: an interrupt while submitting cancels what was sent
            futures.append(client.submit(fn, *t, pure=False))
        _wait_dask(futures)
        return list(client.gather(futures))
    except BaseException:  # Ctrl-C, SIGTERM or a failed task: the cluster drops the rest
        if futures:
            client.cancel(futures)
        raise
    finally:
        if own:
            client.close()


def _wait_dask(futures: list[Any], poll: float = DASK_POLL_S) -> None:
    """Until every future is done or one failed, polled from this thread.

    A blocking ``client.gather`` would leave its coroutine pending in the client's event
    loop when Ctrl-C interrupts it; closing the client then logs asyncio tracebacks.
    """
    pending = list(futures)
    while pending:
        if any(f.status == "error" for f in pending):
            return  # the gather raises its error
        pending = [f for f in pending if not f.done()]
        if pending:
            time.sleep(poll)


def merge_batches(parts: list[BatchResult]) -> BatchResult:
    """The batches of consecutive tasks as one.

    Parameters
    ----------
    parts : list of BatchResult
        In run order.

    Returns
    -------
    BatchResult
        The runs in task order, as if simulated in one batch.
    """
    first = parts[0]
    return BatchResult(
        parameters=np.vstack([p.parameters for p in parts]),
        parameter_names=first.parameter_names,
        metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics},
        diverged=np.concatenate([p.diverged for p in parts]),
        reasons=tuple(r for p in parts for r in p.reasons),
        diverged_at=np.concatenate([p.diverged_at for p in parts]),
        seeds=tuple(s for p in parts for s in p.seeds),
        meta=dict(first.meta, runs=sum(len(p) for p in parts)),
    )


def evaluate_study(
    spec: LoopRecipe,
    params: np.ndarray,
    seeds: list[int | None],
    settings: dict[str, Any],
    run: dict[str, Any],
) -> BatchResult:
    """All parameter sets, in tasks of ``run["task_runs"]`` runs, through the executor.

    Parameters
    ----------
    spec : LoopRecipe
        The closed loop.
    params : ndarray (N, n_p)
        Parameter sets.
    seeds : list
        Noise seeds per run.
    settings : dict
        Run settings (:func:`batch_task`).
    run : dict
        ``executor``, ``workers``, ``scheduler``, ``task_runs``.

    Returns
    -------
    BatchResult
        Every run's metrics, in the order of the parameter sets (whatever the executor).
    """
    size = run["task_runs"]
    tasks = [
        (spec, params[a : a + size], seeds[a : a + size], settings) for a in range(0, params.shape[0], size)
    ]
    return merge_batches(map_tasks(run["executor"], batch_task, tasks, run["workers"], run["scheduler"]))


def check_executor(
    executor: str, workers: int | None, task_runs: int, runs: int | None = None
) -> tuple[int, int]:
    """Validate the executor settings ("did you mean" for an unknown executor).

    Parameters
    ----------
    executor : str
        A name of :data:`EXECUTORS`.
    workers : int, optional
        Pool size (default: 2, at most the CPU count); at most the ``workers`` limit
        (``DMEDA_MAX_WORKERS``) for the local pools.
    task_runs : int
        Runs per task.
    runs : int, optional
        Runs of the study: the pool never has more workers than tasks.

    Returns
    -------
    tuple of int
        ``(workers, task_runs)``.
    """
    if executor not in EXECUTORS:
        close = difflib.get_close_matches(str(executor), EXECUTORS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown executor {executor!r}{hint} valid: {', '.join(EXECUTORS)}")
    w = require_int("workers", workers if workers is not None else min(2, os.cpu_count() or 1), 1)
    if executor in ("thread", "process"):
        check_limit("workers", w, f"--workers {w}")
    size = require_int("task_runs", task_runs, 1)
    if runs is not None:
        w = min(w, -(-require_int("runs", runs, 1) // size))
    return w, size
