"""Output folders: the one rule of what may be written or replaced, and the atomic folder swap.

A missing or empty folder is written.  A folder holding :data:`OUTPUT_MARKER` is earlier
dmeda output; the marker records the size and SHA-256 of every file dmeda wrote there, and
the folder is replaced with ``force`` only when it holds nothing else and every recorded
file is unchanged (a file the user edited since, or a same-named file under a marker copied
along, is named in the refusal).  A marker of an earlier version that recorded names only
cannot prove the files unchanged: such a folder is refused, with the advice to move it away.
Anything else — a folder with files dmeda did not write, the current folder or one of its
parents, the home folder, ``/``, an existing file, a symbolic link — is refused, even with
``force``.  The folder is built in a temporary sibling and renamed as a whole.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import OutputPathError
from .files import atomic_write_text
from .jsonio import JSON_SCHEMA, dumps_json
from .temporaries import (
    _errors_name_target,
    _make_parents,
    _old_name,
    _remove_created,
    _temp_prefix,
    _umask,
    _write_error,
    clean_stale_temporaries,
)

__all__ = [
    "OUTPUT_MARKER",
    "MAX_CHECKED_ENTRIES",
    "check_output_directory",
    "output_directory",
    "atomic_directory",
]

#: File written into every output folder; a folder holding it may be replaced with ``force``.
OUTPUT_MARKER = ".dmeda-output.json"

_PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class _Record:
    """What a marker records: ``files`` (path -> (bytes, sha256)) and ``folders``; ``legacy``
    for a marker of an earlier version that lists names only (nothing provable)."""

    files: Mapping[str, tuple[int, str]]
    folders: frozenset[str]
    legacy: bool = False


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _file_record(entry: Any) -> tuple[int, str] | None:
    if not isinstance(entry, dict):
        return None
    size, digest = entry.get("bytes"), entry.get("sha256")
    if type(size) is not int or size < 0 or not isinstance(digest, str) or not _SHA256.fullmatch(digest):
        return None
    return size, digest


def _parse_record(data: Any) -> _Record | None:
    files, folders = data.get("files"), data.get("folders", [])
    if isinstance(files, list) and all(isinstance(f, str) for f in files):
        return _Record({}, frozenset(files), legacy=True)
    if not isinstance(files, dict) or not isinstance(folders, list):
        return None
    if not all(isinstance(f, str) for f in folders):
        return None
    recorded = {name: _file_record(entry) for name, entry in files.items()}
    if any(r is None for r in recorded.values()):
        return None
    return _Record({k: v for k, v in recorded.items() if v is not None}, frozenset(folders))


def _marker_record(folder: Path) -> _Record | None:
    """What the marker of *folder* says dmeda wrote, or None if it holds no valid marker."""
    marker = folder / OUTPUT_MARKER
    try:
        info = os.lstat(marker)
    except OSError:
        return None
    if not stat.S_ISREG(info.st_mode) or info.st_size > 2**24:
        return None
    try:
        data = json.loads(marker.read_bytes())
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict) or not str(data.get("command", "")).startswith("dmeda"):
        return None
    return _parse_record(data)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(2**20), b""):
            digest.update(block)
    return digest.hexdigest()


def _unchanged(path: Path, recorded: tuple[int, str]) -> bool:
    """True if *path* is still the regular file of the recorded size and SHA-256."""
    try:
        info = os.lstat(path)
        return stat.S_ISREG(info.st_mode) and info.st_size == recorded[0] and _sha256(path) == recorded[1]
    except OSError:
        return False


def _record_folder(folder: Path) -> dict[str, Any]:
    """The marker's ``files`` (path -> bytes, sha256) and ``folders`` of what *folder* holds."""
    files: dict[str, dict[str, Any]] = {}
    folders: list[str] = []
    for entry in _listing(folder):
        path = folder / entry
        if path.is_dir() and not path.is_symlink():
            folders.append(entry)
        else:
            files[entry] = {"bytes": os.lstat(path).st_size, "sha256": _sha256(path)}
    return {"files": files, "folders": folders}


#: Entries of an earlier output folder :func:`check_output_directory` lists before it gives
#: up and refuses the folder (no dmeda command writes that many).
MAX_CHECKED_ENTRIES = 100_000


