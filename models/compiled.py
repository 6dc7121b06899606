"""Compile a CasADi Function to C and load it back, with an on-disk cache.

:func:`compile_function` generates C code for a Function (``casadi.CodeGenerator``),
compiles it with the system C compiler into a shared library stored in a user cache folder
keyed by the SHA-256 of the code, the compiler and the flags, and loads it with
``casadi.external``.  A second call with the same Function (same code) loads the cached
library without compiling.  Concurrent writers are safe: each compiles into a private
temporary file and renames it onto the cache entry (atomic on POSIX).  Without a C compiler
(or if compilation fails) the original Function is returned — it runs in CasADi's virtual
machine, slower but identical — and a :class:`RuntimeWarning` says so.

Cache folder: the ``casadi`` folder of the toolbox's user cache (:mod:`dmeda_ctrl.cache`:
``$DMEDA_CACHE_DIR/casadi``, else ``$XDG_CACHE_HOME/dmeda_ctrl/casadi``, default
``~/.cache/dmeda_ctrl/casadi``), capped at ``$DMEDA_CACHE_MAX_BYTES`` with least-recently-used
eviction; ``dmeda cache info|clear`` shows and empties it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from dmeda_ctrl import cache

__all__ = ["CompiledFunction", "compile_function", "cache_dir", "DEFAULT_FLAGS"]

#: Default compiler flags.
DEFAULT_FLAGS = ("-O2",)


@dataclass(frozen=True)
class CompiledFunction:
    """Result of :func:`compile_function`.

    Attributes
    ----------
    function : casadi.Function
        The loaded external Function (or the original one when not compiled).
    compiled : bool
        True if native code is used.
    cached : bool
        True if the library came from the cache (no compilation in this call).
    seconds : float
        Wall time of code generation + compilation + loading.
    path : Path or None
        The shared library.
    """

    function: ca.Function
    compiled: bool
    cached: bool
    seconds: float
    path: Path | None = None


def cache_dir() -> Path:
    """The folder holding compiled libraries (created if needed).

    Returns
    -------
    Path
        ``dmeda_ctrl.cache.cache_dir("casadi")``.
    """
    return cache.cache_dir("casadi")


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _fallback(f: ca.Function, reason: str, start: float) -> CompiledFunction:
    warnings.warn(
        f"{f.name()}: {reason}; running in the CasADi virtual machine (slower)", RuntimeWarning, stacklevel=3
    )
    return CompiledFunction(f, False, False, time.perf_counter() - start)


def compile_function(
    f: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS, directory: str | os.PathLike[str] | None = None
) -> CompiledFunction:
    """Compile *f* to native code (cached) and load it.

    Parameters
    ----------
    f : casadi.Function
        Function to compile (its name becomes the C symbol).
    flags : tuple of str
        Compiler flags (part of the cache key).
    directory : path-like, optional
        Cache folder; default :func:`cache_dir`.

    Returns
    -------
    CompiledFunction
    """
    start = time.perf_counter()
    cc = _compiler()
    if cc is None:
        return _fallback(f, "no C compiler found", start)
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(f)
    code = gen.dump()
    key = hashlib.sha256("\0".join([code, cc, *flags, ca.__version__]).encode()).hexdigest()[:24]
    folder = Path(directory) if directory is not None else cache_dir()
    target = folder / f"{name}_{key}.so"
    cached = target.is_file()
    if not cached:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder, prefix=".build_") as tmp:
            src = Path(tmp) / f"{name}.c"
            src.write_text(code, encoding="utf-8")
            lib = Path(tmp) / f"{name}.so"
            cmd = [cc, *flags, "-fPIC", "-shared", str(src), "-o", str(lib), "-lm"]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
            except (OSError, subprocess.TimeoutExpired) as exc:
                return _fallback(f, f"compiler failed ({exc})", start)
            if proc.returncode != 0:
                first = (proc.stderr.strip().splitlines() or ["?"])[0]
                return _fallback(f, f"compilation failed: {first}", start)
            os.replace(lib, target)
        if directory is None:
            cache.enforce_size_limit("casadi", keep=[target])
    else:
        cache.touch(target)  # least-recently-used order of the size cap
    try:
        ext = ca.external(name, str(target))
    except RuntimeError as exc:
        return _fallback(f, f"cannot load {target.name} ({exc})", start)
    return CompiledFunction(ext, True, cached, time.perf_counter() - start, target)
