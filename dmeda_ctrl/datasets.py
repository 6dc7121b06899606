"""Where third-party benchmark data lives (never shipped in the package).

:func:`data_dir` is ``$DMEDA_DATA`` when that variable is set, else the development
default ``../shared/benchmarks`` beside a source checkout (the folder that holds
``pyproject.toml``).  :func:`movingai_dir` is its ``movingai`` sub-folder (the Moving AI
grid benchmarks, ``movingai/single-agent/dao/*.map`` …).  Neither function checks that the
folder exists: callers decide whether missing data skips a benchmark (and say so) or is
an error.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DATA_ENV", "data_dir", "movingai_dir", "movingai_map"]

#: Environment variable naming the benchmark data folder.
DATA_ENV = "DMEDA_DATA"


def _checkout_root() -> Path | None:
    """The source checkout holding this package (``None`` for an installed copy)."""
    here = Path(__file__).resolve().parent
    root = here.parent
    return root if (root / "pyproject.toml").is_file() else None


def data_dir() -> Path | None:
    """The benchmark data folder: ``$DMEDA_DATA``, else ``../shared/benchmarks`` of a checkout.

    Returns
    -------
    pathlib.Path or None
        The folder (possibly absent on disk), ``None`` when neither is defined (an
        installed copy without ``DMEDA_DATA``).
    """
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser()
    root = _checkout_root()
    return None if root is None else root.parent / "shared" / "benchmarks"


def movingai_dir() -> Path | None:
    """The Moving AI benchmark folder, ``data_dir()/movingai``.

    Returns
    -------
    pathlib.Path or None
        The folder (possibly absent on disk), ``None`` when :func:`data_dir` is ``None``.
    """
    base = data_dir()
    return None if base is None else base / "movingai"


def movingai_map(name: str, collection: str = "single-agent/dao") -> tuple[Path | None, str]:
    """Path of the Moving AI map *name* and, when it is missing, why.

    Parameters
    ----------
    name : str
        Map name without ``.map`` (e.g. ``arena``).
    collection : str
        Sub-folder of :func:`movingai_dir`.

    Returns
    -------
    tuple
        ``(path, "")`` when the file exists, else ``(None, reason)`` with a reason naming
        the folder searched and the :data:`DATA_ENV` variable.
    """
    base = movingai_dir()
    if base is None:
        return None, f"no benchmark data folder: set {DATA_ENV} (installed copy, no ../shared)"
    path = base / collection / f"{name}.map"
    if not path.is_file():
        return None, f"{path} not found (set {DATA_ENV} to the folder holding movingai/)"
    return path, ""