def _folder_entries(folder: Path, cap: int = MAX_CHECKED_ENTRIES) -> set[str] | None:
    """Relative POSIX paths of every file and folder below *folder* (None beyond *cap*)."""
    out: set[str] = set()
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        for n in dirs + files:
            out.add((rel / n).as_posix())
            if len(out) > cap:
                return None
    return out


def _listing(folder: Path) -> list[str]:
    entries = _folder_entries(folder) or set()
    return sorted(e for e in entries if e != OUTPUT_MARKER)


def check_output_directory(path: _PathLike, force: bool = False) -> Path:
    """Refuse an output folder the toolbox may not write; return its resolved path.

    The rule: a missing or empty folder is written; a folder holding :data:`OUTPUT_MARKER`
    (earlier dmeda output) that holds nothing but what dmeda wrote, each file unchanged
    (same size and SHA-256 as recorded), is replaced only with *force*; a marker of an
    earlier version that recorded names only is refused (its files cannot be proven
    unchanged); anything else — a non-empty folder without the marker or with files dmeda did
    not write, the current folder or one of its ancestors, the home folder, ``/``, an
    existing file, a symbolic link, a path below a file — is refused, with or without *force*.
    A folder of more than :data:`MAX_CHECKED_ENTRIES` (100 000) entries is refused without
    being listed to the end.

    Parameters
    ----------
    path : path-like
        The requested output folder.
    force : bool
        Allow replacing earlier dmeda output.

    Returns
    -------
    Path
        The folder, checked (nothing is written).

    Raises
    ------
    OutputPathError
        With a one-line reason naming *path*.
    """
    name = os.fspath(path)
    if not name.strip():
        raise OutputPathError("output folder: empty name")
    try:
        return _check_output_directory(name, force)
    except OSError as exc:  # a name too long, a loop of links...: a wrong path, said plainly
        raise OutputPathError(f"output folder {name!r}: {exc.strerror or exc}") from None


def _check_output_directory(name: str, force: bool) -> Path:
    if os.path.islink(name):
        raise OutputPathError(f"output folder {name!r} is a symbolic link; give the folder itself")
    target = Path(name).expanduser().resolve()
    cwd = Path.cwd().resolve()
    if target == Path(target.anchor) or target == Path.home().resolve():
        raise OutputPathError(f"refusing to write into {name!r}: it is the root or home folder")
    if target == cwd or target in cwd.parents:
        raise OutputPathError(
            f"refusing to write into {name!r}: it is the current folder or one of its parents; choose a new folder"
        )
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(f"output folder {name!r}: {os.fspath(parent)!r} is not a folder")
            break
    if target.exists() and not target.is_dir():
        raise OutputPathError(f"output folder {name!r} exists and is not a folder")
    if target.is_dir():
        try:
            empty = not any(target.iterdir())
        except OSError as exc:
            raise OutputPathError(f"output folder {name!r}: {exc.strerror}") from None
        if not empty:
            _check_replaceable(target, name, force)
    return target


def _check_replaceable(target: Path, name: str, force: bool) -> None:
    record = _marker_record(target)
    if record is None:
        raise OutputPathError(
            f"output folder {name!r} is not empty and was not written by dmeda; choose a new or empty folder"
        )
    entries = _folder_entries(target)
    if entries is None:
        raise OutputPathError(
            f"output folder {name!r} holds more than {MAX_CHECKED_ENTRIES:,} entries, "
            "more than dmeda checks; choose a new folder"
        )
    extra = sorted(entries - set(record.files) - record.folders - {OUTPUT_MARKER})
    if extra:
        shown = ", ".join(extra[:3]) + (", ..." if len(extra) > 3 else "")
        raise OutputPathError(
            f"output folder {name!r} holds files dmeda did not write ({shown}); choose a new folder"
        )
    if record.legacy:
        raise OutputPathError(
            f"output folder {name!r} holds output of an earlier dmeda version that did not record "
            "what it wrote, so dmeda cannot tell whether you changed it; move or delete the "
            "folder yourself, or choose a new folder"
        )
    _check_unchanged(target, name, record)
    if not force:
        raise OutputPathError(
            f"output folder {name!r} holds earlier dmeda output; pass --force to replace it"
        )


