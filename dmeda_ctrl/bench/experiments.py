"""The experiment registry of ``dmeda bench`` and :func:`run_bench` (runs, writes the folder)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.io import check_output_directory, output_directory
from dmeda_ctrl.registry import Registry

from . import exp_codegen, exp_control, exp_planning, exp_sampling, model_loop, model_report
from .report import write_report
from .results import BenchContext, ExperimentResult, Table
from .runner import Executor

__all__ = ["EXPERIMENTS", "ALL", "table2", "run_bench", "BenchRun"]


def table2(ctx: BenchContext) -> ExperimentResult:
    """Table 2: control rows (5 controller columns) + planning rows (planner columns).

    Parameters
    ----------
    ctx : BenchContext
        Budgets, seed and executor of the run.

    Returns
    -------
    ExperimentResult
        Its tables, raw runs and verdicts (``table2``).
    """
    crow, craw, cnotes = exp_control.table2_control(ctx)
    prow, ptim, praw, pnotes = exp_planning.table2_planning(ctx)
    res = ExperimentResult(
        "table2",
        f"Table 2 — practical performance ({ctx.repeats()} repeats, mean ± std, Wilcoxon signed-rank p)",
        [
            Table("table2_control", "Table 2, control rows (columns: controllers; p vs DME-DA)", crow),
            Table("table2_planning", "Table 2, planning rows (columns: planners; p vs DE-MMACO)", prow),
            Table("table2_timing", "Table 2, time and memory rows (columns: planners)", ptim, timing=True),
        ],
        raw=[{"part": "control", **r} for r in craw] + [{"part": "planning", **r} for r in praw],
    )
    res.notes += cnotes + pnotes
    res.notes += _table2_verdicts(crow, prow)
    return res


def _table2_verdicts(crow: list[dict], prow: list[dict]) -> list[str]:
    out = []
    by = {(r["row"], r["column"]): r for r in crow}
    for key, label in (
        ("square_wave_error", "square-wave error"),
        ("noise_error", "noise error"),
        ("delay_overshoot_delay_aware", "delay-aware overshoot"),
    ):
        d = by.get((key, "DME-DA"))
        if d is None:
            continue
        others = [
            r for (k, _), r in by.items() if k == key and r["column"] in ("PSO-GA-PID", "ACO-NN", "GA-SMC")
        ]
        better = [
            r["column"] for r in others if _finite(r["mean"]) and _finite(d["mean"]) and r["mean"] < d["mean"]
        ]
        if better:
            out.append(
                f"NOT reproduced ({label}): {', '.join(better)} beat DME-DA on the mean (DME-DA {d['ours']})."
            )
        else:
            out.append(
                f"Reproduced in direction ({label}): DME-DA {d['ours']} is best among the four columns."
            )
    g = {(r["row"], r["column"]): r for r in prow}
    succ = [r for r in prow if r["row"].endswith("_success")]
    if succ and all(_finite(r["mean"]) and r["mean"] == 100.0 for r in succ):
        out.append(
            "NOT reproduced (success rates): every planner, including the baselines, solves every "
            "connected map and every replanning run (100 %); the paper's 82–98.5 % gaps do not appear."
        )
    de = g.get(("path_growth", "de-mmaco"))
    if de is not None:
        out.append(
            f"Path growth: DE-MMACO {de['ours']} % over A* (paper 5.2 ± 0.12 %: ours is shorter, i.e. optimal "
            "on these maps); IACO and PSO-RRT rows give the baselines' growth."
        )
    out.append(
        "Time and memory are not comparable with the paper's MATLAB figures (125 ms, 45 MB): ours are "
        "numba-compiled planning times and the tracemalloc peak of one planning call (Python "
        "allocations only, not the process)."
    )
    return out


def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float)) and v == v and abs(v) != float("inf")


#: name -> experiment function (order = the order of ``all``).
EXPERIMENTS: Registry[Callable[[BenchContext], ExperimentResult]] = Registry("experiment")
EXPERIMENTS.register("table1", exp_planning.table1, help="Table 1: continuous optimisers")
EXPERIMENTS.register("fig7", exp_planning.fig7, help="Fig. 7: convergence on Bent Cigar and Discus")
EXPERIMENTS.register("fig8", exp_planning.fig8, help="Fig. 8: paths on one grid map")
EXPERIMENTS.register("fig9", exp_control.fig9, help="Fig. 9: line and circle tracking")
EXPERIMENTS.register("fig10", exp_control.fig10, help="Fig. 10: square-wave disturbance estimation")
EXPERIMENTS.register("fig11", exp_control.fig11, help="Fig. 11: velocity tracking")
EXPERIMENTS.register("table2", table2, help="Table 2: practical performance")
EXPERIMENTS.register("speed", exp_planning.speed, help="simulation speed benchmark")
EXPERIMENTS.register("planning", exp_planning.planning, help="planning benchmarks")
EXPERIMENTS.register("fmu", exp_planning.fmu, help="FMU co-simulation benchmark")
EXPERIMENTS.register("codegen", exp_codegen.codegen, help="discrete ESO poles and generated C speed")
EXPERIMENTS.register("model", model_loop.model, help="analyse loop --model: accuracy targets")
EXPERIMENTS.register("report", model_report.report, help="report --model: speed targets")
EXPERIMENTS.register("sampling", exp_sampling.sampling, help="analyse loop --period: sampled-data targets")
ALL = tuple(EXPERIMENTS)


class BenchRun:
    """Outcome of :func:`run_bench`: results per experiment, output folder, wall time."""

    def __init__(self, out: Path, results: list[ExperimentResult], seconds: float, settings: dict[str, Any]):
        self.out = out
        self.results = results
        self.seconds = seconds
        self.settings = settings

    def to_dict(self) -> dict[str, Any]:
        """JSON summary (for ``--json``).

        Returns
        -------
        dict
            ``out``, ``seconds``, ``settings`` and per experiment its title, wall time,
            figures, table names and notes.
        """
        return {
            "out": str(self.out),
            "seconds": self.seconds,
            "settings": self.settings,
            "experiments": {
                r.name: {
                    "title": r.title,
                    "seconds": r.seconds,
                    "figures": r.figures,
                    "tables": [t.name for t in r.tables],
                    "notes": r.notes,
                }
                for r in self.results
            },
        }


def run_bench(
    experiments: Sequence[str],
    out: str | Path,
    quick: bool = False,
    runs: int | None = None,
    seed: int = 0,
    executor: Executor | None = None,
    progress: Callable[[str], None] | None = None,
    force: bool = False,
) -> BenchRun:
    """Run *experiments* and write the report folder *out* atomically.

    Parameters
    ----------
    experiments : sequence of str
        Names from :data:`EXPERIMENTS` (or ``"all"``).
    out : path
        Output folder: new or empty, or earlier dmeda output (replaced only with *force*);
        written as a whole when everything succeeded.
    quick, runs, seed
        Tiny budgets / repeats override / master seed.
    executor : Executor, optional
        Where tasks run (default: serial in this process).
    progress : callable, optional
        ``progress(name)`` called before each experiment.
    force : bool
        Replace *out* if it holds earlier dmeda output.

    Returns
    -------
    BenchRun
        The final folder, the results per experiment, the wall time [s] and the settings.

    Raises
    ------
    OutputPathError
        *out* may not be written (checked before any experiment runs).
    """
    names: list[str] = []
    for e in experiments:
        for n in ALL if e == "all" else (e,):
            n = EXPERIMENTS.canonical(n)
            if n not in names:
                names.append(n)
    if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int) or runs < 2):
        raise ConfigError(f"--runs must be an integer >= 2, got {runs!r}")
    final = check_output_directory(out, force)
    settings: dict[str, Any] = {
        "experiments": names,
        "quick": quick,
        "runs": runs,
        "seed": seed,
        "executor": executor.kind if executor else "serial",
        "workers": executor.workers if executor else 1,
    }
    t0 = time.perf_counter()
    results = []
    with output_directory(out, "dmeda bench", force=force, meta={"experiments": names}) as tmp:
        ctx = BenchContext(
            out=Path(tmp), quick=quick, runs=runs, seed=seed, executor=executor, workers=settings["workers"]
        )
        for n in names:
            if progress is not None:
                progress(n)
            start = time.perf_counter()
            res = EXPERIMENTS[n](ctx)
            res.seconds = time.perf_counter() - start
            results.append(res)
        seconds = time.perf_counter() - t0
        write_report(Path(tmp), results, settings, seconds)
    return BenchRun(final, results, seconds, settings)
