"""Control experiments of ``dmeda bench``: Figs. 9, 10, 11 and the Table 2 control rows."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dmeda_ctrl.config import default_config

from . import paper_values as pv
from .control import CONTROLLER_COLUMNS, DELAY_AWARE_KF, scenario_settings
from .figures import fig9_figure, fig10_figure, fig11_figure
from .results import BenchContext, ExperimentResult, Table, fmt, fmt_pm, mean_std, wilcoxon_p
from .runner import Task, map_tasks, task_seeds

__all__ = ["fig9", "fig10", "fig11", "table2_control", "CONTROL_ROWS"]

_RUN = "dmeda_ctrl.bench.control:control_run"
_REPEATS = "dmeda_ctrl.bench.control:control_repeats"
_LABEL = {
    "dme-da": "DME-DA",
    "dme-da-paper-eso": "DME-DA (paper ESO β=160/110)",
    "pso-ga-pid": "PSO-GA-PID",
    "aco-nn": "ACO-NN",
    "ga-smc": "GA-SMC",
}
_PAPER_COL = {
    "dme-da": "dme-da",
    "dme-da-paper-eso": "dme-da",
    "pso-ga-pid": "pso-ga-pid",
    "aco-nn": "aco-nn",
    "ga-smc": "ga-smc",
}


def _figure_runs(ctx: BenchContext, scenarios: tuple[str, ...], experiment: str, every: int) -> list[dict]:
    seed = task_seeds(ctx.seed, experiment, 1)[0]
    tasks = [
        Task(_RUN, dict(scenario=s, column=c, seed=seed, quick=ctx.quick, series_every=every), f"{s}/{c}")
        for s in scenarios
        for c in CONTROLLER_COLUMNS
    ]
    return map_tasks(ctx.executor, tasks, experiment)


def _raw(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "series"} for r in rows]


def fig9(ctx: BenchContext) -> ExperimentResult:
    """Fig. 9: straight line (0.5 m initial lateral offset) and circle, every controller.

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (quick mode, seed, executor, output folder).

    Returns
    -------
    ExperimentResult
        Its tables, figures, raw runs and verdicts (``fig9``).
    """
    runs = _figure_runs(ctx, ("fig9_line", "fig9_circle"), "fig9", 10)
    by = {(r["scenario"], r["controller"]): r for r in runs}
    rows = []
    for c in CONTROLLER_COLUMNS:
        line, circ = by[("fig9_line", c)], by[("fig9_circle", c)]
        rows.append(
            {
                "controller": _LABEL[c],
                "line_lateral_at_x_0.5_m": line.get("lateral_at_x_0_5"),
                "paper_line_lateral_at_x_0.5_m": pv.FIG9["line_dmeda_lateral_at_x_0.5"]
                if c == "dme-da"
                else None,
                "line_lateral_at_x_1.5_m": line.get("lateral_at_x_1_5"),
                "paper_line_lateral_at_x_1.5_m": pv.FIG9["line_pid_nn_lateral_at_x_1.5"]
                if c in ("pso-ga-pid", "aco-nn")
                else None,
                "line_steady_error_max_m": line.get("steady_position_error_max"),
                "circle_position_error_max_m": circ.get("position_error_max"),
                "paper_circle_deviation_m": {
                    "dme-da": pv.FIG9["circle_dmeda_deviation_bound"],
                    "ga-smc": pv.FIG9["circle_smc_max_deviation"],
                }.get(c),
                "circle_steady_error_max_m": circ.get("steady_position_error_max"),
            }
        )
    fig9_figure(runs, ctx.out / "fig9_tracking.png", _LABEL)
    res = ExperimentResult(
        "fig9",
        "Fig. 9 — trajectory tracking (line, circle)",
        [Table("fig9", "Fig. 9 tracking errors (ours beside the paper's claims)", rows)],
        ["fig9_tracking.png"],
        _raw(runs),
    )
    d = by[("fig9_line", "dme-da")].get("lateral_at_x_0_5")
    res.notes.append(
        f"Line: DME-DA lateral error at x = 0.5 m is {fmt(d)} m (paper 0.1 m). Circle: every "
        f"controller stays far inside the paper's ±0.2 m band; GA-SMC's maximum deviation is "
        f"{fmt(by[('fig9_circle', 'ga-smc')].get('position_error_max'))} m, NOT the paper's 0.72 m."
    )
    worse = [
        c
        for c in CONTROLLER_COLUMNS[2:]
        if (by[("fig9_circle", c)].get("position_error_max") or math.inf)
        > (by[("fig9_circle", "dme-da")].get("position_error_max") or 0)
    ]
    res.notes.append(
        "Baselines with a larger circle error than DME-DA: "
        f"{', '.join(_LABEL[c] for c in worse) or 'none'}; all errors are millimetres, so the paper's "
        "large baseline deviations (0.35 m, 0.72 m) are NOT reproduced (tuned baselines with V̇_c "
        "feed-forward and the same nominal model are strong controllers)."
    )
    return res


def fig10(ctx: BenchContext) -> ExperimentResult:
    """Fig. 10: ±10 m/s² square wave (period 100 s, 300 s) on the v channel; estimate vs x_t.

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (quick mode, seed, executor, output folder).

    Returns
    -------
    ExperimentResult
        Its tables, figures, raw runs and verdicts (``fig10``).
    """
    runs = _figure_runs(ctx, ("fig10_square",), "fig10", 50)
    rows = []
    for r in runs:
        c = r["controller"]
        rows.append(
            {
                "controller": _LABEL[c],
                "estimate": _ESTIMATE[c],
                "estimate_error_max_m_s2": r.get("estimate_error_max"),
                "estimate_error_rms_m_s2": r.get("estimate_error_rms"),
                "paper_error_bound_m_s2": pv.FIG10["dmeda_error_bound"] if c == "dme-da" else None,
                "position_error_max_m": r.get("position_error_max"),
                "diverged": r["diverged"],
            }
        )
    fig10_figure(runs, ctx.out / "fig10_disturbance.png", _LABEL)
    dur = scenario_settings("fig10_square", ctx.quick)["duration"]
    res = ExperimentResult(
        "fig10",
        f"Fig. 10 — square-wave disturbance estimation ({dur:g} s)",
        [Table("fig10", "Disturbance-estimation error |d̂ − x_t| on v, outside 2 s edge windows", rows)],
        ["fig10_disturbance.png"],
        _raw(runs),
    )
    by = {r["controller"]: r for r in runs}
    eso = default_config().eso
    res.notes.append(
        f"DME-DA (recommended ESO β1 = {eso.beta1:g}, β2 = {eso.beta2:g}) max error {fmt(by['dme-da'].get('estimate_error_max'))} m/s² "
        f"(paper: within ±0.5); with the paper's ESO gains {fmt(by['dme-da-paper-eso'].get('estimate_error_max'))}"
        " m/s² — the paper's β1 = 160, β2 = 110 put an ESO pole at −0.69 rad/s, so its estimate "
        "lags each 20 m/s² jump for seconds."
    )
    res.notes.append(
        "The baselines have no observer; their 'estimates' are the defined implied quantities "
        "(PID −K_i ξ, SMC equivalent control, NN output). The paper's 2.2–3.0 m/s² baseline errors "
        "are not reproduced by our tuned baselines."
    )
    return res


_ESTIMATE = {
    "dme-da": "ESO z2",
    "dme-da-paper-eso": "ESO z2",
    "pso-ga-pid": "−K_i ξ (integrator)",
    "aco-nn": "−Ŵᵀφ (network output)",
    "ga-smc": "−(η s + K sat(s/Φ)) (equivalent control)",
}


def fig11(ctx: BenchContext) -> ExperimentResult:
    """Fig. 11: v and ω tracking from rest on the circle (0.3 m initial offset).

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (quick mode, seed, executor, output folder).

    Returns
    -------
    ExperimentResult
        Its tables, figures, raw runs and verdicts (``fig11``).
    """
    runs = _figure_runs(ctx, ("fig11_velocity",), "fig11", 10)
    rows = []
    for r in runs:
        c = r["controller"]
        rows.append(
            {
                "controller": _LABEL[c],
                "v_settling_s": r.get("v_settling_s"),
                "paper_v_settling_s": {
                    "dme-da": pv.FIG11["dmeda_v_converges_within"],
                    "pso-ga-pid": pv.FIG11["pid_v_stabilises_at"],
                }.get(c),
                "omega_settling_s": r.get("omega_settling_s"),
                "paper_omega_settling_s": {
                    "dme-da": pv.FIG11["dmeda_omega_converges_within"],
                    "pso-ga-pid": pv.FIG11["pid_omega_stabilises_at"],
                }.get(c),
                "velocity_error_rms": r.get("velocity_error_rms"),
                "angular_velocity_error_rms": r.get("angular_velocity_error_rms"),
            }
        )
    fig11_figure(runs, ctx.out / "fig11_velocity.png", _LABEL)
    res = ExperimentResult(
        "fig11",
        "Fig. 11 — linear and angular velocity tracking",
        [Table("fig11", "Settling times (|v − v_r| < 0.02 m/s, |ω − ω_r| < 0.02 rad/s for good)", rows)],
        ["fig11_velocity.png"],
        _raw(runs),
    )
    res.notes.append(
        "All controllers settle v and ω within a few seconds (from rest with 0.3 m offset); "
        "the paper's 280 s PID stabilisation and the non-converging ACO-NN are not reproduced."
    )
    return res


#: Control rows of Table 2: key -> (scenario, metric, unit).
CONTROL_ROWS = {
    "square_wave_error": ("fig10_square", "estimate_error_max", "m/s²"),
    "noise_error": ("noise", "steady_position_error_max", "m"),
    "delay_overshoot": ("delay", "overshoot_percent", "%"),
    "delay_overshoot_delay_aware": ("delay_aware", "overshoot_percent", "%"),
}


def table2_control(ctx: BenchContext) -> tuple[list[dict], list[dict], list[str]]:
    """Table 2 control rows: (table rows, raw rows, notes).

    Each (row, controller) is one task whose repeats run as one
    :func:`~dmeda_ctrl.models.batch.simulate_batch` (:func:`~.control.control_repeats`).

    Parameters
    ----------
    ctx : BenchContext
        The bench settings (repeats, seed, executor).

    Returns
    -------
    tuple
        ``(rows, raw, notes)``.
    """
    n = ctx.repeats()
    tasks = []
    for key, (scenario, _, _) in CONTROL_ROWS.items():
        seeds = task_seeds(ctx.seed, f"table2/{key}", n)
        scales = [float(0.8 + 0.4 * np.random.default_rng(s).random()) for s in seeds]
        for c in CONTROLLER_COLUMNS:  # one task per (row, controller): the loop is built once
            tasks.append(
                Task(
                    _REPEATS,
                    dict(
                        scenario=scenario, column=c, seeds=seeds, quick=ctx.quick, disturbance_scales=scales
                    ),
                    f"{key}/{c}",
                )
            )
    out = iter(map_tasks(ctx.executor, tasks, "table2 control"))
    raw, rows = [], []
    for key, (_scenario, metric, unit) in CONTROL_ROWS.items():
        values: dict[str, list] = {}
        diverged: dict[str, int] = {}
        for c in CONTROLLER_COLUMNS:
            runs = next(out)
            values[c] = [None if o["diverged"] else o.get(metric) for o in runs]
            diverged[c] = sum(int(o["diverged"]) for o in runs)
            raw += [{"row": key, "repeat": r, **o} for r, o in enumerate(runs)]
        paper_key = "delay_overshoot" if key.startswith("delay") else key
        for c in CONTROLLER_COLUMNS:
            m, s, cnt = mean_std(values[c])
            pm: Any = pv.TABLE2[paper_key]["values"][_PAPER_COL[c]]  # type: ignore[index]
            p = None if c == "dme-da" else wilcoxon_p(values[c], values["dme-da"])
            rows.append(
                {
                    "row": key,
                    "metric": _ROW_LABEL[key],
                    "unit": unit,
                    "column": _LABEL[c],
                    "ours": fmt_pm(m, s),
                    "mean": m,
                    "std": s,
                    "n": cnt,
                    "diverged": diverged[c],
                    "p_vs_dmeda": p,
                    "paper": f"{pm[0]:g} ± {pm[1]:g}{'*' if pm[2] else ''}",
                }
            )
    notes = [
        f"Control rows: {n} repeats; repeat r scales the plant's ε_d by s_r ~ U(0.8, 1.2), shared by all "
        "controllers (paired Wilcoxon signed-rank against DME-DA; p = n/a when a column diverged in "
        "every repeat or has < 2 finite pairs).",
        "Delay row, paper gains: with K_f = 100 a 100 ms actuation delay destabilises the DME-DA velocity loop "
        "(K_f·T = 10 > π/2); the tuned baselines diverge for the same reason — the paper's 4.2 % overshoot is "
        "not reproducible with its own gains.",
        f"Delay-aware row: DME-DA with K_f = {DELAY_AWARE_KF:g} (K_f·T = 0.5) and the ESO fed with the applied "
        "(delayed) torque; baselines with their velocity-loop gain scaled to 0.5/T and their integral action "
        "capped (models.baselines.delay_aware_gains).",
    ]
    return rows, raw, notes


_ROW_LABEL = {
    "square_wave_error": "Square wave disturbance error (max, outside 2 s edge windows)",
    "noise_error": "Error under 20% speed noise (circle, max position error t ≥ 5 s)",
    "delay_overshoot": "100 ms delay overshoot, paper gains (0.5 m lateral offset, line)",
    "delay_overshoot_delay_aware": "100 ms delay overshoot, delay-aware configuration",
}
