"""The end-to-end demonstration pipeline behind ``dmeda demo`` (application layer).

:func:`run_demo` runs the stages of :data:`STAGES` (config, plan, track, analysis, fmu) in
order inside a temporary folder that replaces the output folder only when every stage
succeeded; each stage is a module of this package.
"""

from __future__ import annotations

from .context import DemoContext, DemoResult
from .pipeline import HEADLINES, STAGES, config_stage, headline, run_demo

__all__ = ["DemoContext", "DemoResult", "STAGES", "HEADLINES", "run_demo", "config_stage", "headline"]
