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

__all__ = ["DemoContext", "DemoResult", "STAGES", "run_demo", "config_stage"]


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
}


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
