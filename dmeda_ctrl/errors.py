"""Typed exceptions of dmeda_ctrl.

Every error the toolbox raises on purpose derives from :class:`DmedaError` and from the
built-in exception that describes its nature, so callers may catch either.  Errors that
mean *bad input* subclass :class:`ValueError` (the CLI exits with status 2); errors that
mean *a computation failed* subclass :class:`RuntimeError` (exit status 1).
"""

from __future__ import annotations

__all__ = [
    "DmedaError",
    "ConfigError",
    "MapError",
    "ReferenceFileError",
    "ModelError",
    "AnalysisError",
    "PlanningError",
    "SimulationError",
    "FMUError",
    "FMUInputError",
    "BenchmarkError",
    "is_input_error",
]


class DmedaError(Exception):
    """Base class of every error raised deliberately by dmeda_ctrl."""


class ConfigError(DmedaError, ValueError):
    """An option or configuration value is unknown, non-finite or physically impossible."""


class MapError(DmedaError, ValueError):
    """A grid map is malformed, or a start/goal lies outside the map or in an obstacle."""


class ReferenceFileError(DmedaError, ValueError):
    """A reference-trajectory file is malformed (unknown fields, non-monotonic time, ...)."""


class ModelError(DmedaError, ValueError):
    """A symbolic model was given inconsistent dimensions or parameters."""


class AnalysisError(DmedaError, ValueError):
    """An analysis request is ill-posed (empty sweep, negative gains, ...)."""


class PlanningError(DmedaError, RuntimeError):
    """A planner failed for a reason other than an unreachable goal."""


class SimulationError(DmedaError, RuntimeError):
    """An integration failed or diverged."""


class FMUError(DmedaError, RuntimeError):
    """Exporting, compiling or simulating an FMU failed."""


class FMUInputError(FMUError, ValueError):
    """An FMU file is missing, corrupt, unsafe or lacks the expected variables."""


class BenchmarkError(DmedaError, RuntimeError):
    """A benchmark experiment could not be run."""


def is_input_error(exc: BaseException) -> bool:
    """Return True when *exc* signals bad user input (CLI exit status 2)."""
    return isinstance(exc, (ValueError, FileNotFoundError, IsADirectoryError, PermissionError))
