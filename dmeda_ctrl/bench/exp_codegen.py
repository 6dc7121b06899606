"""``dmeda bench codegen``: discrete observer pole placement and the generated C step's speed.

Runs :func:`dmeda_ctrl.models.codegen_benchmark.codegen_benchmark` in this process (a timing
benchmark: the calls are timed in a C loop on this machine) and tabulates the worst
characteristic-polynomial error per ESO order, the nanoseconds per ``ctrl_step`` call and
the equality of the compiled code with the toolbox's step.
"""

from __future__ import annotations

from typing import Any

from dmeda_ctrl.errors import CodegenError

from .results import BenchContext, ExperimentResult, Table, fmt

__all__ = ["codegen"]


def _pole_table(data: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for order in sorted({r["order"] for r in data["poles"]}):
        mine = [r for r in data["poles"] if r["order"] == order]
        worst = max(mine, key=lambda r: r["error"])
        rows.append(
            {
                "eso_order": order,
                "cases": len(mine),
                "max_coefficient_error": worst["error"],
                "at_bandwidth": worst["bandwidth"],
                "at_period": worst["period"],
                "target": data["pole_target"],
                "pass": worst["error"] <= data["pole_target"],
            }
        )
    return rows


def codegen(ctx: BenchContext) -> ExperimentResult:
    """Pole placement (ESO orders 2–4) and ``ctrl_step`` ns per call of an order-3 ADRC.

    Parameters
    ----------
    ctx : BenchContext
        Bench settings (``quick``: fewer cases, a short timed loop).

    Returns
    -------
    ExperimentResult
        Its tables, figures, raw runs and verdicts (``codegen``).
    """
    from dmeda_ctrl.models.codegen_benchmark import codegen_benchmark

    res = ExperimentResult("codegen", "Discrete ESO pole placement and generated C speed")
    try:
        data = codegen_benchmark(quick=ctx.quick)
    except CodegenError as exc:
        res.notes.append(f"not run: {exc}")
        return res
    timing = [
        {
            "case": p,
            "ns_per_call": t["ns_per_call"],
            "calls": t["calls"],
            "target_ns": data["ns_target"] if p in ("double", "float") else None,  # the order-3 ADRC's target
            "max_ulp_vs_toolbox": data["verification"][p]["max_ulp"],
            "relative_error_vs_double": data["verification"][p]["relative_error"],
        }
        for p, t in data["timing"].items()
    ]
    res.tables = [
        Table(
            "codegen_poles",
            "Characteristic polynomial of the zoh ESO vs (z − e^(−ω_o T))^n",
            _pole_table(data),
        ),
        Table(
            "codegen_timing",
            "ctrl_step of an order-3 ADRC (T = 1 ms), timed in a C loop",
            timing,
            timing=True,
        ),
    ]
    res.data = data
    ns = data["timing"]["double"]["ns_per_call"]
    res.notes.append(
        f"Pole placement: worst coefficient error {fmt(data['pole_error_max'])} over {len(data['poles'])} cases "
        f"(target {data['pole_target']:g}): {'met' if data['poles_pass'] else 'NOT met'}."
    )
    res.notes.append(
        f"ctrl_step (double): {ns:.1f} ns per call (target {data['ns_target']:g} ns): "
        f"{'met' if data['speed_pass'] else 'NOT met'} on this machine; calls through a volatile "
        "function pointer (not inlined), minimum over the timed loops."
    )
    return res
