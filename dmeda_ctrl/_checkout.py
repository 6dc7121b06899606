"""Run from a source checkout: map ``dmeda_ctrl.models|planners|analysis`` to the sibling folders.

The repository keeps the subpackages ``models/``, ``planners/`` and ``analysis/`` at its top
level; the build (``[tool.setuptools.package-dir]`` in ``pyproject.toml``) installs them as
``dmeda_ctrl.models`` … .  In a checkout, the current folder on ``sys.path`` (``python -m
dmeda_ctrl`` from the repository root) makes Python import the partial ``./dmeda_ctrl``
folder — before any installed copy — where those subpackages do not exist.  When
:func:`install` detects that layout it puts a finder first on ``sys.meta_path`` that resolves
exactly these three names to the checkout's folders, the same mapping as the build's; an
installed package (which has ``dmeda_ctrl/models``) is left untouched.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

__all__ = ["SUBPACKAGES", "checkout_root", "install"]

#: Subpackages that live beside ``dmeda_ctrl/`` in a checkout (as in pyproject's package-dir).
SUBPACKAGES: tuple[str, ...] = ("models", "planners", "analysis")


def checkout_root(package_dir: str | Path) -> Path | None:
    """The repository root if *package_dir* is ``dmeda_ctrl/`` of a source checkout.

    Parameters
    ----------
    package_dir : path-like
        Folder of the ``dmeda_ctrl`` package being imported.

    Returns
    -------
    Path or None
        The checkout root (it has ``pyproject.toml`` and the three subpackage folders, and
        ``dmeda_ctrl/`` itself has none of them), else None.
    """
    here = Path(package_dir).resolve()
    root = here.parent
    if any((here / name).exists() for name in SUBPACKAGES):
        return None  # an installed (or otherwise complete) package
    if not (root / "pyproject.toml").is_file():
        return None
    if all((root / name / "__init__.py").is_file() for name in SUBPACKAGES):
        return root
    return None


class _CheckoutFinder(importlib.abc.MetaPathFinder):
    """Finds ``dmeda_ctrl.<sub>`` in ``<root>/<sub>`` for the subpackages of :data:`SUBPACKAGES`."""

    def __init__(self, folders: Mapping[str, Path]) -> None:
        self.folders = dict(folders)

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        folder = self.folders.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(
            fullname, folder / "__init__.py", submodule_search_locations=[str(folder)]
        )


def install(package: str, package_dir: str | Path) -> Path | None:
    """Map the subpackages of *package* to a checkout's folders when run from a checkout.

    Parameters
    ----------
    package : str
        The package name (``"dmeda_ctrl"``).
    package_dir : path-like
        Its folder (``Path(__file__).parent`` of its ``__init__``).

    Returns
    -------
    Path or None
        The checkout root if the finder was installed (or already was), else None.
    """
    root = checkout_root(package_dir)
    if root is None:
        return None
    folders = {f"{package}.{name}": root / name for name in SUBPACKAGES}
    if not any(getattr(finder, "folders", None) == folders for finder in sys.meta_path):
        sys.meta_path.insert(0, _CheckoutFinder(folders))
    return root
