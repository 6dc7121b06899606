"""``dmeda bench sampling``: the targets of the sampled-data analysis (issue 28, item 3).

* at T → 0 the sampled-loop phase margin converges to the continuous one: within
  :data:`CONVERGENCE_DEG` at T = 1e-5 s;
* python-control's margins (on the bilinear image of the discrete loop) equal an own
  root finding on ``L(e^(jωT))`` evaluated from the plant and controller blocks, to
  :data:`CROSS_CHECK_RTOL` relative (T = 1e-3 s);
* at finite T the phase loss is the hold's part plus the controller's own part to first
  order: relative residual at most :data:`FIRST_ORDER_RTOL` at T = 1e-4 s, and falling by
  at least :data:`SECOND_ORDER_FACTOR` from T = 1e-3 s (the residual is O(T²)).

Cases: the built-in cart-pole and the built-in DC motor (``--model dcmotor``) closed on
its angle, zoh predictive observer.  The analysis time is a timing table.
"""

from __future__ import annotations

import time
from typing import Any

from .results import BenchContext, ExperimentResult, Table, targets_note
from .runner import call_task

__all__ = [
    "sampling_targets",
    "sampling",
    "CONVERGENCE_DEG",
    "CROSS_CHECK_RTOL",
    "FIRST_ORDER_RTOL",
    "SECOND_ORDER_FACTOR",
]

#: |PM(T = 1e-5 s) − PM(continuous)| [deg].
CONVERGENCE_DEG = 0.05
#: python-control (bilinear image) against the own unit-circle evaluation (relative).
CROSS_CHECK_RTOL = 1e-9
#: |loss − (hold + controller)| / loss at T = 1e-4 s.
FIRST_ORDER_RTOL = 1e-2
#: residual(T = 1e-3 s) / residual(T = 1e-4 s) at least this (second order: 100).
SECOND_ORDER_FACTOR = 50.0


def _case(name: str) -> dict[str, Any]:
    from dmeda_ctrl.analysis.model_loop import analyse_model_loop
    from dmeda_ctrl.analysis.sampled_loop import analyse_sampled_loop, sampled_loop
    from dmeda_ctrl.analysis.sampled_margins import unit_circle_margins
    from dmeda_ctrl.analysis.sampling import phase_loss_terms
    from dmeda_ctrl.models.entry import resolve_model
    from dmeda_ctrl.models.user_model import ControllerSpec

    if name == "cartpole":
        ml = resolve_model("cartpole")
    else:
        ml = resolve_model(
            "dcmotor", controller=ControllerSpec(output="theta", b0=2.0, controller_bandwidth=5.0)
        )
    (cont,) = analyse_model_loop(ml).channels
    t0 = time.perf_counter()
    (tiny,) = analyse_sampled_loop(ml, 1e-5).channels
    seconds = time.perf_counter() - t0
    (mid,) = analyse_sampled_loop(ml, 1e-3).channels
    own_pm, own_wgc = unit_circle_margins(sampled_loop(ml, 1e-3).response, 1e-3)
    a, b = phase_loss_terms(ml, 1e-4), phase_loss_terms(ml, 1e-3)
    res_a, res_b = abs(a["loss_deg"] - a["predicted_deg"]), abs(b["loss_deg"] - b["predicted_deg"])
    return {
        "continuous_pm_deg": cont.phase_margin_deg,
        "pm_1e-5_deg": tiny.phase_margin_deg,
        "convergence_deg": abs(tiny.phase_margin_deg - cont.phase_margin_deg),
        "cross_check_rel": max(
            abs(mid.phase_margin_deg - own_pm) / abs(own_pm),
            abs(mid.gain_crossover_rad_s - own_wgc) / own_wgc,
        ),
        "loss_1e-4_deg": a["loss_deg"],
        "hold_1e-4_deg": a["zoh_deg"],
        "controller_1e-4_deg": a["controller_deg"],
        "half_sample_1e-4_deg": a["half_sample_deg"],
        "first_order_rel": res_a / abs(a["loss_deg"]),
        "residual_ratio": res_b / res_a if res_a > 0 else float("inf"),
        "analyse_seconds": seconds,
    }


