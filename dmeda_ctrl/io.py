"""Atomic file output and JSON helpers.

Nothing the toolbox writes is left half-written: files go to a temporary sibling and are
renamed into place; output folders are built in a temporary sibling folder and renamed
as a whole (:func:`atomic_directory`).
"""

from __future__ import annotations

import contextlib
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

from .errors import ConfigError

#: Largest input file (map, reference, config, JSON) read whole, in bytes; raise it with the
#: environment variable ``DMEDA_MAX_INPUT_BYTES``.
DEFAULT_MAX_INPUT_BYTES = 256 * 2**20


def max_input_bytes() -> int:
    """The input-file size limit: ``$DMEDA_MAX_INPUT_BYTES`` or :data:`DEFAULT_MAX_INPUT_BYTES`.

    Returns
    -------
    int
    """
    env = os.environ.get("DMEDA_MAX_INPUT_BYTES")
    if env is None:
        return DEFAULT_MAX_INPUT_BYTES
    try:
        value = int(env)
    except ValueError:
        raise ConfigError(f"DMEDA_MAX_INPUT_BYTES must be an integer number of bytes, got {env!r}") from None
    if value < 1:
        raise ConfigError(f"DMEDA_MAX_INPUT_BYTES must be >= 1, got {env!r}")
    return value


def read_bytes_file(path: str | os.PathLike[str], what: str = "file",
                    error: type[Exception] = ConfigError, limit: int | None = None) -> bytes:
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
        Size limit in bytes (default :func:`max_input_bytes`).

    Returns
    -------
    bytes
    """
    limit = max_input_bytes() if limit is None else int(limit)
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
    hint = "set DMEDA_MAX_INPUT_BYTES to raise the limit"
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


def read_text_file(path: str | os.PathLike[str], what: str = "file",
                   error: type[Exception] = ConfigError, limit: int | None = None) -> str:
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
    "DEFAULT_MAX_INPUT_BYTES",
    "max_input_bytes",
    "read_bytes_file",
    "read_text_file",
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_path",
    "atomic_directory",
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
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix or target.suffix or ".tmp",
                               dir=target.parent)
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


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike[str], overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary folder that replaces *path* when the block succeeds.

    If the block raises, the temporary folder is deleted and *path* is left untouched.
    With ``overwrite=False`` an existing non-empty *path* raises :class:`FileExistsError`.
    """
    target = Path(path).resolve()
    if target.exists() and not target.is_dir():
        raise NotADirectoryError(f"output path exists and is not a folder: {target}")
    if target.exists() and any(target.iterdir()) and not overwrite:
        raise FileExistsError(f"output folder is not empty: {target}")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    os.chmod(tmp, 0o777 & ~_umask())
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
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
