"""JSON output: strict JSON with an explicit infinity convention, schema version, package versions.

JSON has no NaN or infinity.  Convention of the toolbox: ``+inf`` and ``-inf`` become the
strings ``"inf"`` and ``"-inf"`` (an infinite gain margin stays distinguishable from an
undefined one), NaN (undefined, not computed) becomes ``null``.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
from typing import Any

import numpy as np

from .._version import __version__

__all__ = ["JSON_SCHEMA", "versions", "to_jsonable", "dumps_json"]

#: Version of the layout of the JSON objects the toolbox prints and writes.
JSON_SCHEMA = 1


def _installed_version(dist: str) -> str | None:
    """Version of the installed distribution *dist* (``None``: not installed).

    A module already imported tells its own ``__version__``; otherwise the first
    ``<dist>-<version>.dist-info`` folder on :data:`sys.path` (the one an import would use);
    :mod:`importlib.metadata` (slow to import) only when neither answers."""
    version = getattr(sys.modules.get(dist), "__version__", None)
    if isinstance(version, str):
        return version
    pattern = re.compile(rf"{re.escape(dist)}-([^-]+)\.dist-info", re.IGNORECASE)
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in names:
            match = pattern.fullmatch(name)
            if match:
                return match.group(1)
    import importlib.metadata

    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def versions() -> dict[str, str | None]:
    """Versions of dmeda_ctrl and of the packages its numbers depend on.

    Returns
    -------
    dict
        ``{"dmeda_ctrl", "casadi", "control", "fmpy", "numpy", "scipy", "python"}`` to version
        strings (``None`` for a package that is not installed).
    """
    import platform

    out: dict[str, str | None] = {"dmeda_ctrl": __version__}
    for dist in ("casadi", "control", "fmpy", "numpy", "scipy"):
        out[dist] = _installed_version(dist)
    out["python"] = platform.python_version()
    return out


def _float(value: float) -> float | str | None:
    if math.isfinite(value):
        return value
    if math.isnan(value):
        return None
    return "inf" if value > 0 else "-inf"


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples, paths and dataclass-likes to JSON types.

    Non-finite floats follow the module's convention: ``+inf``/``-inf`` become the strings
    ``"inf"``/``"-inf"``, NaN becomes ``None`` (JSON ``null``).

    Parameters
    ----------
    obj : object
        Value to convert (objects with ``to_dict()`` are converted through it).

    Returns
    -------
    object
        Built of dict, list, str, int, float, bool and None only.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(float(obj))
    if isinstance(obj, complex):
        return [_float(obj.real), _float(obj.imag)]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if hasattr(obj, "to_dict"):
        return to_jsonable(obj.to_dict())
    return obj


def dumps_json(obj: Any, indent: int | None = None) -> str:
    """Serialise *obj* (after :func:`to_jsonable`) as strict JSON text.

    Parameters
    ----------
    obj : object
        Value to serialise.
    indent : int, optional
        Indentation (default: one line).

    Returns
    -------
    str
        Strict JSON (no ``NaN``/``Infinity`` tokens): NaN is written as ``null``, infinities as ``"inf"``/``"-inf"``.
    """
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)
