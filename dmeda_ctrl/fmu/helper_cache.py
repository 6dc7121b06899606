"""On-disk cache of the co-simulation's compiled C helpers (the stepping loop, the CSV formatter).

:func:`dmeda_ctrl.fmu.build.helper_library` compiles ``c/<source>`` with its generated headers
into a shared library and loads it with :mod:`ctypes`.  Compiled once, the library is kept in
the ``fmu-helpers`` folder of the toolbox's user cache (:func:`dmeda_ctrl.cache.cache_dir`:
``$DMEDA_CACHE_DIR/fmu-helpers``, else ``$XDG_CACHE_HOME/dmeda_ctrl/fmu-helpers``, default
``~/.cache/dmeda_ctrl/fmu-helpers``), so the next process loads it without running the
compiler.

The entry is ``<stem>_<24 hex digits>.so``, the digits a SHA-256 of everything the library is
made of: the source's name and text (and of any ``c/`` file it includes by quotes, and so on), every
generated header's name and text, the compiler's path and its ``--version`` output, the
flags and the platform (operating system, machine, pointer size).  The package version is
not part of the key: the sources are.

Concurrent builders are safe: each compiles in a private ``.build_*`` folder inside the cache
folder and renames the library onto the entry (:func:`os.replace`, atomic), so no process
ever loads a half-written file (the library is flushed to disk before it is renamed); two
builders of one entry both end with a valid library.  An entry that cannot be loaded
(corrupt) is rebuilt over, and so is an ELF file shorter than its headers say (truncated: the
loader would map it and the process die of SIGBUS, so it is not loaded).  Only the toolbox's own
names are ever replaced or removed (``dmeda cache clear --kind fmu-helpers``).  The folder is
capped at ``$DMEDA_CACHE_MAX_BYTES`` (:func:`dmeda_ctrl.cache.enforce_size_limit`, like the
CasADi libraries): a new entry evicts the least recently used ones beyond it (a load marks an
entry used); an invalid cap is an error (:class:`~dmeda_ctrl.errors.ConfigError`), not a reason
to compile elsewhere.

``DMEDA_FMU_HELPER_CACHE=0`` switches the cache off; then, as when the cache folder cannot be
created or written (a read-only home, a bad ``$DMEDA_CACHE_DIR``) or a library just built
there cannot be loaded from it (a folder on a ``noexec`` mount), the library is compiled
into a temporary folder removed when the process exits (a debug-level log record says why).
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import hashlib
import logging
import os
import platform
import re
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dmeda_ctrl import cache
from dmeda_ctrl.errors import ConfigError

__all__ = [
    "CACHE_KIND",
    "SWITCH",
    "FLAGS",
    "STRICT_C",
    "cache_enabled",
    "compiler_identity",
    "entry_name",
    "first_error",
    "load_helper",
]

#: The folder of the user cache the helpers live in (:data:`dmeda_ctrl.cache.CACHE_KINDS`).
CACHE_KIND = "fmu-helpers"
#: Environment variable that switches the cache off when ``0``.
SWITCH = "DMEDA_FMU_HELPER_CACHE"
#: What GCC 14 and Clang 16 refuse in old C by default, refused with any compiler: a helper or
#: an FMU that builds here builds with them too (older compilers only warn, and a helper a
#: newer compiler could not build would fall back to Python).
STRICT_C: tuple[str, ...] = (
    "-Werror=implicit-function-declaration",
    "-Werror=implicit-int",
    "-Werror=int-conversion",
    "-Werror=incompatible-pointer-types",
)
#: Compiler flags of every helper (part of the key).
FLAGS: tuple[str, ...] = ("-shared", "-fPIC", "-O2", "-pthread", *STRICT_C)

_C_DIR = Path(__file__).with_name("c")
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)
_LOG = logging.getLogger(__name__)


def cache_enabled() -> bool:
    """Whether compiled helpers are cached on disk (``$DMEDA_FMU_HELPER_CACHE`` is not ``0``).

    Returns
    -------
    bool
        False when the variable is ``0`` (compile into a temporary folder, as without a cache).
    """
    return os.environ.get(SWITCH, "1").strip() != "0"


@functools.cache
def compiler_identity(cc: str) -> str:
    """The compiler's resolved path and its ``--version`` output (once per process and path).

    Parameters
    ----------
    cc : str
        The compiler as found (:func:`dmeda_ctrl.fmu.build.find_compiler`).

    Returns
    -------
    str
        Text that changes when the compiler does (an unrunnable compiler gives its error, the
        build then reports it).
    """
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
        said = f"{proc.returncode}\n{proc.stdout}{proc.stderr}"
    except (OSError, subprocess.SubprocessError) as exc:
        said = f"not runnable: {exc}"
    return f"{os.path.realpath(cc)}\n{said}"


def _included(text: str, headers: Mapping[str, str]) -> dict[str, str]:
    """Name -> text of the ``c/`` files *text* includes by quotes, and of those they include."""
    found: dict[str, str] = {}
    todo = _INCLUDE.findall(text)
    while todo:
        name = todo.pop()
        if name in found or name in headers:
            continue
        beside = _C_DIR / name  # a quoted include found beside the source
        found[name] = beside.read_text(encoding="utf-8") if beside.is_file() else ""
        todo += _INCLUDE.findall(found[name])
    return found


#: Variables that change what the compiler reads (its header, program and library search
#: paths, GCC's and Clang's alike): a library built under other values is another entry.
_COMPILER_ENVIRONMENT = ("CPATH", "C_INCLUDE_PATH", "COMPILER_PATH", "GCC_EXEC_PREFIX", "LIBRARY_PATH")


def _key(cc: str, source: str, text: str, headers: Mapping[str, str]) -> str:
    parts = [source, text]
    included = _included(text, headers)
    for name in sorted(included):
        parts += [name, included[name]]
    for name in sorted(headers):
        parts += [name, headers[name]]
    parts += [compiler_identity(cc), *FLAGS]
    parts += [f"{name}={os.environ.get(name, '')}" for name in _COMPILER_ENVIRONMENT]
    parts += [sys.platform, platform.machine(), str(struct.calcsize("P"))]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:24]


def entry_name(cc: str, source: str, headers: Mapping[str, str] | None = None) -> str:
    """The cache entry's file name of helper *source* built by *cc* with *headers*.

    Parameters
    ----------
    cc : str
        The compiler.
    source : str
        File name in the package's ``c/`` folder.
    headers : mapping, optional
        File name -> text of the generated headers.

    Returns
    -------
    str
        ``<stem>_<24 hex digits>.so``.
    """
    text = (_C_DIR / source).read_text(encoding="utf-8")
    return f"{Path(source).stem}_{_key(cc, source, text, headers or {})}.so"


def _compile(
    cc: str, source: str, what: str, folder: Path, out: Path, headers: Mapping[str, str]
) -> str | None:
    """Write *headers* into *folder* and compile ``c/<source>`` into *out*; the failure's reason."""
    for name, text in headers.items():
        (folder / name).write_text(text)
    include: Sequence[str] = ["-I", str(folder)] if headers else []
    cmd = [cc, *FLAGS, *include, str(_C_DIR / source), "-o", str(out)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"the C compiler could not be run ({exc})"
    if proc.returncode != 0:
        said = f"{proc.stderr}\n{proc.stdout}".replace(f"{folder}{os.sep}", "")  # headers by name alone
        first = first_error(said) or f"it printed nothing (exit {proc.returncode})"
        return f"compiling {what} failed: {first[:200]}"
    return None


def first_error(said: str) -> str:
    """The compiler's first error line, on one line ('' when it printed nothing).

    For a failed link, the linker's own message before collect2's summary ("ld returned 1 exit
    status" says nothing of the cause); with no line naming an error, the first line printed (cut at 300 characters).

    Parameters
    ----------
    said : str
        What the compiler printed (standard error, then output).

    Returns
    -------
    str
        One line, stripped.
    """
    lines = [ln.strip() for ln in said.splitlines() if ln.strip()]
    for k, line in enumerate(lines):
        if "error" in line:
            if line.startswith("collect2:") and k > 0:
                return f"{lines[k - 1]} ({line})"
            return line
    return lines[0][:300] if lines else ""


def _temporary(cc: str, source: str, what: str, headers: Mapping[str, str]) -> Any:
    """Compile into a temporary folder removed at exit (no cache), load; the library or why not."""
    try:
        folder = Path(tempfile.mkdtemp(prefix=f"dmeda_{Path(source).stem}_"))
    except OSError as exc:  # a full or unwritable temp folder: the caller's Python fallback runs
        return f"compiling {what} failed: no temporary folder ({exc})"
    atexit.register(shutil.rmtree, folder, True)
    out = folder / f"{Path(source).stem}.so"
    try:
        error = _compile(cc, source, what, folder, out, headers)
    except OSError as exc:  # a header could not be written
        return f"compiling {what} failed: {exc}"
    return error if error is not None else _load(out, what)


def _load(path: Path, what: str) -> Any:
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        return f"loading {what} failed: {exc}"


def _flush(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _truncated(path: Path) -> bool:
    """Whether *path* is an ELF file shorter than its headers say (other formats: False).

    The dynamic loader maps such a file and faults (SIGBUS) reading the part that is missing,
    where a corrupt header only fails the load.
    """
    try:
        with open(path, "rb") as f:
            data = f.read(1 << 16)
            size = os.fstat(f.fileno()).st_size
    except OSError:
        return False  # the load says why
    if data[:4] != b"\x7fELF" or len(data) < 6:
        return False
    wide, order = data[4] == 2, "<" if data[5] == 1 else ">"
    head = order + ("16xHHIQQQIHHHHHH" if wide else "16xHHIIIIIHHHHHH")
    if len(data) < struct.calcsize(head):
        return True
    _, _, _, _, phoff, shoff, _, _, phsize, phnum, shsize, shnum, _ = struct.unpack_from(head, data)
    end = max(phoff + phsize * phnum, shoff + shsize * shnum)
    if phoff + phsize * phnum > len(data):
        return end > size  # program headers beyond what was read: a loader's file, not ours
    entry = order + ("4xIQ16xQ" if wide else "II8xI")  # p_offset and p_filesz of each header
    try:
        for k in range(phnum):
            offset, filesz = struct.unpack_from(entry, data, phoff + k * phsize)[-2:]
            end = max(end, offset + filesz)
    except struct.error:  # headers smaller than a header: corrupt, rebuilt
        return True
    return size < end


class _Unwritable(Exception):
    """The cache folder refused a write (the caller compiles into a temporary folder)."""


def _build_entry(cc: str, source: str, what: str, target: Path, headers: Mapping[str, str]) -> str | None:
    """Compile in a private folder beside *target*, rename onto it; the failure's reason."""
    try:
        build = Path(tempfile.mkdtemp(dir=target.parent, prefix=".build_"))
    except OSError as exc:
        raise _Unwritable(str(exc)) from exc
    try:
        try:
            error = _compile(cc, source, what, build, build / target.name, headers)
        except OSError as exc:  # a header could not be written
            raise _Unwritable(str(exc)) from exc
        if error is not None:
            return error
        try:
            _flush(build / target.name)  # on disk before its name is (no truncated entry after a crash)
            os.replace(build / target.name, target)
        except OSError as exc:
            raise _Unwritable(str(exc)) from exc
    finally:
        shutil.rmtree(build, ignore_errors=True)
    return None


def _cached(cc: str, source: str, what: str, headers: Mapping[str, str]) -> Any:
    """The library from the cache (built into it when missing or unloadable), or why not."""
    cache.cache_max_bytes()  # an invalid cap raises here, naming the variable
    try:
        target = cache.cache_dir(CACHE_KIND) / entry_name(cc, source, headers)
    except (ConfigError, OSError) as exc:
        _LOG.debug("fmu helper cache unusable (%s): compiling %s into a temporary folder", exc, what)
        return _temporary(cc, source, what, headers)
    if target.is_file() and _truncated(target):  # loading it would fault (SIGBUS), not fail
        _LOG.debug("cached %s is shorter than its ELF headers say: rebuilding it", target)
    elif target.is_file():
        try:
            lib = ctypes.CDLL(str(target))
        except OSError as exc:  # corrupt: rebuilt over
            _LOG.debug("cached %s cannot be loaded (%s): rebuilding it", target, exc)
        else:
            cache.touch(target)  # the size cap evicts the least recently used first
            return lib
    try:
        error = _build_entry(cc, source, what, target, headers)
    except _Unwritable as exc:
        _LOG.debug(
            "fmu helper cache %s not writable (%s): compiling into a temporary folder", target.parent, exc
        )
        return _temporary(cc, source, what, headers)
    if error is not None:
        return error
    with contextlib.suppress(OSError):  # a cap that cannot be kept now is kept at the next build
        cache.enforce_size_limit(CACHE_KIND, keep=[target])
    lib = _load(target, what)
    if isinstance(lib, str):  # built, but no library loads from there (a cache on a noexec mount)
        _LOG.debug("%s: compiling into a temporary folder", lib)
        return _temporary(cc, source, what, headers)
    return lib


def load_helper(cc: str, source: str, what: str, headers: Mapping[str, str] | None = None) -> Any:
    """Compile (or find in the cache) and load helper ``c/<source>``.

    Parameters
    ----------
    cc : str
        The C compiler.
    source : str
        File name in the package's ``c/`` folder.
    what : str
        What it is, for the reason (``"the loop"``).
    headers : mapping, optional
        File name -> text of generated headers written beside the library (and on its
        include path); part of the cache key.

    Returns
    -------
    ctypes.CDLL or str
        The loaded library, or why it is unavailable (the compiler could not be run, its
        first error line, the built library could not be loaded).
    """
    chosen = dict(headers or {})
    if not cache_enabled():
        return _temporary(cc, source, what, chosen)
    return _cached(cc, source, what, chosen)
