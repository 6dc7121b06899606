"""Optimisation and planning experiments of ``dmeda bench``: Table 1, Fig. 7, Fig. 8, Table 2
planning rows and the performance suites (speed, planning, fmu)."""

from __future__ import annotations

import importlib
import math
from typing import Any

from . import paper_values as pv
from .exp_paths import fig8, planning, table2_planning
from .results import BenchContext, ExperimentResult, Table, fmt
from .runner import call_task

__all__ = ["table1", "fig7", "fig8", "table2_planning", "speed", "planning", "fmu"]

_P = "dmeda_ctrl.bench.planning"


def _workers(ctx: BenchContext) -> int:
    ex = ctx.executor
    return ex.workers if ex is not None and ex.kind == "process" else 1


def _call(ctx: BenchContext, function: str, description: str, **kwargs: Any) -> Any:
    """One task through the executor (dask runs it remotely; process pools pass workers on)."""
    return call_task(ctx.executor, function, description, **kwargs)


# --------------------------------------------------------------------------- Table 1 / Fig. 7
def _opt_protocol(ctx: BenchContext, runs: int | None) -> dict[str, Any]:
    """Full: the paper's protocol (None = the benchmark's defaults); quick: a 2-run D = 5 toy."""
    if ctx.quick:
        return {"runs": runs or 2, "dim": 5, "iterations": 20, "ants": 10, "quick": True}
    return {"runs": runs, "quick": False}


def table1(ctx: BenchContext) -> ExperimentResult:
    """Table 1 via :func:`dmeda_ctrl.bench.continuous.table1` (+ scipy DE, CMA-ES).

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (seed, runs, ``quick``).

    Returns
    -------
    ExperimentResult
        Its tables, raw runs and verdicts (``table1``).
    """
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
        verdict = _verdict(ctx, sch["best"] <= 1e-40, "", " — not reproduced")
        res.notes.append(f"Schwefel 1.2: DE-MMACO best {fmt(sch['best'])} vs the paper's 3.15e-54{verdict}.")
    return res


def _verdict(ctx: BenchContext, reproduced: bool, yes: str, no: str) -> str:
    """*yes* or *no* for a claim of the paper; under ``--quick`` neither: the budget is a toy."""
    if ctx.quick:
        return " — quick budget, not comparable"
    return yes if reproduced else no


def fig7(ctx: BenchContext) -> ExperimentResult:
    """Fig. 7: convergence on Bent Cigar and Discus.

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (seed, runs — at most 5 here —, ``quick``).

    Returns
    -------
    ExperimentResult
        Its tables, figures, raw runs and verdicts (``fig7``).
    """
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
        "IACO -> acor for the continuous problems, as bench.paper_values.TABLE1_ALGORITHM_MAP does)."
    )
    bc = data["curves"].get("bent_cigar", {})
    for a, paper in pv.FIG7["bent_cigar"]["at_iteration_50"].items():
        if a in bc:
            ours = bc[a]["at_iteration_50"]
            verdict = _verdict(ctx, ours <= 10 * paper, " — reproduced", " — NOT reproduced")
            res.notes.append(
                f"Bent Cigar, {a} at iteration 50: ours {fmt(ours)} vs paper {paper:g}{verdict}."
            )
    de = bc.get("de-mmaco")
    if de is not None:
        res.notes.append(
            f"Bent Cigar, DE-MMACO final median {fmt(de['final_median'])} (paper: 'stabilised at 0')."
        )
    return res


# --------------------------------------------------------------------------- Fig. 8, Table 2 planning
# Fig. 8, Table 2's planning rows and the planning suite live in :mod:`.exp_paths`
# (equal-information, equal-walk comparisons); re-exported here for the registry.
# --------------------------------------------------------------------------- performance suites
def _speed_row(
    label: str, seconds: Any, simulated: float | None, note: str = "", rate: float | None = None
) -> dict[str, Any]:
    """One row of the speed table; the real-time factor is *simulated* / *seconds* unless given."""
    if rate is None and seconds and simulated:
        rate = simulated / seconds
    return {"quantity": label, "seconds": seconds, "realtime_factor": rate, "note": note}


