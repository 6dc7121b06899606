"""The one user cache folder of dmeda_ctrl: where it is, what is in it, a size cap, clearing.

Everything the toolbox caches at run time lives in subfolders of :func:`cache_root`:

``casadi``
    shared libraries compiled from CasADi-generated C code (:mod:`dmeda_ctrl.models.compiled`),
    named ``<function>_[r|c]<24 hex digits>.so``; capped at ``$DMEDA_CACHE_MAX_BYTES`` bytes
    (default 500 MiB) with least-recently-used eviction (a cache hit refreshes the file's
    modification time, see :func:`touch`);
``numba``
    numba's on-disk cache of the compiled planner kernels (``*.nbi``/``*.nbc``): the planners'
    first import of numba sets ``NUMBA_CACHE_DIR`` to this folder unless the user has set it,
    so numba no longer writes beside the installed sources;
``reference-fmus``
    the Modelica Reference FMUs built for the co-simulation tests and benchmarks;
``fmu-helpers``
    the co-simulation's compiled C helpers (the stepping loop, the CSV formatter:
    :mod:`dmeda_ctrl.fmu.helper_cache`), named ``<helper>_<24 hex digits>.so``; capped like
    ``casadi`` (each folder at ``$DMEDA_CACHE_MAX_BYTES``): a new compiler, compiler flags or
    toolbox version adds entries, never replaces them.

The root is ``$DMEDA_CACHE_DIR`` if set (it must be a folder, or not exist yet), else
``$XDG_CACHE_HOME/dmeda_ctrl``, else ``~/.cache/dmeda_ctrl``, else (no home, or one that
cannot be read or written) ``dmeda_ctrl-cache-<uid>`` in the system temp folder, with a
warning.  A folder :func:`cache_dir` creates (the root, a kind's folder) gets a
``CACHEDIR.TAG`` (https://bford.info/cachedir/) so that backup tools skip it; a folder that
existed before (``DMEDA_CACHE_DIR=~/mydocs``) is never tagged.  Importing the package
touches no file.

:func:`clear_cache` deletes only what the toolbox wrote: in ``casadi`` and ``fmu-helpers``
the libraries named as above, in ``numba`` the index and data files numba wrote for the
toolbox's own kernels (the subfolder numba names after the planners' source folder — another
project's kernels cached in the same folder stay), and the whole content of a folder that
:func:`cache_dir` created (it carries a ``CACHEDIR.TAG``).  Anything else a user put there is left alone.
``dmeda cache info|clear`` is the command-line front end.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import re
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .options import require_choice

__all__ = [
    "CACHE_KINDS",
    "DEFAULT_MAX_BYTES",
    "CacheEntry",
    "CacheInfo",
    "ClearResult",
    "cache_root",
    "cache_dir",
    "cache_max_bytes",
    "configure_numba",
    "numba_subfolders",
    "touch",
    "enforce_size_limit",
    "cache_info",
    "clear_cache",
]

#: The subfolders of the cache root, one per kind of cached artefact.
CACHE_KINDS: tuple[str, ...] = ("casadi", "numba", "reference-fmus", "fmu-helpers")
#: Default cap of each capped folder (``$DMEDA_CACHE_MAX_BYTES`` overrides it).
DEFAULT_MAX_BYTES = 500 * 2**20
#: Kinds whose size is capped by :func:`enforce_size_limit`.
CAPPED_KINDS: tuple[str, ...] = ("casadi", "fmu-helpers")

_TAG_NAME = "CACHEDIR.TAG"
_TAG = (
    "Signature: 8a477f597d28d172789f06886806bc55\n"
    "# This folder is a cache of dmeda_ctrl (https://bford.info/cachedir/); "
    "'dmeda cache clear' empties it.\n"
)
#: Files the toolbox writes in a kind's folder that it did not create itself.
_OWNED_FILES = {
    "casadi": re.compile(r".+_[rc]?[0-9a-f]{24}\.(so|dylib|dll)"),  # models.compiled._library_path
    "numba": re.compile(r".+\.(nbi|nbc)"),
    "fmu-helpers": re.compile(r"[a-z0-9_]+_[0-9a-f]{24}\.so"),  # fmu.helper_cache.entry_name
}
#: Kinds whose compilations leave private ``.build_*`` folders when interrupted.
_BUILDING_KINDS: tuple[str, ...] = ("casadi", "fmu-helpers")
#: The packages whose numba kernels (``njit(cache=True)``) the toolbox caches.
_NUMBA_PACKAGES: tuple[str, ...] = ("dmeda_ctrl.planners",)
#: Leftover private build folders of an interrupted compilation (removed after an hour).
_BUILD_PREFIX = ".build_"
_STALE_SECONDS = 3600.0


def _check_kind(kind: str) -> str:
    return require_choice("cache kind", kind, CACHE_KINDS)


def _writable_or_creatable(path: Path) -> bool:
    """True if *path* is a writable folder or could be created under a writable ancestor."""
    try:
        for candidate in (path, *path.parents):
            if candidate.exists():
                return candidate.is_dir() and os.access(candidate, os.W_OK | os.X_OK)
    except OSError:  # an unreadable home (docker --user with HOME=/root), a name too long
        return False
    return False


def _explicit_root(text: str) -> Path:
    root = Path(text).expanduser()
    try:
        is_file = root.exists() and not root.is_dir()
    except OSError as exc:
        raise ConfigError(f"DMEDA_CACHE_DIR {text!r}: {exc.strerror or exc}") from None
    if is_file:
        raise ConfigError(f"DMEDA_CACHE_DIR {text!r} is not a folder; set it to a folder (or unset it)")
    return root


def _temp_root() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"dmeda_ctrl-cache-{uid}"


def cache_root() -> Path:
    """The cache root folder (not created).

    Returns
    -------
    Path
        ``$DMEDA_CACHE_DIR``; else ``$XDG_CACHE_HOME/dmeda_ctrl``; else
        ``~/.cache/dmeda_ctrl``; else, when neither can be read and written, a folder in
        the system temp directory (with a :class:`RuntimeWarning` naming it).

    Raises
    ------
    ConfigError
        When ``$DMEDA_CACHE_DIR`` names an existing file (or cannot be looked at).
    """
    explicit = os.environ.get("DMEDA_CACHE_DIR", "").strip()
    if explicit:
        return _explicit_root(explicit)
    candidates: list[Path] = []
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    if xdg and os.path.isabs(xdg):  # the XDG spec ignores relative values
        candidates.append(Path(xdg) / "dmeda_ctrl")
    with contextlib.suppress(RuntimeError, KeyError):  # no home directory for this user
        candidates.append(Path.home() / ".cache" / "dmeda_ctrl")
    for candidate in candidates:
        if _writable_or_creatable(candidate):
            return candidate
    fallback = _temp_root()
    tried = f"{candidates[-1]} cannot be used" if candidates else "there is no home folder"
    warnings.warn(
        f"the user cache folder {tried}; caching in {fallback} (set DMEDA_CACHE_DIR to choose)",
        RuntimeWarning,
        stacklevel=2,
    )
    return fallback


def _tag(folder: Path) -> None:
    tag = folder / _TAG_NAME
    if not tag.exists():
        tag.write_text(_TAG, encoding="utf-8")


def _make_tagged(folder: Path, parents: bool) -> None:
    """Create *folder* and tag it; a folder that already exists is left as it is (untagged)."""
    try:
        folder.mkdir(parents=parents)
    except FileExistsError:
        if folder.is_dir():
            return
        raise
    _tag(folder)


def cache_dir(kind: str, create: bool = True) -> Path:
    """The folder of one kind of cached artefact, ``cache_root() / kind``.

    Parameters
    ----------
    kind : str
        One of :data:`CACHE_KINDS`.
    create : bool
        Create the folder (and the root) if missing.  A folder created here carries a
        ``CACHEDIR.TAG``, which makes its whole content the toolbox's to clear; a folder
        that already existed is not tagged.

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    ConfigError
        When the folder cannot be created (names ``DMEDA_CACHE_DIR``), or for a capped kind
        when ``$DMEDA_CACHE_MAX_BYTES`` is invalid (checked on every use, not only when an
        entry is added).
    """
    root = cache_root()
    folder = root / _check_kind(kind)
    if kind in CAPPED_KINDS:
        cache_max_bytes()
    if create and not folder.is_dir():
        try:
            _make_tagged(root, parents=True)
            _make_tagged(folder, parents=False)
        except OSError as exc:
            raise ConfigError(
                f"cannot create the cache folder {folder} ({exc.strerror or exc}); "
                "set DMEDA_CACHE_DIR to a writable folder"
            ) from exc
    return folder


def cache_max_bytes() -> int:
    """The size cap of the capped cache folders, in bytes.

    Returns
    -------
    int
        ``$DMEDA_CACHE_MAX_BYTES`` (an integer >= 0; 0 keeps only the entry in use), else
        :data:`DEFAULT_MAX_BYTES`.
    """
    text = os.environ.get("DMEDA_CACHE_MAX_BYTES", "").strip()
    if not text:
        return DEFAULT_MAX_BYTES
    try:
        value = int(text)
    except ValueError:
        raise ConfigError(f"DMEDA_CACHE_MAX_BYTES must be an integer number of bytes, got {text!r}") from None
    if value < 0:
        raise ConfigError(f"DMEDA_CACHE_MAX_BYTES must be >= 0, got {text!r}")
    return value


def configure_numba() -> str:
    """Point numba's on-disk cache at ``cache_root() / "numba"`` unless the user chose one.

    Sets ``NUMBA_CACHE_DIR`` when it is unset (numba reads it when first imported) and, if
    numba is already imported with no cache folder configured, its ``config.CACHE_DIR``.
    Nothing is created here; numba creates the folder when it first writes.  The planners
    call it before they import numba (importing :mod:`dmeda_ctrl` does not).

    Returns
    -------
    str
        The numba cache folder now in force.
    """
    current = os.environ.get("NUMBA_CACHE_DIR", "")
    if not current:
        current = str(cache_root() / "numba")
        os.environ["NUMBA_CACHE_DIR"] = current
        config = sys.modules.get("numba.core.config")
        if config is not None and not getattr(config, "CACHE_DIR", ""):
            config.CACHE_DIR = current  # type: ignore[attr-defined]
    return current


def touch(path: str | os.PathLike[str]) -> None:
    """Mark a cache entry as just used (its modification time orders the eviction).

    Parameters
    ----------
    path : path-like
        The cache entry; a missing file or a read-only cache is ignored.
    """
    with contextlib.suppress(OSError):
        os.utime(path)


def numba_subfolders() -> tuple[str, ...]:
    """The subfolders numba names for the toolbox's kernels in its cache folder.

    numba caches a function of ``DIR/module.py`` in ``<NUMBA_CACHE_DIR>/<basename(DIR)>_<sha1
    of DIR>`` (``numba.core.caching._CacheLocator.get_suitable_cache_subpath``); these are
    the names for the source folders of :data:`_NUMBA_PACKAGES` of this installation.

    Returns
    -------
    tuple of str
        Folder names (not paths), one per source folder of a kernel.
    """
    names = []
    for package in _NUMBA_PACKAGES:
        spec = importlib.util.find_spec(package)
        for location in (spec.submodule_search_locations or []) if spec is not None else []:
            path = os.path.abspath(location)
            names.append(f"{os.path.basename(path)}_{hashlib.sha1(path.encode()).hexdigest()}")
    return tuple(names)


def _owned(kind: str, folder: Path) -> list[Path]:
    """Files in *folder* that the toolbox wrote (see the module docstring)."""
    if not folder.is_dir():
        return []
    if (folder / _TAG_NAME).is_file() and kind not in _OWNED_FILES:
        return [p for p in folder.rglob("*") if p.is_file() and p.name != _TAG_NAME]
    pattern = _OWNED_FILES.get(kind)
    if pattern is None:
        return []
    if kind == "numba":
        places = [folder / name for name in numba_subfolders()]
        return [p for place in places if place.is_dir() for p in place.iterdir() if _matches(p, pattern)]
    return [p for p in folder.iterdir() if _matches(p, pattern)]


def _matches(path: Path, pattern: re.Pattern[str]) -> bool:
    return pattern.fullmatch(path.name) is not None and path.is_file() and not path.is_symlink()


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


def enforce_size_limit(
    kind: str = "casadi", max_bytes: int | None = None, keep: Iterable[str | os.PathLike[str]] = ()
) -> list[Path]:
    """Evict the least recently used entries of *kind* until its folder fits the cap.

    Parameters
    ----------
    kind : str
        A capped kind (:data:`CAPPED_KINDS`).
    max_bytes : int, optional
        The cap; default :func:`cache_max_bytes`.
    keep : iterable of path-like
        Entries never evicted (the one just written or loaded).

    Returns
    -------
    list of Path
        The files removed, oldest first.
    """
    if _check_kind(kind) not in CAPPED_KINDS:
        raise ConfigError(f"the {kind!r} cache has no size cap (capped: {', '.join(CAPPED_KINDS)})")
    cap = cache_max_bytes() if max_bytes is None else int(max_bytes)
    folder = cache_dir(kind, create=False)
    kept = {os.path.abspath(p) for p in keep}
    entries = []
    for p in _owned(kind, folder):
        try:
            st = p.stat()
        except OSError:
            continue
        entries.append((st.st_mtime, st.st_size, p))
    total = sum(size for _, size, _ in entries)
    removed: list[Path] = []
    for _, size, path in sorted(entries, key=lambda e: (e[0], str(e[2]))):
        if total <= cap:
            break
        if os.path.abspath(path) in kept:
            continue
        try:
            path.unlink()
        except OSError:
            continue
        total -= size
        removed.append(path)
    return removed


@dataclass(frozen=True)
class CacheEntry:
    """One kind's folder in :class:`CacheInfo`.

    Attributes
    ----------
    kind : str
        The kind (:data:`CACHE_KINDS`).
    path : Path
        Its folder.
    files : int
        Number of files the toolbox wrote there.
    bytes : int
        Their total size.
    max_bytes : int or None
        The size cap (capped kinds only).
    """

    kind: str
    path: Path
    files: int
    bytes: int
    max_bytes: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """The entry as JSON-ready data.

        Returns
        -------
        dict
            ``kind``, ``path``, ``files``, ``bytes``, ``max_bytes``.
        """
        return {
            "kind": self.kind,
            "path": str(self.path),
            "files": self.files,
            "bytes": self.bytes,
            "max_bytes": self.max_bytes,
        }


@dataclass(frozen=True)
class CacheInfo:
    """What :func:`cache_info` reports.

    Attributes
    ----------
    root : Path
        The cache root.
    entries : tuple of CacheEntry
        One per kind, in :data:`CACHE_KINDS` order.
    numba_cache_dir : str
        ``NUMBA_CACHE_DIR`` in force (may lie outside the root if the user set it), else the
        folder the planners will set it to.
    """

    root: Path
    entries: tuple[CacheEntry, ...]
    numba_cache_dir: str

    @property
    def bytes(self) -> int:
        """Total size of the toolbox's cached files."""
        return sum(e.bytes for e in self.entries)

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready data.

        Returns
        -------
        dict
            ``root``, ``bytes``, ``numba_cache_dir`` and ``entries`` (a list of dicts).
        """
        return {
            "root": str(self.root),
            "bytes": self.bytes,
            "numba_cache_dir": self.numba_cache_dir,
            "entries": [e.to_dict() for e in self.entries],
        }


def cache_info() -> CacheInfo:
    """Sizes of the cache folders (nothing is created or changed).

    Returns
    -------
    CacheInfo
        The cache root, one entry per kind (:data:`CACHE_KINDS` order) and numba's cache
        folder.
    """
    root = cache_root()
    entries = []
    for kind in CACHE_KINDS:
        folder = root / kind
        files = _owned(kind, folder)
        cap = cache_max_bytes() if kind in CAPPED_KINDS else None
        entries.append(CacheEntry(kind, folder, len(files), sum(_size(p) for p in files), cap))
    numba = os.environ.get("NUMBA_CACHE_DIR", "") or str(root / "numba")  # what the planners set
    return CacheInfo(root, tuple(entries), numba)


@dataclass(frozen=True)
class ClearResult:
    """What :func:`clear_cache` removed.

    Attributes
    ----------
    root : Path
        The cache root.
    kinds : tuple of str
        The kinds cleared.
    files : int
        Files removed.
    bytes : int
        Their total size.
    """

    root: Path
    kinds: tuple[str, ...]
    files: int
    bytes: int

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready data.

        Returns
        -------
        dict
            ``root``, ``kinds``, ``files``, ``bytes``.
        """
        return {"root": str(self.root), "kinds": list(self.kinds), "files": self.files, "bytes": self.bytes}


