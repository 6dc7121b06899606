"""dmeda_ctrl.errors: every typed error is a DmedaError and the built-in of its nature; bad
input (exit 2) is told apart from a failed computation (exit 1)."""

from __future__ import annotations

import errno

import pytest

from dmeda_ctrl import errors
from dmeda_ctrl.errors import (
    CompilerWarning,
    ConfigError,
    DivergenceError,
    DmedaError,
    FMUError,
    FMUInputError,
    OutputWriteError,
    SimulationError,
    is_input_error,
)

#: error -> the built-in it must also be (ValueError: bad input, RuntimeError: failed computation)
NATURE = {
    "ConfigError": ValueError,
    "MapError": ValueError,
    "ReferenceFileError": ValueError,
    "ModelError": ValueError,
    "AnalysisError": ValueError,
    "OutputPathError": ValueError,
    "LimitError": ValueError,
    "FMUInputError": ValueError,
    "OutputWriteError": OSError,
    "PlanningError": RuntimeError,
    "SimulationError": RuntimeError,
    "DivergenceError": RuntimeError,
    "RunStopped": RuntimeError,
    "FMUError": RuntimeError,
    "BenchmarkError": RuntimeError,
    "CodegenError": RuntimeError,
    "AlgebraicLoopError": RuntimeError,
}


def test_every_exported_error_is_a_dmeda_error_of_its_nature():
    exported = {n for n in errors.__all__ if isinstance(getattr(errors, n), type)}
    assert exported == set(NATURE) | {"DmedaError", "CompilerWarning"}
    for name, builtin in NATURE.items():
        cls = getattr(errors, name)
        assert issubclass(cls, DmedaError) and issubclass(cls, builtin), name
        assert is_input_error(cls("x")) is (builtin is ValueError), name
    assert issubclass(DivergenceError, SimulationError) and issubclass(FMUInputError, FMUError)
    assert issubclass(CompilerWarning, RuntimeWarning) and not issubclass(CompilerWarning, DmedaError)


def test_errors_carry_their_details():
    div = DivergenceError("diverged at t = 2 s", t=2.0)
    assert (str(div), div.t, div.reason) == ("diverged at t = 2 s", 2.0, "diverged at t = 2 s")
    assert DivergenceError("m", reason="non-finite state").reason == "non-finite state"
    out = OutputWriteError("cannot write out.csv: disk full", errno=errno.ENOSPC)
    assert out.errno == errno.ENOSPC and str(out) == "cannot write out.csv: disk full"
    assert not is_input_error(out)  # a full disk is not the user's input
    warn = CompilerWarning("compiled code unavailable: gcc: error", reason="gcc: error")
    assert (
        warn.reason == "gcc: error" and CompilerWarning("no C compiler found").reason == "no C compiler found"
    )
    with pytest.raises(ValueError, match="bad key"):  # caught as the built-in too
        raise ConfigError("bad key")


@pytest.mark.parametrize(
    ("exc", "is_input"),
    [
        (FileNotFoundError(errno.ENOENT, "no such file"), True),
        (IsADirectoryError(errno.EISDIR, "is a folder"), True),
        (NotADirectoryError(errno.ENOTDIR, "not a folder"), True),
        (PermissionError(errno.EACCES, "denied"), True),
        (OSError(errno.ENAMETOOLONG, "name too long"), True),
        (OSError(errno.ELOOP, "too many symbolic links"), True),
        (OSError(errno.EIO, "input/output error"), False),
        (RuntimeError("boom"), False),
        (KeyboardInterrupt(), False),
    ],
)
def test_is_input_error_sorts_file_errors_by_what_they_mean(exc, is_input):
    assert is_input_error(exc) is is_input
