"""Paper Table 1 and Fig. 7 benchmarks for the continuous optimisers (equal evaluation budgets).

Protocol (the paper's §"optimisation capability"): D = 30, 500 iterations × 50
ants = 25 000 objective evaluations per run for *every* algorithm, 20 runs.  Run r of every
algorithm on function f uses the same seed (common random numbers), derived from the
master ``seed``.  Population-based optimisers use 50 individuals (ants, particles, DE
population); CMA-ES keeps pycma's default population with IPOP restarts.

:func:`table1` returns best / mean / median / worst (and std) of the best observed value per
run, plus the noise-free value of the returned point (``*_true``; differs from the observed
value only for the noisy Quartic), the raw per-run values, and the paper's numbers.
:func:`fig7_convergence` returns best-so-far curves (median over runs) against
evaluations.  ``quick=True`` runs small versions for smoke tests and ``dmeda bench --quick``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.errors import BenchmarkError
from dmeda_ctrl.io import atomic_path, atomic_write_text, dumps_json
from dmeda_ctrl.optim import optimizer, problem
from dmeda_ctrl.options import require_int
from dmeda_ctrl.terminations import Termination

from .paper_values import TABLE1, TABLE1_ALGORITHM_MAP
from .runner import Executor, Task, progress_default

__all__ = [
    "TABLE1_ALGORITHMS",
    "FIG7_ALGORITHMS",
    "protocol_options",
    "run_seed",
    "one_run",
    "table1",
    "fig7_convergence",
    "plot_convergence",
    "format_table1",
    "write_reports",
]

#: Algorithms of the Table 1 comparison (paper's three + the two external anchors).
TABLE1_ALGORITHMS: tuple[str, ...] = ("de-mmaco", "acor", "pso", "scipy-de", "cma-es")
#: Algorithms of the Fig. 7 convergence curves.
FIG7_ALGORITHMS: tuple[str, ...] = ("de-mmaco", "acor", "pso", "scipy-de", "cma-es")

_FULL = {"runs": 20, "dim": 30, "iterations": 500, "ants": 50}
_FULL_FIG7 = {"runs": 5, "dim": 30, "iterations": 500, "ants": 50}
_QUICK = {"runs": 3, "dim": 10, "iterations": 60, "ants": 20}


def protocol_options(algorithm: str, ants: int) -> dict[str, Any]:
    """Options that give *algorithm* ``ants`` individuals per iteration (paper: 50).

    Parameters
    ----------
    algorithm : str
        Optimiser name.
    ants : int
        Individuals per iteration.

    Returns
    -------
    dict
        The optimiser's options (empty for CMA-ES: pycma's defaults).
    """
    key = algorithm.lower()
    if key in ("de-mmaco", "demmaco"):
        return {"ants": ants, "archive": ants}
    if key in ("acor", "iaco"):
        return {"ants": ants, "archive": ants}
    if key in ("pso", "pso-rrt"):
        return {"particles": ants}
    if key == "ga":
        return {"population": ants}
    if key in ("pso-ga", "psoga"):
        return {"pso": {"particles": ants}}
    if key == "scipy-de":
        return {"population": max(5, ants)}
    if key == "random-search":
        return {"batch": ants}
    return {}  # cma-es: pycma defaults


def run_seed(seed: int, function_index: int, run: int) -> int:
    """Seed of run *run* on function number *function_index* (shared by all algorithms).

    Parameters
    ----------
    seed : int
        Master seed.
    function_index : int
        Position of the function in the protocol.
    run : int
        Run number.

    Returns
    -------
    int
        The run's seed (common random numbers across algorithms).
    """
    return int(np.random.SeedSequence([int(seed), int(function_index), int(run)]).generate_state(1)[0])


def one_run(algorithm: str, function: str, dim: int, budget: int, ants: int, seed: int) -> dict[str, Any]:
    """One optimiser run at the protocol's budget (the unit of work of :func:`table1`).

    Parameters
    ----------
    algorithm, function : str
        Optimiser and benchmark function names.
    dim : int
        Dimension D.
    budget : int
        Objective evaluations (iterations × ants); the run must use exactly this many.
    ants : int
        Individuals per iteration (:func:`protocol_options`).
    seed : int
        The run's seed (:func:`run_seed`).

    Returns
    -------
    dict
        ``algorithm``, ``function``, ``seed``, ``best``, ``best_true``, ``time_s`` and the
        ``history`` array (iteration, evaluations, best so far).
    """
    res = optimizer(algorithm, protocol_options(algorithm, ants)).minimize(
        problem(function, dim), Termination(max_evaluations=budget), seed=seed
    )
    if res.evaluations != budget:
        raise BenchmarkError(f"{algorithm} used {res.evaluations} evaluations, budget {budget}")
    return {
        "algorithm": algorithm,
        "function": function,
        "seed": seed,
        "best": res.f_best,
        "best_true": res.f_true,
        "time_s": res.time_s,
        "history": np.asarray(res.history),
    }


_FIELDS = ("algorithm", "function", "dim", "budget", "ants", "seed")


def _map(
    runs: list[tuple[str, str, int, int, int, int]], workers: int, progress: bool | None, description: str
) -> list[dict[str, Any]]:
    """:func:`one_run` for every tuple of *runs* (serial or a process pool), with a progress bar."""
    show = progress_default() if progress is None else bool(progress)
    tasks = [Task(f"{__name__}:one_run", dict(zip(_FIELDS, r))) for r in runs]
    with Executor("process" if workers > 1 else "serial", workers, progress=show) as ex:
        return ex.map(tasks, description)


def _stats(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    return {
        "best": float(v.min()),
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "worst": float(v.max()),
        "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
    }


def _settings(quick: bool, full: dict[str, int] | None = None, **given: Any) -> dict[str, int]:
    out = dict(_QUICK) if quick else dict(full or _FULL)
    for k, v in given.items():
        if v is not None:
            out[k] = v
    for k in ("runs", "dim", "iterations", "ants"):
        out[k] = require_int(k, out[k], 1)
    return out


def table1(
    runs: int | None = None,
    dim: int | None = None,
    iterations: int | None = None,
    ants: int | None = None,
    seed: int = 0,
    algorithms: Sequence[str] = TABLE1_ALGORITHMS,
    functions: Sequence[str] = ("schwefel12", "quartic"),
    workers: int = 1,
    quick: bool = False,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Paper Table 1 at equal evaluation budgets (budget = iterations × ants per run).

    Parameters
    ----------
    runs, dim, iterations, ants : int or None
        Protocol; None = the paper's 20 runs, D = 30, 500 iterations, 50 ants, or with
        ``quick=True`` 3 runs, D = 10, 60 iterations, 20 ants.
    seed : int
        Master seed.
    algorithms, functions : sequence of str
    workers : int
        Processes (1 = serial).
    quick : bool
        The small protocol above (smoke tests, ``dmeda bench --quick``).
    progress : bool, optional
        Show a progress bar over the runs on a terminal; default: as the enclosing
        ``dmeda bench`` executor (:func:`~dmeda_ctrl.bench.runner.progress_default`).

    Returns
    -------
    dict
        ``{"protocol", "results": {function: {algorithm: {best, mean, median, worst, std,
        best_true, mean_true, median_true, worst_true, runs, runs_true, time_s_mean}}},
        "ranking_by_mean": {function: [...]}, "paper": TABLE1, "paper_map", "time_s"}``.
    """
    s = _settings(quick, runs=runs, dim=dim, iterations=iterations, ants=ants)
    budget = s["iterations"] * s["ants"]
    workers = require_int("workers", workers, 1)
    tasks = [
        (a, f, s["dim"], budget, s["ants"], run_seed(seed, fi, r))
        for fi, f in enumerate(functions)
        for a in algorithms
        for r in range(s["runs"])
    ]
    for f in functions:  # validate names before spawning work
        problem(f, s["dim"])
    for a in algorithms:
        optimizer(a, protocol_options(a, s["ants"]))
    t0 = time.perf_counter()
    out = _map(tasks, workers, progress, "table1")
    wall = time.perf_counter() - t0
    results: dict[str, dict[str, Any]] = {}
    for f in functions:
        results[f] = {}
        for a in algorithms:
            rows = [o for o in out if o["function"] == f and o["algorithm"] == a]
            st = _stats([o["best"] for o in rows])
            st_true = {f"{k}_true": v for k, v in _stats([o["best_true"] for o in rows]).items()}
            results[f][a] = {
                **st,
                **st_true,
                "runs": [o["best"] for o in rows],
                "runs_true": [o["best_true"] for o in rows],
                "seeds": [o["seed"] for o in rows],
                "time_s_mean": float(np.mean([o["time_s"] for o in rows])),
            }
    ranking = {f: sorted(algorithms, key=lambda a: results[f][a]["mean"]) for f in functions}
    return {
        "protocol": {**s, "budget": budget, "seed": seed, "workers": workers, "cpu_count": os.cpu_count()},
        "results": results,
        "ranking_by_mean": ranking,
        "paper": {f: TABLE1[f] for f in functions if f in TABLE1},
        "paper_map": dict(TABLE1_ALGORITHM_MAP),
        "time_s": wall,
    }