def _remove_empty_dirs(folder: Path) -> None:
    subs = (p for p in folder.rglob("*") if p.is_dir() and not p.name.startswith(_BUILD_PREFIX))
    for sub in sorted(subs, key=lambda p: len(p.parts), reverse=True):  # a build's is its own
        with contextlib.suppress(OSError):
            sub.rmdir()  # only succeeds when empty


def _remove_stale_builds(folder: Path) -> None:
    if not folder.is_dir():
        return
    now = time.time()
    for sub in folder.glob(_BUILD_PREFIX + "*"):
        try:
            if sub.is_dir() and now - sub.stat().st_mtime > _STALE_SECONDS:
                shutil.rmtree(sub)
        except OSError:
            pass


def clear_cache(kinds: Sequence[str] | None = None) -> ClearResult:
    """Delete the toolbox's cached files (only those, see the module docstring).

    Parameters
    ----------
    kinds : sequence of str, optional
        Kinds to clear; default all of :data:`CACHE_KINDS`.

    Returns
    -------
    ClearResult
        The root, the kinds cleared, and the number and total size [bytes] of the files
        removed.
    """
    chosen = tuple(CACHE_KINDS if kinds is None else dict.fromkeys(_check_kind(k) for k in kinds))
    root = cache_root()
    count = size = 0
    for kind in chosen:
        folder = root / kind
        for path in _owned(kind, folder):
            n = _size(path)
            try:
                path.unlink()
            except OSError:
                continue
            count += 1
            size += n
        if kind in _BUILDING_KINDS:
            _remove_stale_builds(folder)
        if folder.is_dir():
            _remove_empty_dirs(folder)
    return ClearResult(root, chosen, count, size)
