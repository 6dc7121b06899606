"""Path-planning experiments of ``dmeda bench``: Fig. 8, Table 2's planning rows, the planning suite.

Every comparison is at equal information and equal budget (:mod:`dmeda_ctrl.bench.planning`):
configurations of one heuristic family and one local search, each spending exactly the
same number of ant walks (PSO-RRT: path constructions).  Verdicts against the paper come
from paired two-sided Wilcoxon signed-rank tests on the per-run lengths (same map, same
seed); "reproduced" needs the paper's direction at p < 0.05 and a mean difference within
±50 % of the paper's value.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import paper_values as pv
from .planning import MOVINGAI_MAPS, ORACLE_LABEL, QUICK_WALKS, WALKS, configurations
from .results import BenchContext, ExperimentResult, Table, fmt, fmt_pm, mean_std, wilcoxon_p
from .runner import Task, map_tasks, task_seeds

__all__ = ["fig8", "table2_planning", "planning", "paired_verdict", "de_vs_mmas"]

_P = "dmeda_ctrl.bench.planning"
#: Significance level of the paired tests.
ALPHA = 0.05


def _walks(ctx: BenchContext) -> int:
    return QUICK_WALKS if ctx.quick else WALKS


def _de_label(label: str, labels: list[str]) -> str | None:
    """The DE-MMACO label of the same family as *label* (same bracket text)."""
    bracket = label[label.index("[") :] if "[" in label else None
    if bracket is None:
        return None
    cand = f"de-mmaco {bracket}"
    if cand in labels:
        return cand
    own = next((x for x in labels if x.startswith("de-mmaco [detour")), None)
    return own if label.startswith("pso-rrt") else None


def _rounded(values: list) -> list:
    """Lengths rounded to 1e-9 so that equal paths computed in another order tie exactly."""
    return [None if v is None else round(float(v), 9) for v in values]


def paired_verdict(ours: list, base: list, paper_percent: float, what: str) -> str:
    """Verdict on the paper's "*what* is ``paper_percent`` % longer than DE-MMACO".

    Parameters
    ----------
    ours, base : list of float or None
        Paired lengths of the other planner and of DE-MMACO.
    paper_percent : float
        The paper's claim.
    what : str
        Planner name for the sentence.

    Returns
    -------
    str
        One sentence with the mean paired difference, the p-value and the verdict.
    """
    diffs = [
        round(100.0 * (a / b - 1.0), 9)
        for a, b in zip(ours, base)
        if a is not None and b is not None and b > 0
    ]
    m, s, n = mean_std(diffs)
    p = wilcoxon_p(_rounded(ours), _rounded(base))
    if n == 0 or p is None:
        return f"{what}: not enough paired runs for a verdict."
    same_direction = (m > 0) == (paper_percent > 0)
    if p < ALPHA and same_direction and abs(m - paper_percent) <= 0.5 * abs(paper_percent):
        verdict = "reproduced"
    elif p < ALPHA and same_direction:
        verdict = "direction reproduced, size NOT"
    else:
        verdict = "NOT reproduced"
    return (
        f"{what}: {fmt(m)} ± {fmt(s, 2)} % longer than DE-MMACO over {n} paired runs "
        f"(Wilcoxon p = {fmt(p)}) vs the paper's {paper_percent:g} % — {verdict}."
    )


def de_vs_mmas(de: list, mmas: list, family: str) -> str:
    """The answer to "does the DE layer beat plain MMAS at equal walks?" for one family.

    Parameters
    ----------
    de, mmas : list of float or None
        Paired lengths of DE-MMACO and MMAS.
    family : str
        Label of the information family.

    Returns
    -------
    str
        "YES" / "NO" with the paired mean difference and the Wilcoxon p-value.
    """
    diffs = [
        round(100.0 * (a / b - 1.0), 9) for a, b in zip(de, mmas) if a is not None and b is not None and b > 0
    ]
    m, s, n = mean_std(diffs)
    p = wilcoxon_p(_rounded(de), _rounded(mmas))
    if n == 0 or p is None:
        return f"DE vs MMAS ({family}): not enough paired runs."
    if p < ALPHA and m < 0:
        answer = "YES: DE-MMACO is significantly shorter"
    elif p < ALPHA and m > 0:
        answer = "NO: plain MMAS is significantly shorter"
    else:
        answer = "NO: no significant difference"
    return (
        f"Does the DE layer beat plain MMAS at equal walks ({family})? {answer} "
        f"(DE-MMACO − MMAS = {fmt(m)} ± {fmt(s, 2)} % of MMAS's length, {n} paired runs, p = {fmt(p)})."
    )


def _curve_stats(out: list[dict], label: str) -> dict[str, list]:
    """Median and IQR over runs of the ratio at every checkpoint (inf before the first path)."""
    curves = np.array(
        [[math.inf if v is None else v for v in o["results"][label]["curve"]] for o in out], dtype=float
    )
    q = np.percentile(curves, [25, 50, 75], axis=0, method="nearest")
    clean = [[None if not math.isfinite(v) else float(v) for v in row] for row in q]
    return {"q25": clean[0], "median": clean[1], "q75": clean[2]}


# --------------------------------------------------------------------------- Fig. 8
def fig8(ctx: BenchContext) -> ExperimentResult:
    """Fig. 8: every configuration at equal walks on random 50×50 maps, paths and convergence curves.

    Parameters
    ----------
    ctx : BenchContext
        Bench settings.

    Returns
    -------
    ExperimentResult
        Tables ``fig8`` (ratios, paired tests), ``fig8_curves``, ``fig8_timing``; figures.
    """
    from .figures import fig8_convergence, fig8_figure

    n = ctx.repeats(full=20, quick=2)
    walks = _walks(ctx)
    map_seeds = task_seeds(ctx.seed, "fig8/map", n)
    seeds = task_seeds(ctx.seed, "fig8", n)
    size = 20 if ctx.quick else 50
    out = map_tasks(
        ctx.executor,
        [
            Task(f"{_P}:fig8_run", dict(map_seed=m, seed=s, size=size, walks=walks))
            for m, s in zip(map_seeds, seeds)
        ],
        "fig8",
    )
    labels = list(out[0]["results"])
    curves = {lab: _curve_stats(out, lab) for lab in labels if out[0]["results"][lab]["curve"] is not None}
    fig8_figure(out[0], ctx.out / "fig8_paths.png")
    fig8_convergence(out[0]["checkpoints"], curves, ctx.out / "fig8_convergence.png")
    rows, timing, raw = _fig8_rows(out, labels)
    curve_rows = [
        {
            "configuration": lab,
            "walks": w,
            "ratio_q25": c["q25"][k],
            "ratio_median": c["median"][k],
            "ratio_q75": c["q75"][k],
        }
        for lab, c in curves.items()
        for k, w in enumerate(out[0]["checkpoints"])
    ]
    res = ExperimentResult(
        "fig8",
        f"Fig. 8 — {n} random {size}×{size} maps (25 % obstacles), {walks} walks for every planner",
        [
            Table(
                "fig8", "Length ratio to A* at equal walks; paired tests vs DE-MMACO of the same family", rows
            ),
            Table("fig8_curves", "Convergence: ratio to A* vs walks (median, IQR over runs)", curve_rows),
            Table("fig8_timing", "Mean planning time [ms] and walks per second", timing, timing=True),
        ],
        ["fig8_paths.png", "fig8_convergence.png"],
        raw,
    )
    res.notes.extend(_fig8_notes(out, labels, n, size, walks))
    return res


def _lengths(out: list[dict], label: str) -> list:
    return [o["results"][label]["length"] for o in out]


def _fig8_rows(out: list[dict], labels: list[str]) -> tuple[list[dict], list[dict], list[dict]]:
    rows, timing, raw = [], [], []
    for lab in labels:
        first = out[0]["results"][lab]
        de = _de_label(lab, labels)
        ratios = [o["results"][lab]["ratio_to_astar"] for o in out]
        m, s, _ = mean_std(ratios)
        vs = None
        if de is not None and de != lab:
            diffs = [
                round(100.0 * (a / b - 1.0), 9)
                for a, b in zip(_lengths(out, lab), _lengths(out, de))
                if a and b
            ]
            vs = fmt_pm(*mean_std(diffs)[:2])
        walks = [o["results"][lab]["walks"] for o in out]
        rows.append(
            {
                "configuration": lab,
                "family": first["family"],
                "found": sum(o["results"][lab]["found"] for o in out),
                "runs": len(out),
                "walks": f"{min(walks)}–{max(walks)}",
                "local_search_calls_mean": mean_std([o["results"][lab]["local_search_calls"] for o in out])[
                    0
                ],
                "ratio_to_astar": fmt_pm(m, s, 4),
                "ratio_mean": m,
                "ratio_max": max((r for r in ratios if r is not None), default=None),
                "vs_demmaco_percent": vs,
                "p_vs_demmaco": wilcoxon_p(_rounded(_lengths(out, lab)), _rounded(_lengths(out, de)))
                if de and de != lab
                else None,
                "paper_vs_demmaco_percent": {
                    "iaco": pv.FIG8["iaco_vs_demmaco_percent"],
                    "pso-rrt": pv.FIG8["psorrt_vs_demmaco_percent"],
                }.get(first["algorithm"]),
            }
        )
        times = [o["results"][lab]["time_ms"] for o in out]
        tm = mean_std(times)[0]
        timing.append(
            {
                "configuration": lab,
                "time_ms_mean": tm,
                "walks_per_s": 1000.0 * sum(walks) / sum(times) if sum(walks) else None,
            }
        )
        for i, o in enumerate(out):
            r = o["results"][lab]
            raw.append(
                {
                    "configuration": lab,
                    "algorithm": r["algorithm"],
                    "run": i,
                    "map_seed": o["map_seed"],
                    "seed": o["seed"],
                    "walks": r["walks"],
                    "found": r["found"],
                    "length": r["length"],
                    "ratio_to_astar": r["ratio_to_astar"],
                }
            )
    return rows, timing, raw


def _fig8_notes(out: list[dict], labels: list[str], n: int, size: int, walks: int) -> list[str]:
    own = {lab.split(" ")[0]: lab for lab in labels if "[detour" in lab or lab.startswith("pso-rrt")}
    paper = {lab.split(" ")[0]: lab for lab in labels if "paper" in lab}
    notes = [
        f"Protocol: {n} runs, each on its own random {size}×{size} map (the paper shows one map; the path "
        f"figure is run 0), every configuration with exactly {walks} walks (PSO-RRT: {walks} RRT path "
        "constructions) and no other stopping rule; lengths are raw grid lengths.",
        f"Rows marked '{ORACLE_LABEL}' are an oracle reference, not a competitor.",
    ]
    for fam, group in (
        ("same information: detour heuristic + window local search", own),
        ("paper's η = 1/d, no local search", paper),
    ):
        de = group.get("de-mmaco")
        if de is None:
            continue
        for algo, claim in (
            ("iaco", pv.FIG8["iaco_vs_demmaco_percent"]),
            ("pso-rrt", pv.FIG8["psorrt_vs_demmaco_percent"]),
        ):
            if algo in group:
                notes.append(
                    f"[{fam}] "
                    + paired_verdict(_lengths(out, group[algo]), _lengths(out, de), claim, algo.upper())
                )
        if "mmas" in group:
            notes.append(de_vs_mmas(_lengths(out, de), _lengths(out, group["mmas"]), fam))
            marks = out[0]["checkpoints"]
            k = next((i for i, c in enumerate(marks) if c >= walks // 8), 0)
            at = [[o["results"][lab]["curve"][k] for o in out] for lab in (de, group["mmas"])]
            notes.append(de_vs_mmas(at[0], at[1], f"{fam}; early, at {marks[k]} walks, on the ratio to A*"))
    return notes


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
    """Table 2 planning rows at equal walks: (rows, timing rows, raw rows, notes).

    Parameters
    ----------
    ctx : BenchContext
        Bench settings.

    Returns
    -------
    tuple
        Rows, timing rows, raw rows (with the walk counts per configuration), notes.
    """
    n = ctx.repeats()
    maps = 2 if ctx.quick else 10
    walks = _walks(ctx)
    size50 = 30 if ctx.quick else 50
    seeds = {k: task_seeds(ctx.seed, f"table2/{k}", n) for k in ("replan", "grid20", "grid50")}
    fams = ("own",) if ctx.quick else ("own", "paper")  # quick: a smoke test of the same code
    grid = [(20, s) for s in seeds["grid20"]] + [(size50, s) for s in seeds["grid50"]]
    tasks = [
        Task(f"{_P}:replanning_repeat", dict(runs=maps, seed=s, walks=walks)) for s in seeds["replan"]
    ] + [
        Task(f"{_P}:grid_repeat", dict(size=z, maps=maps, seed=s, walks=walks, families=fams))
        for z, s in grid
    ]
    out = map_tasks(ctx.executor, tasks, "table2 planning")
    groups = {"replan": out[:n], "grid20": out[n : 2 * n], "grid50": out[2 * n :]}
    raw = _table2_raw(groups)
    rows, timing = _table2_rows(groups)
    notes = [
        f"Planning rows: {n} repeats × {maps} random maps each (20×20 and {size50}×{size50} at 25 % density; "
        "replanning: 20×20 at 20 % density with 5 wandering obstacles, default options). Every ant planner "
        f"spends exactly {walks} walks per plan (PSO-RRT: {walks} path constructions); columns are "
        "configurations (planner + heuristic family + local search); p-values: paired Wilcoxon against "
        "DE-MMACO of the same family. DME-DA's planner is DE-MMACO; the paper's four values are shown on "
        "the DE-MMACO rows.",
        "Time and memory rows are measurements of this machine (2 shared cores, other jobs running): they go "
        "to the *_timing.csv files and differ between runs.",
    ]
    return rows, timing, raw, notes


def _table2_raw(groups: dict[str, list]) -> list[dict]:
    raw = []
    keys = (
        "walks_min",
        "walks_max",
        "success_rate",
        "growth_rate_percent",
        "mean_length_ratio",
        "mean_travel_ratio",
        "mean_replans",
    )
    for g, lst in groups.items():
        for r, o in enumerate(lst):
            for name, v in o["results"].items():
                raw.append(
                    {
                        "group": g,
                        "repeat": r,
                        "seed": o["seed"],
                        "walks_budget": o.get("walks"),
                        "planner": name,
                        **{k: v.get(k) for k in keys},
                    }
                )
    return raw


def _table2_rows(groups: dict[str, list]) -> tuple[list[dict], list[dict]]:
    rows: list[dict] = []
    timing: list[dict] = []
    for key, (g, metric, scale, unit) in _PLAN_ROWS.items():
        labels = list(groups[g][0]["results"])
        vals = {
            p: [
                None if o["results"][p].get(metric) is None else scale * o["results"][p][metric]
                for o in groups[g]
            ]
            for p in labels
        }
        paper: Any = pv.TABLE2[key]["values"]
        paper_text = " / ".join(
            f"{pv.TABLE2_COLUMNS[c]} {v[0]:g} ± {v[1]:g}{'*' if v[2] else ''}" for c, v in paper.items()
        )
        for p in labels:
            m, s, cnt = mean_std(vals[p])
            shown = (
                fmt_pm(round(m, 9), round(s, 9))
                if key == "path_growth" and math.isfinite(m)
                else fmt_pm(m, s)
            )
            de = (
                _de_label(p, labels)
                if "[" in p
                else ("de-mmaco" if p != "de-mmaco" and "de-mmaco" in labels else None)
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
                "p_vs_dmeda": wilcoxon_p(vals[p], vals[de]) if de and de != p else None,
                "paper": paper_text if p.startswith("de-mmaco") else "",
            }
            (timing if key in ("planning_time", "planning_memory") else rows).append(row)
    return rows, timing


# --------------------------------------------------------------------------- planning suite
#: Performance targets of the default DE-MMACO, reported as met or missed in the planning
#: suite's notes: (suite prefix, metric, bound).
TARGETS = (
    ("random 50x50", "mean_length_ratio", 1.02),
    ("random 50x50", "max_length_ratio", 1.05),
    ("random 50x50", "median_time_ms", 100.0),
    ("random 50x50", "median_cpu_ms", 100.0),
    ("random 50x50", "success_rate", 1.0),
    ("movingai", "mean_length_ratio", 1.03),
    ("random 40x40x10", "mean_length_ratio", 1.03),
)


def planning(ctx: BenchContext) -> ExperimentResult:
    """Planner performance at equal walks: random 20×20/50×50, Moving AI, 3D 40×40×10, walk throughput.

    Parameters
    ----------
    ctx : BenchContext
        Bench settings.

    Returns
    -------
    ExperimentResult
        Tables ``planning`` (quality + walks) and ``planning_timing``; notes with the
        target checks of the default DE-MMACO and loud SKIPPED lines for missing data.
    """
    maps = 2 if ctx.quick else 20
    limit = 5 if ctx.quick else None
    walks = _walks(ctx)
    seed = task_seeds(ctx.seed, "planning", 1)[0]
    tasks = (
        [Task(f"{_P}:random_grid_run", dict(size=s, maps=maps, seed=seed, walks=walks)) for s in (20, 50)]
        + [
            Task(f"{_P}:movingai_run", dict(name=m, limit=limit, seed=seed, walks=walks))
            for m in MOVINGAI_MAPS
        ]
        + [Task(f"{_P}:grid3d_run", dict(maps=1 if ctx.quick else 5, seed=seed, walks=walks))]
        + [Task(f"{_P}:throughput_run", dict(maps=2 if ctx.quick else 5, seed=seed))]
    )
    out = map_tasks(ctx.executor, tasks, "planning")
    det: list[dict] = []
    tim: list[dict] = []
    notes: list[str] = []
    for o in out[:2] + out[5:6]:
        label = (
            "x".join(map(str, o["size"])) if isinstance(o.get("size"), list) else f"{o['size']}x{o['size']}"
        )
        _suite_rows(f"random {label}", o["results"], det, tim)
    for o in out[2:5]:
        if "skipped" in o:
            notes.append(f"SKIPPED Moving AI {o['map']}: {o['skipped']}")
            det.append({"suite": f"movingai {o['map']}", "configuration": "SKIPPED", "note": o["skipped"]})
            continue
        _suite_rows(
            f"movingai {o['map']} ({'all' if limit is None else f'first {limit}'} scenarios)",
            o["results"],
            det,
            tim,
        )
    thr = out[6]
    tim.append(
        {
            "suite": "random 50x50",
            "configuration": f"ant walk alone ({thr['heuristic']})",
            "walks_per_s": thr["walks_per_s"],
            "walks_per_cpu_s": thr["walks_per_cpu_s"],
        }
    )
    notes.append(
        f"Compiled ant walk throughput on 50×50 (25 %): {fmt(thr['walks_per_s'])} walks/s wall clock, "
        f"{fmt(thr['walks_per_cpu_s'])} walks per CPU second "
        f"(median over {len(thr['per_map'])} maps, {fmt(thr['mean_path_cells'])} cells per walk incl. backtracking)."
    )
    notes.append(
        f"Every planner spends exactly {walks} walks (PSO-RRT: path constructions); rows marked '{ORACLE_LABEL}' are the oracle."
    )
    notes.extend(_target_notes(det, tim))
    return ExperimentResult(
        "planning",
        f"Planner performance suite ({walks} walks per plan)",
        [
            Table(
                "planning",
                "Success and length ratio to the optimum (A* / stored optimum) at equal walks",
                det,
            ),
            Table("planning_timing", "Planning time, memory and walks per second", tim, timing=True),
        ],
        notes=notes,
    )


def _dp4(value: float | None) -> str | None:
    return None if value is None or not math.isfinite(value) else f"{value:.4f}"


def _suite_rows(suite: str, results: dict[str, dict], det: list, tim: list) -> None:
    for name, v in results.items():
        det.append(
            {
                "suite": suite,
                "configuration": name,
                "success_rate": v.get("success_rate"),
                "mean_length_ratio": v.get("mean_length_ratio"),
                "max_length_ratio": v.get("max_length_ratio"),
                "mean_ratio_4dp": _dp4(v.get("mean_length_ratio")),
                "max_ratio_4dp": _dp4(v.get("max_length_ratio")),
                "walks_min": v.get("walks_min"),
                "walks_max": v.get("walks_max"),
            }
        )
        tim.append(
            {
                "suite": suite,
                "configuration": name,
                "median_time_ms": v.get("median_time_ms"),
                "median_cpu_ms": v.get("median_cpu_ms"),
                "peak_memory_mb": v.get("peak_memory_mb"),
                "walks_per_s": v.get("walks_per_s"),
            }
        )


def _target_notes(det: list[dict], tim: list[dict]) -> list[str]:
    default = configurations(("own",))[0]["label"]
    notes = []
    for prefix, metric, bound in TARGETS:
        table = tim if metric in ("median_time_ms", "median_cpu_ms") else det
        for r in table:
            if (
                r["suite"].startswith(prefix)
                and r.get("configuration") == default
                and r.get(metric) is not None
            ):
                v = r[metric]
                ok = v >= bound if metric == "success_rate" else v <= bound
                cmp = ">=" if metric == "success_rate" else "<="
                notes.append(
                    f"target {r['suite']} {metric} {cmp} {bound:g}: {fmt(v, 4)} — {'met' if ok else 'MISSED'}."
                )
    return notes
