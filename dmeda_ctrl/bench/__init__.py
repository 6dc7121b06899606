"""Paper-reproduction benchmarks behind ``dmeda bench``: the paper's Table 1, Figs. 7-11 and
Table 2, each with the paper's own number beside ours (see README, "Reproducing the paper").

* :mod:`.experiments` — :data:`~.experiments.EXPERIMENTS` (table1, fig7 … fig11, table2, speed,
  planning, fmu, model, codegen, sampling) and :func:`~.experiments.run_bench` (runs them, writes the report folder
  atomically);
* :mod:`.control`, :mod:`.planning` — the picklable task functions (one simulation / one
  planning repeat);
* :mod:`.exp_control`, :mod:`.exp_planning` — experiments: tasks -> tables, figures, notes;
* :mod:`.exp_codegen` — discrete ESO pole placement and the generated C step's speed;
* :mod:`.exp_sampling` — the sampled-data analysis against the continuous loop (T → 0, first order);
* :mod:`.tuning` — the offline tuning script of the baseline controllers' gains;
* :mod:`.runner` — seeds (``SeedSequence.spawn``) and executors (serial, process pool, dask);
* :mod:`.results`, :mod:`.report`, :mod:`.figures` — containers/statistics, CSV/Markdown/HTML,
  figures named after the paper's;
* :mod:`.paper_values` — every number the paper's §4 reports.

Example::

    from dmeda_ctrl.bench import run_bench, executor
    with executor("process", workers=2) as ex:
        run = run_bench(["fig9", "fig10"], "out", quick=True, seed=0, executor=ex)
"""

from __future__ import annotations

from dmeda_ctrl._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(
    __name__, {"run_bench": "experiments", "EXPERIMENTS": "experiments", "executor": "runner"}
)
