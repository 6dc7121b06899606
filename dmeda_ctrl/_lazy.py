"""Lazy public names for packages: submodules are imported on first attribute access.

Keeps ``import dmeda_ctrl.models`` (and friends) cheap — CasADi, numba and python-control
load only when a name that needs them is used.  :func:`moved_names` keeps the old import
path of a name that moved to another module working for one release, with a
:class:`DeprecationWarning` naming the new one; :class:`MovedModuleFinder` (installed on
import) does the same for the renamed modules of :data:`MOVED_MODULES`.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["lazy_exports", "moved_names", "MovedModuleFinder", "MOVED_MODULES"]

#: Renamed modules, old dotted name -> new: the old name is a one-release redirect
#: (:class:`MovedModuleFinder`, listed under "Deprecated" in CHANGELOG.md) and has no file.
#: They were named like the function they hold, so that function could not be a lazy export
#: of its package.
MOVED_MODULES: dict[str, str] = {
    "dmeda_ctrl.models.closed_loop": "dmeda_ctrl.models.tracking_loop",
    "dmeda_ctrl.models.simulate": "dmeda_ctrl.models.simulation",
    "dmeda_ctrl.analysis.stability": "dmeda_ctrl.analysis.stability_analysis",
    "dmeda_ctrl.layout": "dmeda_ctrl.layouts",
    "dmeda_ctrl.termination": "dmeda_ctrl.terminations",
}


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


class MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Import hook: an old name of :data:`MOVED_MODULES` imports its new module, with a warning.

    Last on ``sys.meta_path`` (from the first ``import dmeda_ctrl``), so it is asked only for
    names no file provides.  Importing an old name warns with a :class:`DeprecationWarning`
    naming the new import path (attributed to the importing line, not to the import
    machinery) and puts the new module in ``sys.modules`` under the old name too: the old path
    yields the very same objects, public and private.  No file stays at the old path, so the
    package's lazy export of the function (``dmeda_ctrl.models.simulate``) is shadowed only in
    a process that imports the old path (the import binds the module there, as before).
    """

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        """A spec for an old name of :data:`MOVED_MODULES`, None for any other.

        Parameters
        ----------
        fullname : str
            The dotted name being imported.
        path, target
            Unused (the meta path finder protocol).

        Returns
        -------
        importlib.machinery.ModuleSpec or None
            Loaded by this finder; None lets the import fail as usual.
        """
        if fullname not in MOVED_MODULES:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def exec_module(self, module: types.ModuleType) -> None:
        """Warn, then make ``sys.modules[old]`` the new module (the import returns that).

        Parameters
        ----------
        module : module
            The placeholder the import machinery made for the old name.
        """
        old = module.__name__
        new = MOVED_MODULES[old]
        warnings.warn(  # stacklevel 2: ``warnings`` skips importlib's frames by itself
            f"module {old} was renamed {new}; import from there (the old path is removed in the next release)",
            DeprecationWarning,
            stacklevel=2,
        )
        sys.modules[old] = importlib.import_module(new)


if not any(isinstance(finder, MovedModuleFinder) for finder in sys.meta_path):
    sys.meta_path.append(MovedModuleFinder())
