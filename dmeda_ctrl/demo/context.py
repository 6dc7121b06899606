"""What the stages of ``dmeda demo`` share: the context handed from stage to stage, the result."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.config import Config

__all__ = ["DemoContext", "DemoResult"]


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
    rng : numpy.random.Generator
        The run's one random generator (made from *seed* by :func:`dmeda_ctrl.rng.make_rng`).
    quick : bool
        Use small budgets (a quick check that every stage runs; numbers not comparable
        with the paper's).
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
    """Outcome of :func:`~dmeda_ctrl.demo.run_demo`: where the files are, each stage's summary.

    Attributes
    ----------
    out : Path
        The output folder.
    stages : dict
        Summary of each stage, by stage name.
    seconds : float
        Wall-clock time of the whole demo.
    """

    out: Path
    stages: dict[str, dict[str, Any]]
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for JSON).

        Returns
        -------
        dict
            ``out`` (str), ``seconds`` and ``stages``.
        """
        return {"out": str(self.out), "seconds": self.seconds, "stages": self.stages}
