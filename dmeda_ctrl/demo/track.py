"""The tracking stage of ``dmeda demo``: track the planned trajectory with DME-DA.

Wired into :data:`dmeda_ctrl.demo.STAGES` as ``"dmeda_ctrl.demo.track:track_stage"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dmeda_ctrl.io import atomic_write_text, dumps_json
from dmeda_ctrl.models.reference import circle_reference, reference_from_table
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.reference_table import ReferenceTable

from .context import DemoContext

__all__ = ["track_stage"]

_CIRCLE_SECONDS = (10.0, 40.0)  # quick, full


def track_stage(ctx: DemoContext) -> dict[str, Any]:
    """Track the planned trajectory if the planning stage wrote one, else the default circle.

    Writes ``tracking.png``, ``tracking.csv`` (every 10th sample) and ``tracking.json``
    (metrics and run metadata) into ``ctx.out``.

    Parameters
    ----------
    ctx : DemoContext
        The run's context; ``ctx.results["plan"]["reference"]`` (a reference JSON file
        relative to ``ctx.out``) is tracked when present.

    Returns
    -------
    dict
        ``files``, ``reference``, ``duration`` and the tracking metrics
        (``position_error_max``, ``steady_position_error_max``, ...).
    """
    out = Path(ctx.out)
    ref_file = (ctx.results.get("plan") or {}).get("reference")
    if ref_file:
        table = ReferenceTable.load(out / ref_file)
        reference = reference_from_table(table)
        duration = table.duration + 2.0
    else:
        reference = circle_reference()
        duration = _CIRCLE_SECONDS[0] if ctx.quick else _CIRCLE_SECONDS[1]
    loop = closed_loop(ctx.config, reference, "constant")
    result = simulate(loop, duration, dt=1e-3, seed=ctx.seed)
    result.plot(out / "tracking.png")
    result.save_csv(out / "tracking.csv", every=10)
    summary = result.to_dict()
    summary.update(reference=reference.name, reference_file=ref_file, duration=duration)
    atomic_write_text(out / "tracking.json", dumps_json(summary) + "\n")
    metrics = result.metrics.to_dict()
    return {
        "files": ["tracking.png", "tracking.csv", "tracking.json"],
        "reference": reference.name,
        "duration": duration,
        **metrics,
    }
