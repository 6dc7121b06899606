"""The end-to-end demonstration pipeline behind ``dmeda demo``.

The demo runs a list of *stages* (:data:`STAGES`) in order inside a temporary folder
that replaces the output folder only when every stage succeeded.  A stage is a function
``stage(ctx: DemoContext) -> dict`` that writes its files under ``ctx.out`` and returns a
summary; later stages read earlier summaries from ``ctx.results`` (e.g. the tracking
stage tracks the trajectory the planning stage wrote).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config, config_to_toml, default_config
from .errors import ConfigError
from .io import atomic_directory, atomic_write_text, dumps_json

__all__ = ["DemoContext", "DemoResult", "STAGES", "HEADLINES", "run_demo", "config_stage", "headline"]


@dataclass
class DemoContext:
    """State handed from stage to stage.

    Attributes
    ----------
    out : Path
        Folder the stage writes into (a temporary folder until the demo succeeds).
    config : Config
        Configuration of the run.
    seed : int
        Seed of the run; ``rng`` is the one generator made from it.
    quick : bool
        Use small budgets (tests, CI).
    results : dict
        Summaries of the stages that ran so far, by stage name.
    """

    out: Path
    config: Config
    seed: int
    rng: np.random.Generator
    quick: bool = False
    results: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class DemoResult:
    """Outcome of :func:`run_demo`: where the files are and each stage's summary."""

    out: Path
    stages: dict[str, dict[str, Any]]
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON)."""
        return {"out": str(self.out), "seconds": self.seconds, "stages": self.stages}


def config_stage(ctx: DemoContext) -> dict[str, Any]:
    """Write the configuration used by the run to ``config.toml``."""
    path = atomic_write_text(ctx.out / "config.toml", config_to_toml(ctx.config))
    return {"files": [path.name]}


#: Stage name -> ``"module:function"`` (or a callable), run in this order.
STAGES: dict[str, str | Callable[[DemoContext], dict[str, Any]]] = {
    "config": config_stage,
    "plan": "dmeda_ctrl.planners.demo_stage:plan_stage",
    "track": "dmeda_ctrl.models.demo_stage:track_stage",
    "analysis": "dmeda_ctrl.analysis.report:analysis_stage",
    "fmu": "dmeda_ctrl.fmu.stage:fmu_stage",
}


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
    """The one-line summary of stage *name*, or ``""`` if its numbers are missing."""
    template = HEADLINES.get(name)
    if template is None:
        return ""
    try:
        return template.format(**summary)
    except (KeyError, ValueError, TypeError):
        return ""


def _resolve(spec: str | Callable[[DemoContext], dict[str, Any]]) -> Callable[[DemoContext], dict[str, Any]]:
    if callable(spec):
        return spec
    module_name, func_name = spec.split(":")
    return getattr(importlib.import_module(module_name), func_name)


def run_demo(out: str | Path, seed: int = 0, quick: bool = False, config: Config | None = None,
             stages: Sequence[str] | None = None,
             progress: Callable[[str], None] | None = None) -> DemoResult:
    """Run the demo pipeline and write everything into *out* atomically.

    Parameters
    ----------
    out : path
        Output folder; replaced as a whole when the demo succeeds, untouched otherwise.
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
    """
    names = list(STAGES) if stages is None else list(stages)
    unknown = [n for n in names if n not in STAGES]
    if unknown:
        raise ConfigError(f"unknown demo stage {unknown[0]!r}; valid stages: {', '.join(STAGES)}")
    names = [n for n in STAGES if n in names]
    config = config or default_config()
    start = time.perf_counter()
    with atomic_directory(out) as tmp:
        ctx = DemoContext(out=tmp, config=config, seed=int(seed),
                          rng=np.random.default_rng(seed), quick=quick)
        for name in names:
            if progress is not None:
                progress(name)
            ctx.results[name] = _resolve(STAGES[name])(ctx)
        seconds = time.perf_counter() - start
        summary = {"seed": seed, "quick": quick, "seconds": seconds, "stages": ctx.results}
        atomic_write_text(tmp / "summary.json", dumps_json(summary, indent=2))
    return DemoResult(out=Path(out).resolve(), stages=dict(ctx.results), seconds=seconds)