def _curve_on_grid(history: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Best-so-far value at each evaluation count of *grid* (step function of the history)."""
    evals, best = history[:, 1], history[:, 2]
    idx = np.searchsorted(evals, grid, side="right") - 1
    return np.where(idx >= 0, best[np.clip(idx, 0, None)], np.inf)


def fig7_convergence(
    functions: Sequence[str] = ("bent_cigar", "discus"),
    runs: int | None = None,
    dim: int | None = None,
    iterations: int | None = None,
    ants: int | None = None,
    seed: int = 0,
    algorithms: Sequence[str] = FIG7_ALGORITHMS,
    workers: int = 1,
    quick: bool = False,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Fig. 7: best-so-far value vs evaluations (median and quartiles over *runs*).

    Parameters
    ----------
    functions : sequence of str
        Benchmark functions (paper: Bent Cigar and Discus).
    runs, dim, iterations, ants : int or None
        Protocol; None = 5 runs, D = 30, 500 iterations, 50 ants (quick: as :func:`table1`).
    seed : int
        Master seed.
    algorithms : sequence of str
        Optimisers compared.
    workers : int
        Processes (1 = serial).
    quick : bool
        The small protocol of :func:`table1`.
    progress : bool, optional
        Progress bar on a terminal (default as :func:`table1`).

    Returns
    -------
    dict
        ``{"protocol", "evaluations": [...] (= iteration × ants), "iterations": [...],
        "curves": {function: {algorithm: {"median": [...], "q25": [...], "q75": [...],
        "final_median": float, "at_iteration_50": float}}}, "time_s"}``.
    """
    s = _settings(quick, _FULL_FIG7, runs=runs, dim=dim, iterations=iterations, ants=ants)
    budget = s["iterations"] * s["ants"]
    tasks = [
        (a, f, s["dim"], budget, s["ants"], run_seed(seed, 100 + fi, r))
        for fi, f in enumerate(functions)
        for a in algorithms
        for r in range(s["runs"])
    ]
    t0 = time.perf_counter()
    out = _map(tasks, require_int("workers", workers, 1), progress, "fig7")
    grid = np.arange(1, s["iterations"] + 1) * s["ants"]
    curves: dict[str, dict[str, Any]] = {}
    for f in functions:
        curves[f] = {}
        for a in algorithms:
            C = np.array(
                [
                    _curve_on_grid(o["history"], grid)
                    for o in out
                    if o["function"] == f and o["algorithm"] == a
                ]
            )
            med = np.median(C, axis=0)
            i50 = min(49, grid.size - 1)
            curves[f][a] = {
                "median": med.tolist(),
                "q25": np.quantile(C, 0.25, axis=0).tolist(),
                "q75": np.quantile(C, 0.75, axis=0).tolist(),
                "final_median": float(med[-1]),
                "at_iteration_50": float(med[i50]),
            }
    return {
        "protocol": {**s, "budget": budget, "seed": seed},
        "evaluations": grid.tolist(),
        "iterations": list(range(1, s["iterations"] + 1)),
        "curves": curves,
        "time_s": time.perf_counter() - t0,
    }


def plot_convergence(data: dict[str, Any], path: str | os.PathLike) -> None:
    """Write the Fig. 7 curves of :func:`fig7_convergence` to an image file (log scale).

    Parameters
    ----------
    data : dict
        What :func:`fig7_convergence` returned.
    path : path-like
        Image file (format from the suffix; written atomically).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    funcs = list(data["curves"])
    fig, axes = plt.subplots(1, len(funcs), figsize=(5.5 * len(funcs), 4), squeeze=False)
    it = np.asarray(data["iterations"])
    for ax, f in zip(axes[0], funcs):
        for a, c in data["curves"][f].items():
            ax.semilogy(it, np.maximum(np.asarray(c["median"]), 1e-300), label=a)
            ax.fill_between(it, np.maximum(c["q25"], 1e-300), np.maximum(c["q75"], 1e-300), alpha=0.15)
        ax.set_title(f"{f} (D={data['protocol']['dim']})")
        ax.set_xlabel(f"iteration (× {data['protocol']['ants']} evaluations)")
        ax.set_ylabel("best-so-far f (median over runs)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=os.path.splitext(str(path))[1].lstrip(".") or "png")
    plt.close(fig)


def format_table1(data: dict[str, Any]) -> str:
    """Plain-text Table 1: ours (observed and noise-free) beside the paper's rows.

    Parameters
    ----------
    data : dict
        What :func:`table1` returned.

    Returns
    -------
    str
        Aligned lines of text, one per row (no trailing newline).
    """
    lines = [
        f"Table 1 (D={data['protocol']['dim']}, {data['protocol']['iterations']} it x "
        f"{data['protocol']['ants']} ants = {data['protocol']['budget']} evals, "
        f"{data['protocol']['runs']} runs)"
    ]
    inv = {v: k for k, v in data["paper_map"].items()}
    for f, per in data["results"].items():
        lines.append(f"{f}:")
        lines.append(
            f"  {'algorithm':<10} {'best':>10} {'mean':>10} {'median':>10} {'worst':>10}   "
            f"{'mean(noise-free)':>16}"
        )
        for a, r in per.items():
            lines.append(
                f"  {a:<10} {r['best']:10.3e} {r['mean']:10.3e} {r['median']:10.3e} {r['worst']:10.3e}   "
                f"{r['mean_true']:16.3e}"
            )
            paper = data["paper"].get(f, {}).get(inv.get(a, ""), None)
            if paper:
                lines.append(
                    f"  {'  paper ' + inv[a]:<10} {paper['best']:10.3e} {paper['mean']:10.3e} "
                    f"{paper['median']:10.3e} {paper['worst']:10.3e}"
                )
    return "\n".join(lines)


def write_reports(
    out: str | os.PathLike,
    quick: bool = False,
    seed: int = 0,
    workers: int = 1,
    runs: int | None = None,
    dim: int | None = None,
    iterations: int | None = None,
    ants: int | None = None,
    algorithms: Sequence[str] = TABLE1_ALGORITHMS,
) -> dict[str, Any]:
    """Run :func:`table1` and :func:`fig7_convergence` and write them into folder *out*.

    Files: ``table1.json``, ``table1.txt``, ``fig7.json``, ``fig7.png`` (atomic writes).

    Parameters
    ----------
    out : path-like
        Output folder (created if needed).
    quick : bool
        The small protocol.
    seed : int
        Master seed.
    workers : int
        Processes (1 = serial).
    runs, dim, iterations, ants : int or None
        Protocol overrides (Fig. 7 uses at most 5 runs).
    algorithms : sequence of str
        Optimisers compared.

    Returns
    -------
    dict
        ``{"files": [...], "table1_mean": {function: {algorithm: mean}}, "ranking_by_mean",
        "time_s"}`` (the shape of a ``dmeda bench`` / demo stage result).
    """

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    t1 = table1(runs, dim, iterations, ants, seed=seed, workers=workers, quick=quick, algorithms=algorithms)
    f7 = fig7_convergence(
        runs=None if runs is None else min(runs, 5),
        dim=dim,
        iterations=iterations,
        ants=ants,
        seed=seed,
        workers=workers,
        quick=quick,
        algorithms=algorithms,
    )
    atomic_write_text(folder / "table1.json", dumps_json(t1))
    atomic_write_text(folder / "table1.txt", format_table1(t1) + "\n")
    atomic_write_text(folder / "fig7.json", dumps_json(f7))
    plot_convergence(f7, folder / "fig7.png")
    return {
        "files": ["table1.json", "table1.txt", "fig7.json", "fig7.png"],
        "table1_mean": {f: {a: r["mean"] for a, r in per.items()} for f, per in t1["results"].items()},
        "ranking_by_mean": t1["ranking_by_mean"],
        "time_s": time.perf_counter() - t0,
    }
