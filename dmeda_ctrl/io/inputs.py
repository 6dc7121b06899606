"""Bounded reads of input files: regular files only, within the ``input_bytes`` limit; JSON parsing.

A FIFO, a device or a folder is refused before it is opened for reading (a FIFO would block,
``/dev/zero`` would never end); a file over the limit is refused before it is read; malformed
or too deeply nested JSON is a one-line "not valid JSON" error.
"""

from __future__ import annotations

import json
import os
import stat
import sys
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

from ..errors import ConfigError
from ..limits import LIMITS, limit_value

__all__ = ["read_bytes_file", "read_text_file", "loads_json", "read_json_file", "read_toml_file"]

_PathLike = str | os.PathLike[str]


def read_bytes_file(
    path: _PathLike,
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
        The file's contents.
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
        # O_NONBLOCK: a file swapped for a FIFO after the stat cannot block the open
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise error(f"{what} {name!r} is not a regular file")
            data = fh.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {name!r}: {exc.strerror}") from exc
    if len(data) > limit:
        raise error(f"{what} {name!r} has more than the limit of {limit} bytes ({hint})")
    return data


def read_text_file(
    path: _PathLike,
    what: str = "file",
    error: type[Exception] = ConfigError,
    limit: int | None = None,
) -> str:
    """:func:`read_bytes_file` decoded as UTF-8 (an undecodable file raises *error*).

    A leading byte-order mark (``EF BB BF``, written by some Windows editors) is dropped, so
    a map, scenario, configuration or reference file saved with one reads as without it.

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
        The file's text.
    """
    data = read_bytes_file(path, what, error, limit)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise error(f"{what} {os.fspath(path)!r} is not UTF-8 text") from None


def loads_json(text: str | bytes, what: str = "JSON text", error: type[Exception] = ConfigError) -> Any:
    """Parse JSON text; malformed or too deeply nested input raises *error* ("not valid JSON").

    Parameters
    ----------
    text : str or bytes
        The JSON text.
    what : str
        What the text is (``"reference file 'r.json'"``), for messages.
    error : type of Exception
        Raised on failure.

    Returns
    -------
    object
        The parsed value.
    """
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{what} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except UnicodeDecodeError:
        raise error(f"{what} is not valid JSON: not UTF-8 text") from None
    except RecursionError:
        raise error(f"{what} is not valid JSON: nested too deeply") from None


def read_json_file(
    path: _PathLike, what: str = "JSON file", error: type[Exception] = ConfigError, limit: int | None = None
) -> Any:
    """Read and parse a JSON input file (regular file, size-limited, see :func:`loads_json`).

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
    object
        The parsed value.
    """
    text = read_text_file(path, what, error, limit)
    return loads_json(text, f"{what} {os.fspath(path)!r}", error)


def read_toml_file(
    path: _PathLike, what: str = "TOML file", error: type[Exception] = ConfigError, label: str | None = None
) -> dict[str, Any]:
    """Read and parse a TOML input file (read as :func:`read_text_file` reads it).

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is, for messages.
    error : type of Exception
        Raised on failure.
    label : str, optional
        The file as messages name it (default: *path*).

    Returns
    -------
    dict
        The parsed tables; invalid TOML, or TOML nested deeper than the parser goes, raises
        *error* (``"<label>: invalid TOML: ..."``).
    """
    text = read_text_file(path, what, error)
    label = os.fspath(path) if label is None else label
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label}: invalid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{label}: invalid TOML: nested too deeply") from None
