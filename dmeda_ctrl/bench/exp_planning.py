"""Optimisation and planning experiments of ``dmeda bench``: Table 1, Fig. 7, Fig. 8, Table 2
planning rows and the performance suites (speed, planning, fmu)."""

from __future__ import annotations

import importlib
import math
from typing import Any

from . import paper_values as pv
from .planning import MOVINGAI_MAPS, PLANNERS
from .results import BenchContext, ExperimentResult, Table, fmt, fmt_pm, mean_std, wilcoxon_p
from .runner import Task, map_tasks, task_seeds

__all__ = ["table1", "fig7", "fig8", "table2_planning", "speed", "planning", "fmu"]

_P = "dmeda_ctrl.bench.planning"


def _workers(ctx: BenchContext) -> int:
    ex = ctx.executor
    return ex.workers if ex is not None and ex.kind == "process" else 1


def _call(ctx: BenchContext, function: str, description: str, **kwargs: Any) -> Any:
    """One task through the executor (dask runs it remotely; process pools pass workers on)."""
    return map_tasks(
        ctx.executor if ctx.executor is not None and ctx.executor.kind == "dask" else None,
        [Task(function, kwargs)],
        description,
    )[0]


# --------------------------------------------------------------------------- Table 1 / Fig. 7
def _opt_protocol(ctx: BenchContext, runs: int | None) -> dict[str, Any]:
    """Full: the paper's protocol (None = the benchmark's defaults); quick: a 2-run D = 5 toy."""
    if ctx.quick:
        return {"runs": runs or 2, "dim": 5, "iterations": 20, "ants": 10, "quick": True}
    return {"runs": runs, "quick": False}


def table1(ctx: BenchContext) -> ExperimentResult:
    """Table 1 via :func:`dmeda_ctrl.bench.continuous.table1` (+ scipy DE, CMA-ES)."""
    data = _call(
        ctx,
        "dmeda_ctrl.bench.continuous:table1",
        "table1",
        seed=ctx.seed,
        workers=_workers(ctx),
        **_opt_protocol(ctx, ctx.runs),
    )
    inv = {v: k for k, v in data["paper_map"].items()}
    rows, raw = [], []
    for f, per in data["results"].items():
        for a, r in per.items():
            paper = data["paper"].get(f, {}).get(inv.get(a, ""), {})
            rows.append(
                {
                    "function": f,
                    "algorithm": a,
                    "paper_name": inv.get(a, "(anchor)"),
                    "best": r["best"],
                    "paper_best": paper.get("best"),
                    "mean": r["mean"],
                    "paper_mean": paper.get("mean"),
                    "median": r["median"],
                    "paper_median": paper.get("median"),
                    "worst": r["worst"],
                    "paper_worst": paper.get("worst"),
                    "std": r["std"],
                    "mean_noise_free": r["mean_true"],
                }
            )
            for i, (v, vt, s) in enumerate(zip(r["runs"], r["runs_true"], r["seeds"])):
                raw.append({"function": f, "algorithm": a, "run": i, "seed": s, "best": v, "best_true": vt})
    timing = [
        {"function": f, "algorithm": a, "time_s_mean": r["time_s_mean"]}
        for f, per in data["results"].items()
        for a, r in per.items()
    ]
    p = data["protocol"]
    res = ExperimentResult(
        "table1",
        f"Table 1 — continuous optimisers (D={p['dim']}, {p['budget']} evaluations, {p['runs']} runs)",
        [
            Table("table1", "Table 1: ours beside the paper (scipy DE and CMA-ES: outside anchors)", rows),
            Table("table1_timing", "Table 1 mean run time [s]", timing, timing=True),
        ],
        [],
        raw,
        data={"ranking_by_mean": data["ranking_by_mean"]},
    )
    for f, rank in data["ranking_by_mean"].items():
        res.notes.append(f"{f}: ranking by mean {' < '.join(rank)}.")
    sch = data["results"].get("schwefel12", {}).get("de-mmaco")
    if sch is not None:
        res.notes.append(
            f"Schwefel 1.2: DE-MMACO best {fmt(sch['best'])} vs the paper's 3.15e-54"
            + (" — not reproduced." if sch["best"] > 1e-40 else ".")
        )
    return res


