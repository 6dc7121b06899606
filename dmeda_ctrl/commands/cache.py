"""``dmeda cache info|clear``: the toolbox's user cache folder (:mod:`dmeda_ctrl.cache`).

Examples::

    dmeda cache info                 # root, files and size per kind (casadi, numba, reference-fmus,
                                     # fmu-helpers)
    dmeda cache info --json
    dmeda cache clear                # delete every cached file the toolbox wrote
    dmeda cache clear --kind casadi  # only the compiled CasADi libraries
"""

from __future__ import annotations

import argparse

from ..cache import CACHE_KINDS
from ..cli import emit
from ..errors import ConfigError

HELP = "show or clear the user cache (compiled CasADi libraries, numba kernels, reference FMUs)"

__all__ = ["HELP", "add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda cache``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument(
        "action",
        choices=("info", "clear"),
        help="info: where the cache is and how big; clear: delete what the toolbox cached",
    )
    parser.add_argument(
        "--kind",
        action="append",
        choices=CACHE_KINDS,
        default=None,
        help=f"with clear: only this kind (repeatable; default all of {', '.join(CACHE_KINDS)})",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{n} B"  # pragma: no cover - the loop always returns


def run(args: argparse.Namespace) -> int:
    """Report or clear the cache.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (``action``, ``kind``, ``json``).

    Returns
    -------
    int
        Exit status 0.
    """
    from ..cache import cache_info, clear_cache

    if args.action == "info":
        if args.kind:
            raise ConfigError("--kind is an option of 'dmeda cache clear'")
        info = cache_info()

        def text() -> str:
            lines = [f"cache root: {info.root} ({_size(info.bytes)})"]
            for e in info.entries:
                cap = f", cap {_size(e.max_bytes)}" if e.max_bytes is not None else ""
                lines.append(f"  {e.kind:<15} {e.files:6d} files {_size(e.bytes):>10}{cap}   {e.path}")
            lines.append(f"NUMBA_CACHE_DIR: {info.numba_cache_dir or '(unset)'}")
            return "\n".join(lines)

        emit(args, info.to_dict(), text)
        return 0
    res = clear_cache(args.kind)
    emit(
        args,
        res.to_dict(),
        lambda: f"removed {res.files} files ({_size(res.bytes)}) of {', '.join(res.kinds)} from {res.root}",
    )
    return 0
