"""The analysis stage of ``dmeda demo``: the linear-analysis HTML report of the run's configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dmeda_ctrl.analysis.report import write_report

from .context import DemoContext

__all__ = ["analysis_stage"]


def analysis_stage(ctx: DemoContext) -> dict[str, Any]:
    """Demo stage: write the analysis report of ``ctx.config`` into ``ctx.out/report/``.

    Parameters
    ----------
    ctx : DemoContext
        The run's context (``out``, ``config``, ``quick``).

    Returns
    -------
    dict
        ``files`` (relative to ``ctx.out``), ``stable``, ``verdict``, the phase and delay
        margins of the velocity loops, the recommended ESO bandwidth and ``seconds``.
    """
    res = write_report(Path(ctx.out) / "report", config=ctx.config, eso="config", quick=bool(ctx.quick))
    s = res.summary
    rel = [str(Path("report") / f.name) for f in res.files]
    rec = s["recommendation"]
    return {
        "files": rel,
        "stable": s["stable"],
        "verdict": s["verdict"],
        "phase_margin_v_deg": s["margins"]["v"]["phase_margin_deg"],
        "phase_margin_omega_deg": s["margins"]["omega"]["phase_margin_deg"],
        "delay_margin_v_s": s["margins"]["v"]["delay_margin_s"],
        "recommended_eso_bandwidth_rad_s": rec["bandwidth_rad_s"],
        "seconds": res.seconds,
    }