def _integration_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Integration alone (native loop, mapaccum), the recording chunk and repeated simulate."""
    T = data["duration_s"]
    loop = "native loop" if data.get("integration_native") else "mapaccum: no native loop"
    return [
        _speed_row(
            f"integration alone ({T:g} s, bare RK4 states, {loop})",
            data["integration_s"],
            T,
            "reference of the ratios",
        ),
        _speed_row(
            "integration alone as a compiled CasADi mapaccum chunk",
            data["integration_mapaccum_s"],
            T,
            f"{data['integration_mapaccum_over_native']:.2f}x the native loop (CPU)",
        ),
        _speed_row(
            "recording chunk (states + every output per step, as simulate runs it)",
            data["recording_chunk_s"],
            T,
            f"outputs {100 * data['outputs_share']:.0f} % of the integration (CPU)",
        ),
        _speed_row(
            "repeated simulate, monitor off",
            data["simulate_no_monitor_s"],
            T,
            f"metrics {100 * data['metrics_share']:.0f} % (CPU)",
        ),
        _speed_row(
            "repeated simulate (cached simulator, monitor on)",
            data["simulate_s"],
            T,
            f"{data['simulate_over_integration']:.2f}x the integration (CPU); monitor {100 * data['monitor_share']:.1f} % (CPU), "
            f"{100 * data['monitor_share_measured_inside']:.1f} % timed inside (set-up and checks)",
        ),
    ]


def _track_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """``dmeda track`` end to end, its start-up and the bound they allow (those measured)."""
    rows = []
    if "track_wall_s" in data:
        rows.append(
            _speed_row(
                f"dmeda track {data['track_duration_s']:g} s end to end (fresh process, bytecode cached as installed)",
                data["track_wall_s"],
                data["track_duration_s"],
                f"{data['track_inside_s']:.3g} s inside run()",
            )
        )
    if "track_startup_wall_s" in data:
        rows.append(_speed_row("dmeda track start-up (0.1 s run)", data["track_startup_wall_s"], None))
    if "track_bound_realtime_factor" in data:
        attainable = "attainable)" if data["track_goal_attainable"] else "not attainable here)"
        rows.append(
            _speed_row(
                "dmeda track bound: start-up + integration alone",
                None,
                None,
                "the fastest end-to-end run this machine allows (goal 2000x " + attainable,
                rate=data["track_bound_realtime_factor"],
            )
        )
    return rows


def _throughput_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """Batch throughput per thread count, the batch's gain and the sweep (those measured)."""
    T = data["duration_s"]
    rows = []
    for threads in (1, 2):
        key = f"batch_{threads}_thread_runs_per_s"
        if key in data:
            rows.append(
                _speed_row(
                    f"batch throughput, {threads} thread(s)",
                    None,
                    None,
                    f"{data[key + '_per_core']:.3g} runs/s per core",
                    rate=data[key] * T,
                )
            )
    if "batch_2_threads_over_single" in data:
        rows.append(
            _speed_row(
                "batch (2 threads) / single-run throughput",
                None,
                None,
                f"{data['batch_2_threads_over_single']:.2f}x (goal 1.6x)",
            )
        )
    if "sweep_runs_per_s" in data:
        rows.append(
            _speed_row(
                f"sweep ({data['sweep_runs']} runs x {data['sweep_duration_s']:g} s)",
                data["sweep_wall_s"],
                None,
                f"{data['sweep_runs_per_s']:.3g} runs/s",
                rate=data["sweep_runs_per_s"] * data["sweep_duration_s"],
            )
        )
    return rows


