"""Lazy public names for packages: submodules are imported on first attribute access.

Keeps ``import dmeda_ctrl.models`` (and friends) cheap — CasADi, numba and python-control
load only when a name that needs them is used.  :func:`moved_names` keeps the old import
path of a name that moved to another module working for one release, with a
:class:`DeprecationWarning` naming the new one.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports", "moved_names"]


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


def moved_names(module: str, targets: Mapping[str, str]) -> Callable[[str], Any]:
    """``__getattr__`` for *module*, whose names in *targets* moved to other modules.

    Parameters
    ----------
    module : str
        The old module's ``__name__``.
    targets : mapping
        Moved name -> the dotted name of the module that defines it now.

    Returns
    -------
    callable
        ``__getattr__`` to assign at module level: a moved name is looked up in its new
        module (imported then, so the old module need not import it) after a
        :class:`DeprecationWarning` naming the new import path; other names raise
        :class:`AttributeError`.
    """
    targets = dict(targets)

    def __getattr__(name: str) -> Any:
        new = targets.get(name)
        if new is None:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warnings.warn(
            f"{module}.{name} moved to {new}.{name}; import it from there "
            f"(the old path is removed in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(new), name)

    return __getattr__
