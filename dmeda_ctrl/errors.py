"""Typed exceptions of dmeda_ctrl.

Every error the toolbox raises on purpose derives from :class:`DmedaError` and from the
built-in exception that describes its nature, so callers may catch either.  Errors that
mean *bad input* subclass :class:`ValueError` (the CLI exits with status 2); errors that
mean *a computation failed* subclass :class:`RuntimeError` (exit status 1).
"""

from __future__ import annotations

import errno as _errno

__all__ = [
    "DmedaError",
    "ConfigError",
    "MapError",
    "ReferenceFileError",
    "ModelError",
    "AnalysisError",
    "OutputPathError",
    "OutputWriteError",
    "LimitError",
    "PlanningError",
    "SimulationError",
    "DivergenceError",
    "RunStopped",
    "FMUError",
    "FMUInputError",
    "AlgebraicLoopError",
    "BenchmarkError",
    "CodegenError",
    "CompilerWarning",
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


class OutputPathError(DmedaError, ValueError):
    """An output path may not be written (user data, the current folder, one of the inputs)."""


class OutputWriteError(DmedaError, OSError):
    """Writing an output failed for a reason other than the path (disk full, I/O error): exit 1.

    Parameters
    ----------
    message : str
        One line naming the user's path (never a temporary).
    errno : int, optional
        The operating system's error number.
    """

    def __init__(self, message: str, errno: int | None = None) -> None:
        super().__init__(message)
        self.errno = errno


class LimitError(DmedaError, ValueError):
    """A request exceeds a resource limit (samples, cells, bytes); the message names the limit."""


class PlanningError(DmedaError, RuntimeError):
    """A planner failed for a reason other than an unreachable goal."""


class SimulationError(DmedaError, RuntimeError):
    """An integration failed or diverged."""


class DivergenceError(SimulationError):
    """A simulation diverged or produced invalid numbers; nothing of it may be reported as a result.

    Attributes
    ----------
    t : float or None
        Time [s] at which the run was found invalid.
    reason : str
        What was detected.
    """

    def __init__(self, message: str, t: float | None = None, reason: str = "") -> None:
        super().__init__(message)
        self.t = t
        self.reason = reason or message


class RunStopped(DmedaError, RuntimeError):
    """A computation was stopped before it finished (its stop event was set); it has no result."""


class FMUError(DmedaError, RuntimeError):
    """Exporting, compiling or simulating an FMU failed."""


class FMUInputError(FMUError, ValueError):
    """An FMU file is missing, corrupt, unsafe or lacks the expected variables."""


class AlgebraicLoopError(FMUError):
    """An algebraic loop of a co-simulation had no solution: singular, non-finite, not converged."""


class BenchmarkError(DmedaError, RuntimeError):
    """A benchmark experiment could not be run."""


class CodegenError(DmedaError, RuntimeError):
    """Generated controller code could not be built or does not match the design."""


class CompilerWarning(RuntimeWarning):
    """Generated C code could not be compiled or loaded; a slower path runs instead.

    The command line reports the first one of a run as one line naming *reason* (one broken
    compiler makes every compiled function fall back; it is said once).

    Attributes
    ----------
    reason : str
        Why: the compiler's first error line, ``"no C compiler found"``...
    """

    def __init__(self, message: str, reason: str = "") -> None:
        super().__init__(message)
        self.reason = reason or message


def is_input_error(exc: BaseException) -> bool:
    """Return True when *exc* signals bad user input (CLI exit status 2).

    Parameters
    ----------
    exc : BaseException
        The error.

    Returns
    -------
    bool
        ``ValueError`` (every typed input error) and the file errors that mean a wrong path
        (including a name too long for the file system, or a loop of symbolic links).
    """
    if isinstance(exc, OSError) and exc.errno in _PATH_ERRNOS:
        return True
    return isinstance(
        exc, (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError)
    )


_PATH_ERRNOS = frozenset({_errno.ENAMETOOLONG, _errno.ELOOP})
