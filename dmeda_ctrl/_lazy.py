"""Lazy public names for packages: submodules are imported on first attribute access.

Keeps ``import dmeda_ctrl.models`` (and friends) cheap — CasADi, numba and python-control
load only when a name that needs them is used.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, owners: Mapping[str, str]
) -> tuple[list[str], Callable[[str], Any], Callable[[], list[str]]]:
    """``(__all__, __getattr__, __dir__)`` for *package* whose names live in submodules.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    owners : mapping
        Public name -> submodule (relative to *package*) that defines it.

    Returns
    -------
    tuple
        ``(__all__, __getattr__, __dir__)`` to assign at module level; ``__getattr__``
        imports the owning submodule on first access and caches the value on the package.
    """
    owners = dict(owners)

    def __getattr__(name: str) -> Any:
        module = owners.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)  # later look-ups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(owners))

    return sorted(owners), __getattr__, __dir__