def _check_unchanged(target: Path, name: str, record: _Record) -> None:
    """Refuse when a recorded folder is no longer a folder or a recorded file was changed."""
    for folder in sorted(record.folders):
        path = target / folder
        if os.path.lexists(path) and (path.is_symlink() or not path.is_dir()):
            raise OutputPathError(
                f"output folder {name!r}: {folder!r} is no longer the folder dmeda wrote; choose a new folder"
            )
    for entry in sorted(record.files):
        path = target / entry
        if os.path.lexists(path) and not _unchanged(path, record.files[entry]):
            raise OutputPathError(
                f"output folder {name!r}: {entry!r} was changed since dmeda wrote it; "
                "move it away or choose a new folder"
            )


@contextlib.contextmanager
def output_directory(
    path: _PathLike, command: str, force: bool = False, meta: Mapping[str, Any] | None = None
) -> Iterator[Path]:
    """Build an output folder in a temporary sibling and move it into place on success.

    :func:`check_output_directory` decides whether *path* may be written, before any work
    and again just before the folder is replaced.  The folder receives
    :data:`OUTPUT_MARKER` (command, version, time, *meta*, the size and SHA-256 of every
    file written and the folders).  If the block
    raises, the temporary folder is deleted and *path* is untouched.

    Parameters
    ----------
    path : path-like
        Output folder.
    command : str
        What wrote it (``"dmeda demo"``...), recorded in the marker.
    force : bool
        Replace earlier dmeda output.
    meta : mapping, optional
        More fields for the marker.

    Yields
    ------
    Path
        The temporary folder to write into.
    """
    target = check_output_directory(path, force)
    with atomic_directory(target, check=lambda: check_output_directory(path, force)) as tmp:
        yield tmp
        marker = {
            "command": command,
            "version": __version__,
            "schema": JSON_SCHEMA,
            "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            **dict(meta or {}),
            **_record_folder(tmp),
        }
        atomic_write_text(tmp / OUTPUT_MARKER, dumps_json(marker, indent=2) + "\n")


@contextlib.contextmanager
def atomic_directory(path: _PathLike, overwrite: bool = True, check: Any = None) -> Iterator[Path]:
    """Yield a temporary folder that replaces *path* when the block succeeds (low level).

    Commands use :func:`output_directory`, which adds the rule of what may be replaced.
    If the block raises, the temporary folder is deleted and *path* is left untouched.

    Parameters
    ----------
    path : path-like
        Output folder.
    overwrite : bool
        Replace an existing non-empty folder (else :class:`OutputPathError`).
    check : callable, optional
        Called just before *path* is replaced; raising aborts the replacement.

    Yields
    ------
    Path
        The temporary folder.
    """
    target = Path(path).resolve()
    if target.exists() and not target.is_dir():
        raise OutputPathError(f"output folder {os.fspath(path)!r} exists and is not a folder")
    if target.exists() and any(target.iterdir()) and not overwrite:
        raise OutputPathError(f"output folder {os.fspath(path)!r} is not empty")
    created: list[Path] = []
    try:
        created = _make_parents(target.parent)
        clean_stale_temporaries(target.parent)
        tmp = Path(tempfile.mkdtemp(prefix=_temp_prefix(target.name), dir=target.parent))
    except OSError as exc:
        _remove_created(created)
        raise _write_error(exc, target) from exc
    done = False
    try:
        with _errors_name_target(tmp, target):
            yield tmp
        if check is not None:
            check()
        _swap_directory(tmp, target)
        done = True
    finally:
        if os.path.lexists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
        if not done:
            _remove_created(created)


def _swap_directory(tmp: Path, target: Path) -> None:
    try:
        os.chmod(tmp, 0o777 & ~_umask())
    except OSError as exc:
        raise _write_error(exc, target) from exc
    old = None
    if os.path.lexists(target):
        old = _old_name(target)
        try:
            os.replace(target, old)
        except OSError as exc:
            raise _write_error(exc, target) from exc
    try:
        os.replace(tmp, target)
    except OSError as exc:
        if old is not None:
            os.replace(old, target)
        raise _write_error(exc, target) from exc
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
