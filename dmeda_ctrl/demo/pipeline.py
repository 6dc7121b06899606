"""The end-to-end demonstration pipeline behind ``dmeda demo``.

The demo runs a list of *stages* (:data:`STAGES`) in order inside a temporary folder
that becomes the output folder only when every stage succeeded
(:func:`dmeda_ctrl.io.output_directory`: a new or empty folder, or earlier dmeda output with
``force``; never a folder holding other files).  A stage is a function
``stage(ctx: DemoContext) -> dict`` that writes its files under ``ctx.out`` and returns a
summary; later stages read earlier summaries from ``ctx.results`` (e.g. the tracking
stage tracks the trajectory the planning stage wrote).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.config import Config, config_to_toml, default_config
from dmeda_ctrl.io import (
    JSON_SCHEMA,
    atomic_write_text,
    check_output_directory,
    dumps_json,
    output_directory,
    versions,
)
from dmeda_ctrl.registry import Registry

from .context import DemoContext, DemoResult

__all__ = ["STAGES", "HEADLINES", "run_demo", "config_stage", "headline"]


def config_stage(ctx: DemoContext) -> dict[str, Any]:
    """Write the configuration used by the run to ``config.toml``.

    Parameters
    ----------
    ctx : DemoContext
        The run's context.

    Returns
    -------
    dict
        ``{"files": ["config.toml"]}``.
    """
    path = atomic_write_text(ctx.out / "config.toml", config_to_toml(ctx.config))
    return {"files": [path.name]}


#: Stage name -> stage function (lazy ``"module:function"`` entries), run in this order.
STAGES: Registry[Callable[[DemoContext], dict[str, Any]]] = Registry("demo stage")
STAGES.register("config", config_stage, help="write the configuration of the run")
STAGES.register("plan", "dmeda_ctrl.demo.plan:plan_stage", help="plan with DE-MMACO, compare with A*")
STAGES.register("track", "dmeda_ctrl.demo.track:track_stage", help="track the planned reference")
STAGES.register("analysis", "dmeda_ctrl.demo.analysis:analysis_stage", help="linear analysis report")
STAGES.register("fmu", "dmeda_ctrl.demo.fmu:fmu_stage", help="export, validate and co-simulate FMUs")


#: One-line summaries printed by ``dmeda demo`` (format strings over a stage's summary).
HEADLINES: dict[str, str] = {
    "plan": "DE-MMACO path {length:.2f} cells, A* {astar_length:.2f} (ratio {length_ratio:.3f}), "
    "{time_ms:.0f} ms, heuristic {heuristic}",
    "track": "max position error {position_error_max:.4f} m, steady {steady_position_error_max:.4f} m, "
    "disturbance-estimate error {disturbance_estimate_error_max:.3f} m/s^2",
    "analysis": "closed loop {verdict}; phase margins v {phase_margin_v_deg:.1f} deg, "
    "omega {phase_margin_omega_deg:.1f} deg",
    "fmu": "FMPy vs CasADi: plant {plant_fmpy_cvode_vs_casadi_cvodes_max_relative_difference:.1e} (rel.), "
    "closed-loop CS {closed_loop_cs_vs_native_rk4_max_state_difference:.1e}, "
    "co-simulation {cosim_master_vs_native_max_position_difference_m:.1e} m",
}


def headline(name: str, summary: dict[str, Any]) -> str:
    """The one-line summary of stage *name*, or ``""`` if its numbers are missing.

    Parameters
    ----------
    name : str
        Stage name.
    summary : dict
        The stage's summary.

    Returns
    -------
    str
        The line, or ``""`` if *name* has no template or a number is missing.
    """
    template = HEADLINES.get(name)
    if template is None:
        return ""
    try:
        return template.format(**summary)
    except (KeyError, ValueError, TypeError):
        return ""


def run_demo(
    out: str | Path,
    seed: int = 0,
    quick: bool = False,
    config: Config | None = None,
    stages: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    force: bool = False,
) -> DemoResult:
    """Run the demo pipeline and write everything into *out* atomically.

    Parameters
    ----------
    out : path
        Output folder: new or empty, or earlier dmeda output (replaced only with *force*);
        written as a whole when the demo succeeds, untouched otherwise.
    seed : int
        Seed of the single random generator of the run.
    quick : bool
        Small budgets for a fast run.
    config : Config, optional
        Configuration (default: :func:`~dmeda_ctrl.config.default_config`).
    stages : sequence of str, optional
        Subset of :data:`STAGES` to run (in pipeline order); default all.
    progress : callable, optional
        Called with each stage name before it runs.
    force : bool
        Replace *out* if it holds earlier dmeda output.

    Returns
    -------
    DemoResult
        The output folder, each stage's summary and the wall time [s].

    Raises
    ------
    OutputPathError
        *out* may not be written (checked before any stage runs).
    """
    check_output_directory(out, force)
    chosen = STAGES.names() if stages is None else {STAGES.canonical(n) for n in stages}
    names = [n for n in STAGES if n in chosen]
    config = config or default_config()
    start = time.perf_counter()
    with output_directory(out, "dmeda demo", force=force, meta={"seed": seed, "quick": quick}) as tmp:
        ctx = DemoContext(
            out=tmp, config=config, seed=int(seed), rng=np.random.default_rng(seed), quick=quick
        )
        for name in names:
            if progress is not None:
                progress(name)
            ctx.results[name] = STAGES[name](ctx)
        seconds = time.perf_counter() - start
        summary = {
            "schema": JSON_SCHEMA,
            "seed": seed,
            "quick": quick,
            "seconds": seconds,
            "stages": ctx.results,
            "versions": versions(),
        }
        atomic_write_text(tmp / "summary.json", dumps_json(summary, indent=2))
    return DemoResult(out=Path(out).resolve(), stages=dict(ctx.results), seconds=seconds)