def fig7(ctx: BenchContext) -> ExperimentResult:
    """Fig. 7: convergence on Bent Cigar and Discus."""
    from dmeda_ctrl.bench.continuous import plot_convergence

    runs = None if ctx.runs is None else min(int(ctx.runs), 5)
    data = _call(
        ctx,
        "dmeda_ctrl.bench.continuous:fig7_convergence",
        "fig7",
        seed=ctx.seed,
        workers=_workers(ctx),
        **_opt_protocol(ctx, runs),
    )
    plot_convergence(data, ctx.out / "fig7_convergence.png")
    rows = []
    for f, per in data["curves"].items():
        claims = pv.FIG7.get(f, {})
        for a, c in per.items():
            at50 = claims.get("at_iteration_50", {}).get(a)
            rows.append(
                {
                    "function": f,
                    "algorithm": a,
                    "median_at_iteration_50": c["at_iteration_50"],
                    "paper_at_iteration_50": at50,
                    "final_median": c["final_median"],
                }
            )
    raw = [
        {"function": f, "algorithm": a, "iteration": it, "median": m}
        for f, per in data["curves"].items()
        for a, c in per.items()
        for it, m in zip(data["iterations"], c["median"])
    ]
    res = ExperimentResult(
        "fig7",
        "Fig. 7 — convergence (Bent Cigar, Discus)",
        [Table("fig7", "Median best-so-far over runs", rows)],
        ["fig7_convergence.png"],
        raw,
    )
    res.notes.append(
        "Paper: at iteration 50 PSO-RRT 0.04 and IACO 0.12 on Bent Cigar (we map PSO-RRT -> pso, "
        "IACO -> acor for the continuous problems, as planners.continuous.paper_values does)."
    )
    bc = data["curves"].get("bent_cigar", {})
    for a, paper in pv.FIG7["bent_cigar"]["at_iteration_50"].items():
        if a in bc:
            ours = bc[a]["at_iteration_50"]
            verdict = "reproduced" if ours <= 10 * paper else "NOT reproduced"
            res.notes.append(
                f"Bent Cigar, {a} at iteration 50: ours {fmt(ours)} vs paper {paper:g} — {verdict}."
            )
    de = bc.get("de-mmaco")
    if de is not None:
        res.notes.append(
            f"Bent Cigar, DE-MMACO final median {fmt(de['final_median'])} (paper: 'stabilised at 0')."
        )
    return res


# --------------------------------------------------------------------------- Fig. 8
def fig8(ctx: BenchContext) -> ExperimentResult:
    """Fig. 8: DE-MMACO, IACO, PSO-RRT (+ MMAS, A*) on one random 30×30 map, *runs* planner seeds."""
    from .figures import fig8_figure

    n = ctx.repeats(full=20, quick=2)
    map_seed = task_seeds(ctx.seed, "fig8/map", 1)[0]
    seeds = task_seeds(ctx.seed, "fig8", n)
    size = 20 if ctx.quick else 30
    out = map_tasks(
        ctx.executor,
        [Task(f"{_P}:fig8_run", dict(map_seed=map_seed, seed=s, size=size)) for s in seeds],
        "fig8",
    )
    fig8_figure(out[0], ctx.out / "fig8_paths.png")
    rows, raw, timing = [], [], []
    de = [o["results"]["de-mmaco"]["length"] for o in out]
    for name in PLANNERS:
        ratios = [o["results"][name]["ratio_to_astar"] for o in out]
        vs_de = [
            100.0 * (o["results"][name]["length"] / d - 1.0) if o["results"][name]["length"] and d else None
            for o, d in zip(out, de)
        ]
        m, s, _ = mean_std(ratios)
        mv, sv, _ = mean_std(vs_de)
        paper = {
            "iaco": pv.FIG8["iaco_vs_demmaco_percent"],
            "pso-rrt": pv.FIG8["psorrt_vs_demmaco_percent"],
            "de-mmaco": 0.0,
        }.get(name)
        rows.append(
            {
                "planner": name,
                "found": sum(o["results"][name]["found"] for o in out),
                "runs": n,
                "length_ratio_to_astar": fmt_pm(m, s, 4),
                "ratio_mean": m,
                "length_vs_demmaco_percent": fmt_pm(mv, sv),
                "paper_vs_demmaco_percent": paper,
                "_mean_vs_de": mv if math.isfinite(mv) else None,
                "heuristic": out[0]["results"][name]["heuristic"],
            }
        )
        timing.append(
            {"planner": name, "time_ms_mean": mean_std([o["results"][name]["time_ms"] for o in out])[0]}
        )
        for i, o in enumerate(out):
            r = o["results"][name]
            raw.append(
                {
                    "planner": name,
                    "run": i,
                    "seed": o["seed"],
                    "found": r["found"],
                    "length": r["length"],
                    "smoothed_length": r["smoothed_length"],
                    "ratio_to_astar": r["ratio_to_astar"],
                }
            )
    res = ExperimentResult(
        "fig8",
        f"Fig. 8 — paths on one {size}×{size} map (25 % obstacles), {n} seeds",
        [
            Table("fig8", "Path length ratios to A* (the optimum) and to DE-MMACO", rows),
            Table("fig8_timing", "Mean planning time [ms]", timing, timing=True),
        ],
        ["fig8_paths.png"],
        raw,
    )
    iaco = next(r for r in rows if r["planner"] == "iaco")
    prr = next(r for r in rows if r["planner"] == "pso-rrt")
    res.notes.append(
        f"Paper: IACO +15 %, PSO-RRT +13 % longer than DE-MMACO; ours IACO {iaco['length_vs_demmaco_percent']} %, "
        f"PSO-RRT {prr['length_vs_demmaco_percent']} %. DE-MMACO's ratio to A* is "
        f"{next(r for r in rows if r['planner'] == 'de-mmaco')['length_ratio_to_astar']} (paper: "
        "'global shortest')."
    )
    for r, paper in ((iaco, 15.0), (prr, 13.0)):
        m = r.get("_mean_vs_de")
        if m is not None:
            verdict = "reproduced" if abs(m - paper) <= 0.5 * paper else "NOT reproduced"
            res.notes.append(
                f"{r['planner']}: {fmt(m)} % longer than DE-MMACO vs the paper's {paper:g} % — {verdict}."
            )
    for r in rows:
        r.pop("_mean_vs_de", None)
    return res


