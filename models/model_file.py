"""Run a user's model file ``FILE.py:FUNC`` and classify what its function returned.

The one loader behind every ``--model FILE.py:FUNC`` option (``dmeda analyse``, ``fmu
export``, ...): the file is executed as a fresh module, ``FUNC`` is called without
arguments, and its result is either returned as it is (:func:`run_model_file`) or turned
into the keyword arguments of :func:`dmeda_ctrl.fmu.export.export_model`
(:func:`model_arguments`): a model object with ``ode()`` and layouts (a
:class:`~dmeda_ctrl.models.mechanics.MechanicalModel`), an ``ode`` Function, a dict of
:data:`MODEL_KEYS` or a tuple ``(ode, states, inputs, parameters[, outputs])``.

Every failure — a malformed reference, an unreadable file, a missing function, a file or a
function that raises *or calls* ``sys.exit`` (a model file that exits is a failed model
file, not a request to stop the toolbox) — raises the caller's error class (default
:class:`~dmeda_ctrl.errors.ModelError`) with one line naming the file and the problem.
"""

from __future__ import annotations

import difflib
import inspect
import re
import sys
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import casadi as ca

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.io import read_text_file

__all__ = ["MODEL_KEYS", "run_model_file", "model_arguments", "load_model_arguments", "identifier_from"]

#: Keys a model file's function may return in a dict (the keyword arguments of export_model).
MODEL_KEYS = (
    "ode",
    "states",
    "inputs",
    "parameters",
    "outputs",
    "start",
    "units",
    "step",
    "identifier",
    "description",
    "start_time",
    "stop_time",
)


def identifier_from(path: Any) -> str:
    """A C/Python identifier from a file name (``my-model.py`` -> ``my_model``).

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    str
        Valid as a C and a Python identifier.
    """
    stem = re.sub(r"\W", "_", Path(path).stem, flags=re.ASCII) or "model"
    return stem if not stem[0].isdigit() else f"m_{stem}"


def _failure(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}"


def _execute(module: types.ModuleType, source: str, path: Path, func: str, error: type[Exception]) -> Any:
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)
    except (Exception, SystemExit) as exc:
        raise error(f"--model {path.name}: running the file failed: {_failure(exc)}") from exc
    fn = getattr(module, func, None)
    if not callable(fn):
        names = [
            n for n, v in vars(module).items() if inspect.isfunction(v) and v.__module__ == module.__name__
        ]
        close = difflib.get_close_matches(func, names, n=1)
        hint = (
            f"; did you mean {close[0]!r}?"
            if close
            else (f"; functions: {', '.join(names)}" if names else "")
        )
        raise error(f"--model {path.name}: no function {func!r}{hint}")
    try:
        return fn()
    except (Exception, SystemExit) as exc:
        raise error(f"--model {path.name}:{func}() failed: {_failure(exc)}") from exc


def run_model_file(reference: str, error: type[Exception] = ModelError) -> tuple[Any, str]:
    """Run ``FILE.py:FUNC`` and return what ``FUNC()`` returned, unchanged.

    Parameters
    ----------
    reference : str
        ``path/to/file.py:function``; the function takes no arguments.
    error : type of Exception
        Raised (one line) on any failure.

    Returns
    -------
    (object, str)
        The value and ``"--model FILE.py:FUNC()"`` for messages about it.

    Raises
    ------
    error
        Malformed reference, unreadable file, missing function, the file or the function
        raised or called ``sys.exit``.
    """
    path_text, sep, func = str(reference).rpartition(":")
    if not sep or not path_text or not func.isidentifier():
        raise error(f"--model must be FILE.py:FUNC, got {reference!r}")
    path = Path(path_text)
    if path.suffix != ".py":
        raise error(f"--model file must be a .py file, got {path.name!r}")
    source = read_text_file(path, "--model file", error=error)
    module = types.ModuleType(f"dmeda_user_model_{identifier_from(path)}")
    module.__file__ = str(path)
    previous = sys.modules.get(module.__name__)
    sys.modules[module.__name__] = module  # while it runs (dataclasses, pickling look it up)
    try:
        value = _execute(module, source, path, func, error)
    finally:
        if previous is None:
            sys.modules.pop(module.__name__, None)
        else:
            sys.modules[module.__name__] = previous
    return value, f"--model {path.name}:{func}()"


def model_arguments(value: Any, where: str, error: type[Exception] = ModelError) -> dict[str, Any]:
    """export_model keyword arguments from what a model file's function returned.

    Parameters
    ----------
    value : object
        A model with ``ode()`` (or a ``LagrangianSystem``, derived here), an ``ode``
        Function, a dict of :data:`MODEL_KEYS` or ``(ode, states, inputs, parameters[, outputs])``.
    where : str
        The source, for messages.
    error : type of Exception
        Raised on a value of the wrong type or shape.

    Returns
    -------
    dict
        With key ``"ode"`` and any of the other :data:`MODEL_KEYS`.
    """
    if isinstance(value, Mapping):
        for key in value:
            if key not in MODEL_KEYS:
                close = difflib.get_close_matches(str(key), MODEL_KEYS, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else f"; valid: {', '.join(MODEL_KEYS)}"
                raise error(f"{where} returned an unknown key {key!r}{hint}")
        if "ode" not in value:
            raise error(f"{where} returned a dict without 'ode'")
        return dict(value)
    if isinstance(value, (tuple, list)):
        if not 4 <= len(value) <= 5:
            raise error(
                f"{where} must return (ode, states, inputs, parameters[, outputs]), got {len(value)} items"
            )
        return dict(zip(("ode", "states", "inputs", "parameters", "outputs"), value))
    if isinstance(value, ca.Function) or callable(getattr(value, "ode", None)):
        return {"ode": value}
    if callable(getattr(value, "derive", None)):  # a LagrangianSystem: its derived equations
        try:
            return {"ode": value.derive()}
        except (ModelError, RuntimeError, ValueError, TypeError) as exc:
            raise error(f"{where}: deriving the equations failed: {exc}") from exc
    raise error(
        f"{where} must return a model with ode() and layouts, an ode Function, a dict of "
        f"export_model arguments or (ode, states, inputs, parameters[, outputs]); got {type(value).__name__}"
    )


def load_model_arguments(reference: str, error: type[Exception] = ModelError) -> dict[str, Any]:
    """:func:`run_model_file` then :func:`model_arguments` (a model, not a closed loop).

    Parameters
    ----------
    reference : str
        ``FILE.py:FUNC``.
    error : type of Exception
        Raised on any failure.

    Returns
    -------
    dict
        Keyword arguments for :func:`~dmeda_ctrl.fmu.export.export_model` (``ode`` included).
    """
    value, where = run_model_file(reference, error)
    return model_arguments(value, where, error)