def _speed_rows(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The side-by-side table of ``dmeda bench speed``: integration and simulate, then the
    end-to-end, batch and sweep measurements the record holds."""
    return _integration_rows(data) + _track_rows(data) + _throughput_rows(data)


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
        Its tables and raw timings (``speed``).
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
        "Shares and ratios are CPU-time ratios to the bare RK4 integration measured in the same process: the "
        "median over the interleaved rounds of each round's ratio (the batch's gain: of wall times). Times are "
        "minima; wall times on a shared machine vary with its load."
    )
    return res


def fmu(ctx: BenchContext) -> ExperimentResult:
    """FMU co-simulation speed: steps/s of the master beside the hand loop and native.

    Runs :func:`dmeda_ctrl.fmu.benchmark.cosim_benchmark` (one CS FMU, one ME FMU, the
    plant+controller systems, a hand loop over FMPy's low-level calls, the native compiled
    loop) and tabulates steps/s, µs per step and the master's overhead ratio to the hand loop.

    Parameters
    ----------
    ctx : BenchContext
        Bench context (``quick`` shortens the runs).

    Returns
    -------
    ExperimentResult
        Its tables and raw timings (``fmu``); only a note if the FMU benchmark cannot be
        imported.
    """
    try:
        importlib.import_module("dmeda_ctrl.fmu.benchmark")
    except ImportError as exc:
        res = ExperimentResult("fmu", "FMU co-simulation benchmark")
        res.notes.append(f"not run: dmeda_ctrl.fmu.benchmark is not available ({exc})")
        return res
    data = _call(
        ctx,
        "dmeda_ctrl.fmu.benchmark:cosim_benchmark",
        "fmu",
        duration=1.0 if ctx.quick else 5.0,
        repeats=1 if ctx.quick else 5,
        # the CSV written while stepping: over 10 s runs (a file's opening and closing cost a
        # fixed 0.3-0.5 ms, which 5 s runs' 2 ms of stepping would mostly measure)
        stream_duration=1.0 if ctx.quick else 10.0,
    )
    rows = [
        {
            "case": name,
            "steps_per_second": case["steps_per_second"],
            "us_per_step": case["us_per_step"],
            "steps": case["steps"],
        }
        for name, case in data["cases"].items()
    ]
    summary = [
        {"quantity": "overhead_ratio (system_cs / hand_loop per step)", "value": data["overhead_ratio"]},
        {"quantity": "overhead_target", "value": data["overhead_target"]},
        {
            "quantity": "hand_vs_master_max_position_difference_m",
            "value": data["hand_vs_master_max_position_difference_m"],
        },
        {
            "quantity": "master_vs_native_max_position_difference_m",
            "value": data["master_vs_native_max_position_difference_m"],
        },
    ]
    tables = [
        Table("fmu_timing", "Co-simulation master: steps per second", rows, timing=True),
        Table("fmu_overhead", "Master overhead against the hand loop", summary, timing=True),
    ]
    peers = data.get("peers") or {}
    if peers.get("systems"):
        tables.append(
            Table("fmu_peers", "µs per step beside FMPy and libcosim", _peer_rows(peers), timing=True)
        )
    tables += _thread_tables(data)
    res = ExperimentResult("fmu", "FMU co-simulation speed", tables, data=data)
    for what, why in (peers.get("skipped") or {}).items():
        res.notes.append(f"{what} left out: {why}")
    return res


def _thread_tables(data: dict[str, Any]) -> list[Table]:
    """The parallel-stepping tables of the heavy and the light FMUs, Jacobi, and of the light
    ones under Gauss–Seidel (those measured)."""
    tables = []
    names = (
        ("threads", "fmu_threads"),
        ("threads_light", "fmu_threads_light"),
        ("threads_gauss_seidel", "fmu_threads_gauss_seidel"),
    )
    for key, name in names:
        par = data.get(key)
        if par:
            order = par.get("order", "jacobi")
            waves = (
                ""
                if order == "jacobi"
                else ", Gauss-Seidel waves " + " ".join("{" + ", ".join(w) + "}" for w in par["waves"])
            )
            title = (
                f"Parallel stepping: {par['fmus']} CS FMUs x {par['substeps']} internal steps{waves}, "
                f"wall-time medians of {par['rounds']} interleaved rounds ({par['cpu_count']} CPUs)"
            )
            tables.append(Table(name, title, _thread_rows(par), timing=True))
    return tables


def _thread_rows(par: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per thread count: wall µs per step and the speed-up over one thread."""
    one = par["us_per_step"]["1"]
    return [
        {
            "threads": int(n),
            "threads_used": 1 if n == "1" else par["threads_used"],
            "us_per_step": us,
            "speedup": one / us,
            "speedup_median_of_rounds": 1.0 if n == "1" else par["speedup_rounds"],
            "control_two_threads_hashing": None if n == "1" else par.get("control_speedup"),
        }
        for n, us in par["us_per_step"].items()
    ]


def _peer_rows(peers: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per FMU-only system: µs/step of dmeda, the FMPy hand loop and libcosim."""
    rows = []
    for name, row in peers["systems"].items():
        rows.append(
            {
                "system": name,
                "dmeda_us_per_step": row["dmeda"]["us_per_step"],
                "fmpy_loop_us_per_step": row["fmpy_loop"]["us_per_step"],
                "libcosim_us_per_step": row.get("libcosim", {}).get("us_per_step"),
                "dmeda_to_libcosim": row.get("ratio_to_libcosim"),
                "csv_fraction_of_stepping": row.get("csv_fraction_of_stepping"),
                "csv_values_per_second": row.get("csv_values_per_second"),
                "csv_stream_added_wall_fraction": row.get("csv_stream_added_wall_fraction"),
                "csv_stream_added_wall_fraction_free_core": row.get(
                    "csv_stream_added_wall_fraction_free_core"
                ),
                "csv_stream_fixed_fraction": row.get("csv_stream_fixed_fraction"),
                "csv_stream_open_close_ms": _sum_or_none(
                    row.get("csv_stream_open_ms"), row.get("csv_stream_close_ms")
                ),
                "csv_stream_loop_slowdown_fraction": row.get("csv_stream_loop_slowdown_fraction"),
                "sibling_thread_slowdown_fraction": row.get("csv_stream_sibling_slowdown_fraction"),
                "csv_stream_added_cpu_fraction": row.get("csv_stream_added_cpu_fraction"),
                "fmpy_vs_dmeda_max_difference": row["fmpy_vs_dmeda_max_difference"],
            }
        )
    return rows


def _sum_or_none(*values: float | None) -> float | None:
    return None if any(v is None for v in values) else float(sum(v for v in values if v is not None))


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