# --------------------------------------------------------------------------- Table 2 planning rows
_PLAN_ROWS = {
    "replanning_success": ("replan", "success_rate", 100.0, "%"),
    "grid20_success": ("grid20", "success_rate", 100.0, "%"),
    "grid50_success": ("grid50", "success_rate", 100.0, "%"),
    "path_growth": ("grid50", "growth_rate_percent", 1.0, "%"),
    "planning_time": ("grid50", "median_time_ms", 1.0, "ms"),
    "planning_memory": ("grid50", "peak_memory_mb", 1.0, "MB"),
}


def table2_planning(ctx: BenchContext) -> tuple[list[dict], list[dict], list[dict], list[str]]:
    """Table 2 planning rows: (rows, timing rows, raw rows, notes)."""
    n = ctx.repeats()
    maps = 2 if ctx.quick else 10
    seeds = {k: task_seeds(ctx.seed, f"table2/{k}", n) for k in ("replan", "grid20", "grid50")}
    tasks = (
        [Task(f"{_P}:replanning_repeat", dict(runs=maps, seed=s)) for s in seeds["replan"]]
        + [Task(f"{_P}:grid_repeat", dict(size=20, maps=maps, seed=s)) for s in seeds["grid20"]]
        + [
            Task(f"{_P}:grid_repeat", dict(size=50 if not ctx.quick else 30, maps=maps, seed=s))
            for s in seeds["grid50"]
        ]
    )
    out = map_tasks(ctx.executor, tasks, "table2 planning")
    groups = {"replan": out[:n], "grid20": out[n : 2 * n], "grid50": out[2 * n :]}
    rows, timing, raw = [], [], []
    for g, lst in groups.items():
        for r, o in enumerate(lst):
            for name, v in o["results"].items():
                raw.append(
                    {
                        "group": g,
                        "repeat": r,
                        "seed": o["seed"],
                        "planner": name,
                        **{
                            k: v.get(k)
                            for k in (
                                "success_rate",
                                "growth_rate_percent",
                                "mean_length_ratio",
                                "mean_travel_ratio",
                                "mean_replans",
                            )
                        },
                    }
                )
    for key, (g, metric, scale, unit) in _PLAN_ROWS.items():
        vals = {
            p: [
                None if o["results"][p].get(metric) is None else scale * o["results"][p][metric]
                for o in groups[g]
            ]
            for p in PLANNERS
        }
        paper = pv.TABLE2[key]["values"]
        paper_txt = " / ".join(
            f"{pv.TABLE2_COLUMNS[c]} {v[0]:g} ± {v[1]:g}{'*' if v[2] else ''}" for c, v in paper.items()
        )
        for p in PLANNERS:
            m, s, cnt = mean_std(vals[p])
            # 100·(L/L_A* − 1) of an optimal path is a rounding residue (~1e-14): show it as 0
            shown = (
                fmt_pm(round(m, 9), round(s, 9))
                if key == "path_growth" and math.isfinite(m)
                else fmt_pm(m, s)
            )
            row = {
                "row": key,
                "metric": pv.TABLE2[key]["label"],
                "unit": unit,
                "column": p,
                "ours": shown,
                "mean": m,
                "std": s,
                "n": cnt,
                "p_vs_dmeda": None if p == "de-mmaco" else wilcoxon_p(vals[p], vals["de-mmaco"]),
                "paper": paper_txt if p == "de-mmaco" else "",
            }
            (timing if key in ("planning_time", "planning_memory") else rows).append(row)
    size50 = 30 if ctx.quick else 50
    notes = [
        f"Planning rows: {n} repeats × {maps} random maps each (20×20 and {size50}×{size50} at 25 % density; "
        "replanning: 20×20 at 20 % density with 5 wandering obstacles). Columns are planners, not controllers: "
        "DME-DA's planner is DE-MMACO; MMAS, IACO, PSO-RRT and A* (optimum) are reported explicitly, p-values "
        "against DE-MMACO. The paper's four values are shown on the DE-MMACO row.",
        "Time and memory rows are measurements of this machine (2 shared cores, other jobs running): they go "
        "to the *_timing.csv files and differ between runs.",
    ]
    return rows, timing, raw, notes


