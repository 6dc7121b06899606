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

:func:`compile_cached` goes one step further for Functions that are expensive to *build*
(the simulator's ``mapaccum`` chunk): the library is looked up under a *recipe* key — a
digest of what the Function is made from (the serialised model Functions, the step, the
builder's source) — so a cached library is loaded without building the Function at all.

:func:`compile_source` compiles C written by the caller (a loop around generated code,
loaded with :mod:`ctypes`) under the same kind of recipe key, in the same cache.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from dmeda_ctrl import cache
from dmeda_ctrl.errors import CompilerWarning, ModelError

__all__ = [
    "CompiledFunction",
    "compile_function",
    "compile_cached",
    "compile_source",
    "cache_dir",
    "DEFAULT_FLAGS",
]

_CASADI_VERSION = str(getattr(ca, "__version__", "unknown"))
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
        CompilerWarning(f"{f.name()}: {reason}; running in the CasADi virtual machine (slower)", reason),
        stacklevel=3,
    )
    return CompiledFunction(f, False, False, time.perf_counter() - start)


def _build_library(name: str, code: str, cc: str, flags: tuple[str, ...], target: Path) -> str | None:
    """Compile *code* (C defining *name*) into *target* atomically; returns an error text or None."""
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build_") as tmp:
        src = Path(tmp) / f"{name}.c"
        src.write_text(code, encoding="utf-8")
        lib = Path(tmp) / f"{name}.so"
        cmd = [cc, *flags, "-fPIC", "-shared", str(src), "-o", str(lib), "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"compiler failed ({exc})"
        if proc.returncode != 0:
            said = (proc.stderr or proc.stdout).strip().splitlines()
            first = said[0] if said else f"{cc} exited with status {proc.returncode} and printed nothing"
            return f"compilation failed: {first}"
        os.replace(lib, target)
    if target.parent == cache_dir():
        cache.enforce_size_limit("casadi", keep=[target])
    return None


def _library_path(
    name: str,
    mark: str,
    source: str,
    cc: str,
    flags: tuple[str, ...],
    directory: str | os.PathLike[str] | None,
) -> Path:
    """The cached library of *source* (C code, or a recipe with *mark* ``"r"``) built by *cc*."""
    key = hashlib.sha256("\0".join([source, cc, *flags, _CASADI_VERSION]).encode()).hexdigest()[:24]
    folder = Path(directory) if directory is not None else cache_dir()
    return folder / f"{name}_{mark}{key}.so"


def _code(f: ca.Function) -> str:
    gen = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    gen.add(f)
    return str(gen.dump())


def _load(f_name: str, target: Path, start: float, cached: bool) -> CompiledFunction | None:
    if cached:
        cache.touch(target)  # least-recently-used order of the size cap
    try:
        ext = ca.external(f_name, str(target))
    except RuntimeError:
        return None
    return CompiledFunction(ext, True, cached, time.perf_counter() - start, target)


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
        The Function to call (native when compilation succeeded), whether it is compiled or
        came from the cache, and the seconds it took.
    """
    start = time.perf_counter()
    cc = _compiler()
    if cc is None:
        return _fallback(f, "no C compiler found", start)
    name = f.name()
    code = _code(f)
    target = _library_path(name, "", code, cc, flags, directory)
    cached = target.is_file()
    if not cached:
        error = _build_library(name, code, cc, flags, target)
        if error is not None:
            return _fallback(f, error, start)
    loaded = _load(name, target, start, cached)
    return loaded if loaded is not None else _fallback(f, f"cannot load {target.name}", start)


def compile_cached(
    name: str,
    recipe: str,
    build: Callable[[], ca.Function],
    flags: tuple[str, ...] = DEFAULT_FLAGS,
    directory: str | os.PathLike[str] | None = None,
) -> CompiledFunction:
    """Load the library compiled earlier for *recipe*, or build the Function and compile it.

    Parameters
    ----------
    name : str
        Name of the Function *build* returns (the C symbol).
    recipe : str
        Everything the Function is made from, as text (it is hashed with the compiler, the
        flags and the CasADi version).  Two recipes must be equal only if the Functions are.
    build : callable
        ``build() -> casadi.Function``, called only when no library is cached (or no
        compiler is available: the built Function then runs in the CasADi VM).
    flags : tuple of str
        Compiler flags.
    directory : path-like, optional
        Cache folder; default :func:`cache_dir`.

    Returns
    -------
    CompiledFunction
        The Function to call (native when compilation succeeded), whether it came from the
        cache, and the seconds it took.
    """
    start = time.perf_counter()
    cc = _compiler()
    if cc is None:
        return _fallback(build(), "no C compiler found", start)
    target = _library_path(name, "r", recipe, cc, flags, directory)
    if target.is_file():
        loaded = _load(name, target, start, True)
        if loaded is not None:
            return loaded
    f = build()
    if f.name() != name:
        raise ModelError(f"compile_cached: build() returned {f.name()!r}, expected {name!r}")
    error = _build_library(name, _code(f), cc, flags, target)
    if error is not None:
        return _fallback(f, error, start)
    loaded = _load(name, target, start, False)
    return loaded if loaded is not None else _fallback(f, f"cannot load {target.name}", start)


def compile_source(
    name: str,
    recipe: str,
    make_code: Callable[[], str],
    flags: tuple[str, ...] = DEFAULT_FLAGS,
    directory: str | os.PathLike[str] | None = None,
) -> tuple[Path, bool] | str:
    """The shared library of the C code *make_code* returns, cached under *recipe*.

    Parameters
    ----------
    name : str
        Base name of the library file.
    recipe : str
        Everything the code is made from, as text (hashed with the compiler, the flags and
        the CasADi version); *make_code* is called only when no library is cached.
    make_code : callable
        ``make_code() -> str``: the C source.
    flags : tuple of str
        Compiler flags.
    directory : path-like, optional
        Cache folder; default :func:`cache_dir`.

    Returns
    -------
    (Path, bool) or str
        The library and whether it came from the cache, or why there is none (no
        compiler, a compilation error): the caller falls back on another path.
    """
    cc = _compiler()
    if cc is None:
        return "no C compiler found"
    target = _library_path(name, "c", recipe, cc, flags, directory)
    if target.is_file():
        cache.touch(target)
        return target, True
    error = _build_library(name, make_code(), cc, flags, target)
    return error if error is not None else (target, False)
