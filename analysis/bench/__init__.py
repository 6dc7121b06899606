"""Paper-reproduction benchmarks behind ``dmeda bench`` (DESIGN.md §8).

* :mod:`.experiments` — :data:`~.experiments.EXPERIMENTS` (table1, fig7 … fig11, table2, speed,
  planning, fmu) and :func:`~.experiments.run_bench` (runs them, writes the report folder
  atomically);
* :mod:`.control`, :mod:`.planning` — the picklable task functions (one simulation / one
  planning repeat);
* :mod:`.exp_control`, :mod:`.exp_planning` — experiments: tasks -> tables, figures, notes;
* :mod:`.runner` — seeds (``SeedSequence.spawn``) and executors (serial, process pool, dask);
* :mod:`.results`, :mod:`.report`, :mod:`.figures` — containers/statistics, CSV/Markdown/HTML,
  figures named after the paper's;
* :mod:`.paper_values` — every number the paper's §4 reports.

Example::

    from dmeda_ctrl.analysis.bench import run_bench, executor
    with executor("process", workers=2) as ex:
        run = run_bench(["fig9", "fig10"], "out", quick=True, seed=0, executor=ex)
"""

from __future__ import annotations

__all__ = ["run_bench", "executor", "EXPERIMENTS"]


def __getattr__(name: str):
    if name in ("run_bench", "EXPERIMENTS"):
        from . import experiments

        return getattr(experiments, name)
    if name == "executor":
        from .runner import executor

        return executor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