def sampling_targets(quick: bool = False) -> dict[str, Any]:
    """Measure the targets on both cases (the benchmark task).

    Parameters
    ----------
    quick : bool
        Unused (the cases are small); kept for the bench protocol.

    Returns
    -------
    dict
        ``cases`` (name -> numbers) and the tolerances.
    """
    del quick
    cases = {"cartpole": _case("cartpole"), "dc motor (angle)": _case("motor")}
    return {
        "cases": cases,
        "convergence_deg": CONVERGENCE_DEG,
        "cross_check_rtol": CROSS_CHECK_RTOL,
        "first_order_rtol": FIRST_ORDER_RTOL,
        "second_order_factor": SECOND_ORDER_FACTOR,
    }


def _met(case: dict[str, Any]) -> bool:
    return (
        case["convergence_deg"] <= CONVERGENCE_DEG
        and case["cross_check_rel"] <= CROSS_CHECK_RTOL
        and case["first_order_rel"] <= FIRST_ORDER_RTOL
        and case["residual_ratio"] >= SECOND_ORDER_FACTOR
    )


def sampling(ctx: BenchContext) -> ExperimentResult:
    """``dmeda bench sampling``: the accuracy targets of ``analyse loop --period``.

    Parameters
    ----------
    ctx : BenchContext
        Bench context.

    Returns
    -------
    ExperimentResult
        Its tables, raw rows and verdicts (``sampling``).
    """
    data = call_task(
        ctx.executor, "dmeda_ctrl.bench.exp_sampling:sampling_targets", "sampling", quick=ctx.quick
    )
    rows, timing = [], []
    for name, c in data["cases"].items():
        rows.append(
            {
                "case": name,
                "continuous PM [deg]": f"{c['continuous_pm_deg']:.6f}",
                "|PM(1e-5 s) - PM| [deg]": f"{c['convergence_deg']:.2e}",
                "python-control vs unit circle": f"{c['cross_check_rel']:.2e}",
                "loss at 1e-4 s [deg]": f"{c['loss_1e-4_deg']:.6f}",
                "hold + controller [deg]": f"{c['hold_1e-4_deg']:.6f} + {c['controller_1e-4_deg']:.6f}",
                "w_gc T/2 [deg]": f"{c['half_sample_1e-4_deg']:.6f}",
                "first-order residual": f"{c['first_order_rel']:.2e}",
                "residual ratio 1e-3/1e-4 s": f"{c['residual_ratio']:.1f}",
                "targets": "met" if _met(c) else "NOT met",
            }
        )
        timing.append({"case": name, "analyse_sampled_loop_seconds": c["analyse_seconds"]})
    res = ExperimentResult(
        "sampling",
        "analyse loop --period: sampled-data targets",
        [
            Table(
                "sampling",
                "Sampled-data margins against the continuous loop and an independent evaluation",
                rows,
                note=f"targets: |PM(T = 1e-5 s) - PM(continuous)| <= {CONVERGENCE_DEG:g} deg; margins <= "
                f"{CROSS_CHECK_RTOL:g} relative to root finding on L(e^jwT) (T = 1e-3 s); phase loss = hold's "
                f"part + controller's part with a relative residual <= {FIRST_ORDER_RTOL:g} at T = 1e-4 s, "
                f"falling >= {SECOND_ORDER_FACTOR:g}x from 1e-3 s (first order). zoh predictive observer.",
            ),
            Table("sampling_timing", "analyse_sampled_loop wall time (T = 1e-5 s)", timing, timing=True),
        ],
        data=data,
    )
    missed = [r["case"] for r in rows if r["targets"] != "met"]
    res.notes.append(targets_note("sampled-data targets", missed))
    return res
