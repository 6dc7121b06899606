"""Atomic file output and JSON helpers.

Nothing the toolbox writes is left half-written: files go to a temporary sibling and are
renamed into place; output folders are built in a temporary sibling folder and renamed
as a whole (:func:`atomic_directory`).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .errors import ConfigError, OutputPathError
from .limits import LIMITS, limit_value


def read_bytes_file(
    path: str | os.PathLike[str],
    what: str = "file",
    error: type[Exception] = ConfigError,
    limit: int | None = None,
) -> bytes:
    """Read a whole input file, refusing non-regular files and files over the size limit.

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is (``"map file"``...), for messages.
    error : type of Exception
        Raised for a missing, special, unreadable or too large file.
    limit : int, optional
        Size limit in bytes (default: the ``input_bytes`` limit of :mod:`dmeda_ctrl.limits`).

    Returns
    -------
    bytes
    """
    limit = limit_value("input_bytes") if limit is None else int(limit)
    name = os.fspath(path)
    try:
        info = os.stat(name)
    except FileNotFoundError:
        raise error(f"{what} {name!r} does not exist") from None
    except OSError as exc:
        raise error(f"cannot read {what} {name!r}: {exc.strerror}") from exc
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise error(f"{what} {name!r} is {kind}")
    hint = f"set {LIMITS['input_bytes'].variable} to raise the limit"
    if info.st_size > limit:
        raise error(f"{what} {name!r} has {info.st_size} bytes, more than the limit of {limit} ({hint})")
    try:
        with open(name, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {name!r}: {exc.strerror}") from exc
    if len(data) > limit:
        raise error(f"{what} {name!r} has more than the limit of {limit} bytes ({hint})")
    return data


def read_text_file(
    path: str | os.PathLike[str],
    what: str = "file",
    error: type[Exception] = ConfigError,
    limit: int | None = None,
) -> str:
    """:func:`read_bytes_file` decoded as UTF-8 (an undecodable file raises *error*).

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is, for messages.
    error : type of Exception
        Raised on failure.
    limit : int, optional
        Size limit in bytes.

    Returns
    -------
    str
    """
    data = read_bytes_file(path, what, error, limit)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{what} {os.fspath(path)!r} is not UTF-8 text") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


__all__ = [
    "read_bytes_file",
    "read_text_file",
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_path",
    "atomic_directory",
    "OUTPUT_MARKER",
    "check_output_directory",
    "output_directory",
    "to_jsonable",
    "dumps_json",
]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside *path*; rename it onto *path* if the block succeeds.

    The temporary file is removed when the block raises.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{target.name}.", suffix=suffix or target.suffix or ".tmp", dir=target.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write *data* to *path* atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write *text* to *path* atomically and return the path."""
    return atomic_write_bytes(path, text.encode(encoding))


#: File written into every output folder; a folder holding it may be replaced with ``force``.
OUTPUT_MARKER = ".dmeda-output.json"


def check_output_directory(path: str | os.PathLike[str], force: bool = False) -> Path:
    """Refuse an output folder the toolbox may not write; return its resolved path.

    The rule: a missing or empty folder is written; a folder holding :data:`OUTPUT_MARKER`
    (earlier dmeda output) is replaced only with *force*; anything else — a non-empty
    folder without the marker, the current folder or one of its ancestors, the home folder,
    ``/``, an existing file — is refused, with or without *force*.

    Parameters
    ----------
    path : path-like
        The requested output folder.
    force : bool
        Allow replacing earlier dmeda output.

    Returns
    -------
    Path

    Raises
    ------
    OutputPathError
        With a one-line reason naming *path*.
    """
    name = os.fspath(path)
    target = Path(path).expanduser().resolve()
    cwd = Path.cwd().resolve()
    if target == Path(target.anchor) or target == Path.home().resolve():
        raise OutputPathError(f"refusing to write into {name!r}: it is the root or home folder")
    if target == cwd or target in cwd.parents:
        raise OutputPathError(
            f"refusing to write into {name!r}: it is the current folder or one of "
            "its parents; choose a new folder"
        )
    if target.exists() and not target.is_dir():
        raise OutputPathError(f"output folder {name!r} exists and is not a folder")
    if target.is_dir() and any(target.iterdir()):
        if not (target / OUTPUT_MARKER).is_file():
            raise OutputPathError(
                f"output folder {name!r} is not empty and was not written by dmeda; "
                "choose a new or empty folder"
            )
        if not force:
            raise OutputPathError(
                f"output folder {name!r} holds earlier dmeda output; pass --force to replace it"
            )
    return target


@contextlib.contextmanager
def output_directory(
    path: str | os.PathLike[str], command: str, force: bool = False, meta: dict[str, Any] | None = None
) -> Iterator[Path]:
    """Build an output folder in a temporary sibling and move it into place on success.

    :func:`check_output_directory` decides whether *path* may be written (before any work).
    The folder receives :data:`OUTPUT_MARKER` (command, version, time, *meta*).  If the
    block raises, the temporary folder is deleted and *path* is untouched.

    Parameters
    ----------
    path : path-like
        Output folder.
    command : str
        What wrote it (``"dmeda demo"``...), recorded in the marker.
    force : bool
        Replace earlier dmeda output.
    meta : dict, optional
        More fields for the marker.

    Yields
    ------
    Path
        The temporary folder to write into.
    """
    target = check_output_directory(path, force)
    marker = {
        "command": command,
        "version": __version__,
        "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        **(meta or {}),
    }
    with atomic_directory(target) as tmp:
        yield tmp
        atomic_write_text(tmp / OUTPUT_MARKER, dumps_json(marker, indent=2) + "\n")


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike[str], overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary folder that replaces *path* when the block succeeds (low level).

    Commands use :func:`output_directory`, which adds the rule of what may be replaced.
    If the block raises, the temporary folder is deleted and *path* is left untouched.
    With ``overwrite=False`` an existing non-empty *path* raises :class:`FileExistsError`.

    Parameters
    ----------
    path : path-like
        Output folder.
    overwrite : bool
        Replace an existing non-empty folder.

    Yields
    ------
    Path
        The temporary folder.
    """
    target = Path(path).resolve()
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(f"output path exists and is not a folder: {target}")
    if target.exists() and any(target.iterdir()) and not overwrite:
        raise FileExistsError(f"output folder is not empty: {target}")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.dmeda-tmp-{os.getpid()}-", dir=target.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    os.chmod(tmp, 0o777 & ~_umask())
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.dmeda-old-{os.getpid()}")
        os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples, paths and dataclass-likes to JSON types.

    Non-finite floats become ``None`` (JSON has no NaN/Infinity).
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        val = float(obj)
        return val if math.isfinite(val) else None
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if hasattr(obj, "to_dict"):
        return to_jsonable(obj.to_dict())
    return obj


def dumps_json(obj: Any, indent: int | None = None) -> str:
    """Serialise *obj* (after :func:`to_jsonable`) as strict JSON text."""
    return json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)
