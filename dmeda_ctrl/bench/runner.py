"""Task execution for ``dmeda bench``: seeds, executors (serial, process pool, dask), progress.

A benchmark is a list of :class:`Task` s — a module-level function named by
``"module:function"`` plus keyword arguments, all picklable — run by an :class:`Executor`
that returns the results *in task order*.  Per-task seeds are derived from the master seed
with :meth:`numpy.random.SeedSequence.spawn`, keyed by the experiment name, so a task's seed
depends only on (master seed, experiment, task index) — never on worker scheduling — and the
same seed gives the same numbers whatever the executor.

Progress bars are tqdm's, where tqdm is installed (the ``bench`` extra); without it the
executors run the same, without bars (``dmeda optimize`` works with the core install).
"""

from __future__ import annotations

import importlib
import os
import sys
import zlib
from collections.abc import Sequence
from concurrent.futures import as_completed
from contextvars import ContextVar, Token
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import BenchmarkError, ConfigError
from dmeda_ctrl.workers import WatchedProcessPool, process_pool

try:
    from tqdm import tqdm
except ModuleNotFoundError:  # the core install: no progress bars (pip install 'dmeda-ctrl[bench]')
    tqdm = None

__all__ = [
    "Task",
    "call_task",
    "task_seeds",
    "Executor",
    "executor",
    "run_task",
    "map_tasks",
    "progress_default",
    "EXECUTORS",
]

#: Whether progress bars are wanted, set by an :class:`Executor` used as a context manager so
#: that pools started inside one of its tasks (Table 1 / Fig. 7 run their own) show theirs too.
_PROGRESS: ContextVar[bool] = ContextVar("dmeda_bench_progress", default=False)


def progress_default() -> bool:
    """Whether a progress bar is wanted where the caller did not say.

    Returns
    -------
    bool
        True inside ``with Executor(..., progress=True):`` (``dmeda bench`` in a terminal).
    """
    return _PROGRESS.get()


EXECUTORS = ("serial", "process", "dask")


@dataclass(frozen=True)
class Task:
    """One unit of work: ``function(**kwargs)`` where *function* is ``"module:name"``."""

    function: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    label: str = ""


def run_task(task: Task) -> Any:
    """Import and call the task's function (what the workers execute).

    Parameters
    ----------
    task : Task
        The function name and its keyword arguments.

    Returns
    -------
    object
        What the function returned.
    """
    module, _, name = task.function.partition(":")
    fn = getattr(importlib.import_module(module), name)
    return fn(**task.kwargs)


def task_seeds(master: int, experiment: str, n: int) -> list[int]:
    """*n* independent 32-bit seeds for *experiment* from the *master* seed (SeedSequence.spawn).

    Parameters
    ----------
    master : int
        The master seed (``dmeda bench --seed``), >= 0.
    experiment : str
        The experiment's key (its CRC-32 is mixed into the seed sequence).
    n : int
        Number of seeds.

    Returns
    -------
    list of int
        The seeds, independent of the worker scheduling.
    """
    if isinstance(master, bool) or not isinstance(master, (int, np.integer)) or master < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {master!r}")
    key = zlib.crc32(experiment.encode("utf-8"))
    children = np.random.SeedSequence([int(master), key]).spawn(int(n))
    return [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]


