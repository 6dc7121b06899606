"""Optional dependencies ("extras") and the one-line error when one is missing.

``pip install dmeda-ctrl`` installs what the models, the analysis and the FMU tools need.
The rest comes with extras (``pyproject.toml``):

``planners``
    numba — the compiled ant walks, A* and path post-processing of :mod:`dmeda_ctrl.planners`
    (and so ``dmeda plan`` and ``dmeda demo``);
``bench``
    pycma and tqdm — the CMA-ES anchor of :mod:`dmeda_ctrl.optim` and the progress bars of
    ``dmeda bench`` (without tqdm the runs are the same, without bars);
``dask``
    dask.distributed — ``dmeda bench --executor dask``;
``all``
    every extra above.

An import site of an optional dependency catches :class:`ModuleNotFoundError` and raises
:func:`missing_extra`'s error, which names the extra to install.
"""

from __future__ import annotations

from .errors import DmedaError

__all__ = ["EXTRAS", "MissingExtraError", "missing_extra"]

#: Extra -> the distributions it adds (as declared in pyproject.toml).
EXTRAS: dict[str, tuple[str, ...]] = {
    "planners": ("numba",),
    "bench": ("cma", "tqdm"),
    "dask": ("dask", "distributed"),
}


class MissingExtraError(DmedaError, ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


def missing_extra(exc: ModuleNotFoundError, extra: str, purpose: str = "") -> MissingExtraError:
    """The error to raise when an import of an optional dependency failed.

    Parameters
    ----------
    exc : ModuleNotFoundError
        The failed import (its ``name`` is the missing module).
    extra : str
        The extra that installs it (a key of :data:`EXTRAS`).
    purpose : str
        What needs it, e.g. ``"the planners"`` (default: the extra's name).

    Returns
    -------
    MissingExtraError
        ``"<module> is not installed (needed by <purpose>): pip install 'dmeda-ctrl[<extra>]'"``;
        raise it ``from None``.
    """
    if extra not in EXTRAS:
        raise KeyError(f"unknown extra {extra!r}; known: {', '.join(EXTRAS)}")
    module = exc.name or "a dependency"
    what = purpose or f"dmeda_ctrl's {extra} features"
    err = MissingExtraError(
        f"{module} is not installed (needed by {what}): pip install 'dmeda-ctrl[{extra}]'"
    )
    err.name = exc.name
    return err