# --------------------------------------------------------------------------- performance suites
def _speed_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The side-by-side table of ``dmeda bench speed``."""
    T = data["duration_s"]

    def row(label: str, seconds: Any, simulated: float | None, note: str = "") -> dict[str, Any]:
        rate = simulated / seconds if seconds and simulated else None
        return {"quantity": label, "seconds": seconds, "realtime_factor": rate, "note": note}

    integ = data["integration_s"]
    rows = [
        row(f"integration alone ({T:g} s, bare RK4 states)", integ, T, "reference of the ratios"),
        row(
            "recording chunk (states + outputs in the compiled graph)",
            data["recording_chunk_s"],
            T,
            f"outputs {100 * data['outputs_share']:.0f} % of the integration (CPU)",
        ),
        row(
            "repeated simulate, monitor off",
            data["simulate_no_monitor_s"],
            T,
            f"metrics {100 * data['metrics_share']:.0f} % (CPU)",
        ),
        row(
            "repeated simulate (cached simulator, monitor on)",
            data["simulate_s"],
            T,
            f"{data['simulate_over_integration']:.2f}x the integration (CPU); monitor {100 * data['monitor_share']:.1f} % (CPU), "
            f"{100 * data['monitor_share_measured_inside']:.1f} % timed inside",
        ),
    ]
    if "track_wall_s" in data:
        rows.append(
            row(
                f"dmeda track {data['track_duration_s']:g} s end to end (fresh process)",
                data["track_wall_s"],
                data["track_duration_s"],
                f"{data['track_inside_s']:.3g} s inside run()",
            )
        )
    if "track_startup_wall_s" in data:
        rows.append(row("dmeda track start-up (0.1 s run)", data["track_startup_wall_s"], None))
    for threads in (1, 2):
        key = f"batch_{threads}_thread_runs_per_s"
        if key in data:
            rows.append(
                {
                    "quantity": f"batch throughput, {threads} thread(s)",
                    "seconds": None,
                    "realtime_factor": data[key] * T,
                    "note": f"{data[key + '_per_core']:.3g} runs/s per core",
                }
            )
    if "batch_2_threads_over_single" in data:
        rows.append(
            {
                "quantity": "batch (2 threads) / single-run throughput",
                "seconds": None,
                "realtime_factor": None,
                "note": f"{data['batch_2_threads_over_single']:.2f}x (goal 1.6x)",
            }
        )
    if "sweep_runs_per_s" in data:
        rows.append(
            {
                "quantity": f"sweep ({data['sweep_runs']} runs x {data['sweep_duration_s']:g} s)",
                "seconds": data["sweep_wall_s"],
                "realtime_factor": data["sweep_runs_per_s"] * data["sweep_duration_s"],
                "note": f"{data['sweep_runs_per_s']:.3g} runs/s",
            }
        )
    return rows


def speed(ctx: BenchContext) -> ExperimentResult:
    """Simulation speed, side by side: integration alone, repeated simulate, ``dmeda track`` end to
    end, batch throughput per core, the sweep's runs per second (models.benchmark.speed_benchmark
    and analysis.robustness.sweep_benchmark).

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (``quick`` shortens the reference runs).

    Returns
    -------
    ExperimentResult
    """
    data = _call(ctx, "dmeda_ctrl.models.benchmark:speed_benchmark", "speed", quick=ctx.quick)
    sweep = _call(
        ctx, "dmeda_ctrl.analysis.robustness:sweep_benchmark", "sweep speed", runs=8 if ctx.quick else 32,
        duration=10.0 if ctx.quick else 60.0,
    )  # fmt: skip
    data.update(sweep)
    rows = [{"quantity": k, "value": v} for k, v in _flat(data).items()]
    res = ExperimentResult(
        "speed",
        "Simulation speed: integration, simulate, dmeda track, batch, sweep",
        [
            Table(
                "speed_summary_timing", "Side by side (one run, one machine)", _speed_rows(data), timing=True
            ),
            Table("speed_timing", "speed_benchmark (every number)", rows, timing=True),
        ],
        data=data,
    )
    res.notes.append(
        "Shares are CPU-time ratios to the bare RK4 integration measured in the same process; wall times on a "
        "shared machine vary with its load."
    )
    return res


def planning(ctx: BenchContext) -> ExperimentResult:
    """Planner performance: random 20×20/50×50, Moving AI arena/den009d/lak105d, 3D 40×40×10."""
    maps = 2 if ctx.quick else 20
    limit = 5 if ctx.quick else 50
    seed = task_seeds(ctx.seed, "planning", 1)[0]
    tasks = (
        [Task(f"{_P}:random_grid_run", dict(size=s, maps=maps, seed=seed)) for s in (20, 50)]
        + [Task(f"{_P}:movingai_run", dict(name=m, limit=limit, seed=seed)) for m in MOVINGAI_MAPS]
        + [Task(f"{_P}:grid3d_run", dict(maps=1 if ctx.quick else 5, seed=seed))]
    )
    out = map_tasks(ctx.executor, tasks, "planning")
    det, tim = [], []
    for o in out[:2] + out[-1:]:
        label = "x".join(map(str, o["size"])) if isinstance(o["size"], list) else f"{o['size']}x{o['size']}"
        for name, v in o["results"].items():
            det.append(
                {
                    "suite": f"random {label}",
                    "planner": name,
                    "success_rate": v["success_rate"],
                    "mean_length_ratio": v["mean_length_ratio"],
                    "max_length_ratio": v["max_length_ratio"],
                }
            )
            tim.append(
                {
                    "suite": f"random {label}",
                    "planner": name,
                    "median_time_ms": v["median_time_ms"],
                    "peak_memory_mb": v.get("peak_memory_mb"),
                }
            )
    for o in out[2:5]:
        if "skipped" in o:
            det.append(
                {
                    "suite": f"movingai {o['map']}",
                    "planner": "-",
                    "success_rate": None,
                    "mean_length_ratio": None,
                    "max_length_ratio": None,
                    "note": o["skipped"],
                }
            )
            continue
        for name, v in o["results"].items():
            det.append(
                {
                    "suite": f"movingai {o['map']} (first {limit})",
                    "planner": name,
                    "success_rate": v["success_rate"],
                    "mean_length_ratio": v["mean_length_ratio"],
                    "max_length_ratio": v["max_length_ratio"],
                }
            )
            tim.append(
                {
                    "suite": f"movingai {o['map']}",
                    "planner": name,
                    "median_time_ms": v["median_time_ms"],
                    "peak_memory_mb": None,
                }
            )
    return ExperimentResult(
        "planning",
        "Planner performance suite",
        [
            Table("planning", "Success and length ratio to the optimum (A* / stored optimum)", det),
            Table("planning_timing", "Planning time and memory", tim, timing=True),
        ],
    )


def fmu(ctx: BenchContext) -> ExperimentResult:
    """FMU co-simulation speed (dmeda_ctrl.fmu.benchmark.cosim_benchmark), when available."""
    try:
        importlib.import_module("dmeda_ctrl.fmu.benchmark")
    except ImportError as exc:
        res = ExperimentResult("fmu", "FMU co-simulation benchmark")
        res.notes.append(f"not run: dmeda_ctrl.fmu.benchmark is not available ({exc})")
        return res
    data = _call(ctx, "dmeda_ctrl.fmu.benchmark:cosim_benchmark", "fmu", duration=1.0 if ctx.quick else 5.0)
    rows = [{"quantity": k, "value": v} for k, v in _flat(data).items()]
    return ExperimentResult(
        "fmu",
        "FMU co-simulation speed",
        [Table("fmu_timing", "cosim_benchmark", rows, timing=True)],
        data=data,
    )


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
    elif isinstance(d, (list, tuple)) and len(d) <= 10 and all(not isinstance(x, (dict, list)) for x in d):
        out[prefix.rstrip(".")] = ", ".join(fmt(x) if isinstance(x, float) else str(x) for x in d)
    elif isinstance(d, (int, float, str, bool)) or d is None:
        out[prefix.rstrip(".")] = d if not (isinstance(d, float) and math.isnan(d)) else None
    return out