class Executor:
    """Runs task lists; results come back in task order.

    Parameters
    ----------
    kind : {"serial", "process", "dask"}
    workers : int
        Processes of the local pool (``process``) — ignored by ``serial``.
    scheduler : str, optional
        dask.distributed scheduler address (``dask``); a ``distributed.Client`` object is
        accepted too (e.g. one bound to a ``distributed.LocalCluster``).
    progress : bool
        Show a tqdm bar on stderr.
    """

    def __init__(
        self, kind: str = "process", workers: int = 2, scheduler: Any = None, progress: bool = False
    ) -> None:
        if kind not in EXECUTORS:
            raise ConfigError(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
        if kind == "dask" and scheduler is None:
            raise ConfigError("--executor dask needs --scheduler ADDRESS")
        self.kind = kind
        self.workers = int(workers)
        self.scheduler = scheduler
        self.progress = bool(progress)
        self._client = None
        self._pool: WatchedProcessPool | None = None
        self._tokens: list[Token[bool]] = []

    # -- lifecycle ---------------------------------------------------------------
    def __enter__(self) -> Executor:
        self._tokens.append(_PROGRESS.set(self.progress or _PROGRESS.get()))
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._tokens:
            _PROGRESS.reset(self._tokens.pop())
        self.close()

    def close(self) -> None:
        """Shut the pool down / disconnect from the scheduler (only what we created)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._client is not None and isinstance(self.scheduler, str):
            self._client.close()
        self._client = None

    def _dask_client(self):
        if self._client is None:
            try:
                from distributed import Client
            except ImportError:  # pragma: no cover - optional dependency
                raise BenchmarkError(
                    "--executor dask needs dask.distributed (pip install 'dask[distributed]')"
                ) from None
            if isinstance(self.scheduler, str):
                try:
                    self._client = Client(self.scheduler, timeout="10s")
                except (OSError, TimeoutError) as exc:
                    raise BenchmarkError(
                        f"cannot connect to dask scheduler {self.scheduler}: {exc}"
                    ) from None
            else:
                self._client = self.scheduler
        return self._client

    # -- mapping -----------------------------------------------------------------
    def map(self, tasks: Sequence[Task], description: str = "") -> list[Any]:
        """Run *tasks*; return their results in order (errors propagate).

        Parameters
        ----------
        tasks : sequence of Task
            The work.
        description : str
            Label of the progress bar.

        Returns
        -------
        list
            One result per task, in task order.
        """
        tasks = list(tasks)
        if not tasks:
            return []
        bar = _bar(len(tasks), description, self.progress)
        try:
            if self.kind == "serial" or (self.kind == "process" and self.workers == 1):
                out = []
                for t in tasks:
                    out.append(run_task(t))
                    bar.update(1)
                return out
            if self.kind == "process":
                return self._map_pool(tasks, bar)
            client = self._dask_client()
            futures = client.map(run_task, tasks, pure=False)
            from distributed import as_completed as dask_completed

            index = {f.key: i for i, f in enumerate(futures)}
            results: list[Any] = [None] * len(tasks)
            try:
                for fut in dask_completed(futures):
                    results[index[fut.key]] = fut.result()
                    bar.update(1)
            except BaseException:  # Ctrl-C, SIGTERM or a failed task: the cluster drops the rest
                client.cancel(futures)
                raise
            return results
        finally:
            bar.close()

    def _map_pool(self, tasks: list[Task], bar: tqdm) -> list[Any]:
        """The tasks on the process pool; on an interrupt or a failed task the pool's queued
        tasks are cancelled and its workers ended at once (a new pool serves the next map)."""
        if self._pool is None:
            self._pool = process_pool(self.workers)
        pool = self._pool
        try:
            futures = {pool.submit(run_task, t): i for i, t in enumerate(tasks)}
            results: list[Any] = [None] * len(tasks)
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
            return results
        except BaseException:
            self._pool = None
            pool.stop()
            raise


class _NoBar:
    """What :func:`_bar` gives without tqdm: a bar that shows nothing."""

    def update(self, n: int = 1) -> None:
        """Count *n* more tasks done (nothing shown)."""

    def close(self) -> None:
        """End the bar (nothing shown)."""


def _bar(total: int, description: str, enabled: bool) -> Any:
    """A tqdm bar on stderr, shown only when *enabled*, stderr is a terminal and tqdm is installed."""
    if tqdm is None:
        return _NoBar()
    return tqdm(
        total=total,
        desc=description,
        file=sys.stderr,
        leave=False,
        disable=not (enabled and sys.stderr.isatty()),
    )


def executor(
    kind: str = "process", workers: int | None = None, scheduler: Any = None, progress: bool = False
) -> Executor:
    """Factory for :class:`Executor` (``workers`` default: 2, capped at the CPU count).

    Parameters
    ----------
    kind : {"serial", "process", "dask"}
        Where tasks run.
    workers : int, optional
        Local processes.
    scheduler : str or distributed.Client, optional
        dask scheduler (``kind="dask"``).
    progress : bool
        Progress bars on a terminal.

    Returns
    -------
    Executor
        Ready to map task lists; a process pool starts on its first use.
    """
    if workers is None:
        workers = max(1, min(2, os.cpu_count() or 1))
    return Executor(kind, workers, scheduler, progress)


def map_tasks(ex: Executor | None, tasks: Sequence[Task], description: str = "") -> list[Any]:
    """``ex.map(tasks)`` or a serial run when *ex* is None.

    Parameters
    ----------
    ex : Executor or None
        The executor.
    tasks : sequence of Task
        The work.
    description : str
        Label of the progress bar.

    Returns
    -------
    list
        One result per task, in task order.
    """
    return (ex or Executor("serial")).map(tasks, description)


def call_task(ex: Executor | None, function: str, description: str = "", **kwargs: Any) -> Any:
    """One task ``function(**kwargs)``: on the cluster under a dask executor, else here.

    A single task gains nothing from a local process pool, so only dask runs it remotely.

    Parameters
    ----------
    ex : Executor or None
        The bench's executor.
    function : str
        ``"module:function"`` of the task.
    description : str
        Label of the progress bar.
    **kwargs
        The task's keyword arguments.

    Returns
    -------
    Any
        The task's result.
    """
    remote = ex if ex is not None and ex.kind == "dask" else None
    return map_tasks(remote, [Task(function, kwargs)], description)[0]
