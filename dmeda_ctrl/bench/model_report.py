"""``dmeda bench report``: the speed targets of ``dmeda report --model`` (issue 24).

``report --model cartpole`` (a 4-state plant; 7 closed-loop states with the ESO) is written
twice into a temporary folder the bench owns: with ``--quick`` (target ≤ 10 s on 2 cores)
and in full (target ≤ 60 s). The wall time of :func:`~dmeda_ctrl.analysis.loop_report.write_loop_report`
is measured (the import of python-control and matplotlib included: the first report of the
process pays it, as a command does); ``--quick`` of the bench writes only the quick report.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from .results import BenchContext, ExperimentResult, Table, targets_note
from .runner import call_task

__all__ = ["report_timing", "report", "QUICK_TARGET_S", "FULL_TARGET_S"]

#: ``report --model --quick`` of a 4-state loop [s].
QUICK_TARGET_S = 10.0
#: ``report --model`` (full) of a 4-state loop [s].
FULL_TARGET_S = 60.0


def report_timing(quick: bool = False) -> dict[str, Any]:
    """Write the cart-pole's report (quick, and full unless *quick*) and time it.

    Parameters
    ----------
    quick : bool
        Only the quick report.

    Returns
    -------
    dict
        ``runs``: ``{"quick"|"full": {"seconds", "plant_states", "loop_states", "verdict",
        "target_s"}}``.
    """
    t0 = time.perf_counter()
    from dmeda_ctrl.analysis.loop_report import write_loop_report
    from dmeda_ctrl.models.entry import resolve_model

    ml = resolve_model("cartpole")
    runs: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="dmeda_bench_report_") as tmp:
        for mode in ("quick",) if quick else ("quick", "full"):
            start = t0 if mode == "quick" else time.perf_counter()
            res = write_loop_report(Path(tmp) / mode, ml, quick=mode == "quick")
            runs[mode] = {
                "seconds": time.perf_counter() - start,
                "plant_states": ml.model.states.size if ml.model is not None else None,
                "loop_states": ml.loop.states.size,
                "verdict": res.summary["verdict"],
                "target_s": QUICK_TARGET_S if mode == "quick" else FULL_TARGET_S,
            }
    return {"runs": runs}


def report(ctx: BenchContext) -> ExperimentResult:
    """``dmeda bench report``: the speed targets of ``dmeda report --model``.

    Parameters
    ----------
    ctx : BenchContext
        Bench context.

    Returns
    -------
    ExperimentResult
        Its tables, raw timings and verdicts (``report``).
    """
    data = call_task(ctx.executor, "dmeda_ctrl.bench.model_report:report_timing", "report", quick=ctx.quick)
    rows = [
        {
            "report": f"report --model cartpole{' --quick' if mode == 'quick' else ''}",
            "plant states": r["plant_states"],
            "loop states": r["loop_states"],
            "seconds": round(r["seconds"], 2),
            "target [s]": r["target_s"],
            "target": "met" if r["seconds"] <= r["target_s"] else "NOT met",
        }
        for mode, r in data["runs"].items()
    ]
    res = ExperimentResult(
        "report",
        "report --model: speed targets",
        [
            Table(
                "report_timing",
                "dmeda report --model wall time (the first run includes the imports)",
                rows,
                timing=True,
            )
        ],
        data=data,
    )
    missed = [r["report"] for r in rows if r["target"] != "met"]
    res.notes.append(targets_note("report --model speed targets", missed))
    return res
