"""A robustness study's tasks (analysis/robustness_tasks.py): identical results across executors
(serial, thread, process, dask LocalCluster), pools capped at the tasks and the worker limit, a
failed task stopping the others."""

from __future__ import annotations

import time

import numpy as np
import pytest
from conftest import ROBUSTNESS_SPECS as SPECS

from dmeda_ctrl.analysis.robustness import (
    LoopSpec,
    robustness_study,
)
from dmeda_ctrl.analysis.robustness_tasks import built_once, check_executor


def _study(executor, **kwargs):
    return robustness_study(
        LoopSpec(), SPECS, runs=6, duration=1.0, seed=11, executor=executor, task_runs=2, **kwargs
    )


def test_results_identical_across_executors():
    base = _study("serial")
    assert not base.batch.diverged.any()
    for executor in ("thread", "process"):
        other = _study(executor, workers=2)
        np.testing.assert_array_equal(other.batch.parameters, base.batch.parameters)
        for name, values in base.batch.metrics.items():
            np.testing.assert_array_equal(other.batch.metrics[name], values, err_msg=f"{executor} {name}")
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        dask = _study("dask", scheduler=client)
    for name, values in base.batch.metrics.items():
        np.testing.assert_array_equal(dask.batch.metrics[name], values, err_msg=f"dask {name}")


def test_pools_have_at_most_one_worker_per_task_and_at_most_the_limit(monkeypatch):
    """``--workers 100000 --runs 4`` forked 100000 processes up front: the pool is capped at
    the tasks, and a count over DMEDA_MAX_WORKERS is refused before any pool is made."""
    from dmeda_ctrl.analysis import robustness_tasks
    from dmeda_ctrl.errors import LimitError

    assert check_executor("process", 8, 32, runs=4) == (1, 32)
    assert check_executor("thread", 8, 2, runs=5) == (3, 2)
    assert check_executor("process", 2, 2, runs=100) == (2, 2)
    made: list[int] = []
    real = robustness_tasks.process_pool
    monkeypatch.setattr(robustness_tasks, "process_pool", lambda n: made.append(n) or real(n))
    res = _study("process", workers=8)
    assert made == [3] and res.meta["workers"] == 3  # 6 runs in tasks of 2
    for executor in ("process", "thread"):
        with pytest.raises(
            LimitError,
            match=r"--workers 65 needs 65 workers, more than the limit of 64 \(set DMEDA_MAX_WORKERS",
        ):
            _study(executor, workers=65)
    with pytest.raises(LimitError, match="1000 threads per task.*DMEDA_MAX_WORKERS"):
        _study("serial", threads=1000)
    assert made == [3]
    monkeypatch.setenv("DMEDA_MAX_WORKERS", "100")
    assert check_executor("process", 65, 1, runs=100) == (65, 1)


def test_a_thread_study_stops_its_running_tasks_when_one_fails(monkeypatch):
    """A failed task (or Ctrl-C) stops the map: the other running task ends within a chunk
    (its stop event) instead of finishing its runs of seconds."""
    from dmeda_ctrl.analysis import robustness_tasks

    real = robustness_tasks.batch_task

    def task(spec, params, seeds, settings, stop=None):
        if params.shape[0] == 1:
            time.sleep(0.2)
            raise MemoryError("task failed")
        return real(spec, params, seeds, settings, stop=stop)

    monkeypatch.setattr(robustness_tasks, "batch_task", task)
    start = time.monotonic()
    with pytest.raises(MemoryError, match="task failed"):
        robustness_study(
            LoopSpec(reference="line"), SPECS[:1], runs=3, duration=20000.0, executor="thread",
            workers=2, task_runs=2,
        )  # fmt: skip
    assert time.monotonic() - start < 3.0


def test_built_once_builds_on_a_miss_only_and_caches_nothing_when_the_build_fails():
    cache: dict = {}
    calls = []

    def build():
        calls.append(1)
        return object()

    first = built_once(cache, "a", build)
    assert built_once(cache, "a", build) is first and len(calls) == 1 and cache == {"a": first}

    def fail():
        raise ValueError("no loop")

    with pytest.raises(ValueError, match="no loop"):
        built_once(cache, "b", fail)
    assert "b" not in cache
