"""Output files: atomic writes and the all-or-nothing transaction of a command's output files.

Every file is written to a temporary sibling and renamed into place (:func:`atomic_path`).
An output file may replace an existing regular file, never a folder, a special file or one
of the command's inputs (:func:`check_output_file`).  :class:`OutputFiles` checks a
command's output files and creates their temporaries before any work; while it is active,
writes to them are staged and renamed into place together at the end.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import stat
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

from ..errors import OutputPathError
from .temporaries import (
    _errors_name_target,
    _names_temp,
    _new_temp_file,
    _new_temp_name,
    _old_name,
    _remove_created,
    _replace,
    _write_error,
)

__all__ = [
    "check_output_file",
    "OutputFiles",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "open_temporary",
    "open_temporary_fd",
    "is_staged",
    "write_all",
]

_PathLike = str | os.PathLike[str]


def _same_file(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_output_file(
    path: _PathLike, option: str = "output file", inputs: Mapping[str, _PathLike | None] | None = None
) -> Path:
    """Refuse an output file the toolbox may not write; return it as a Path.

    An output file may replace an existing regular file.  Refused: an empty name, a name
    ending in a path separator, an existing folder or special file (device, FIFO, socket), a
    path below something that is not a folder, and any path that is one of *inputs*.

    Parameters
    ----------
    path : path-like
        The requested output file.
    option : str
        The option that names it (``"--csv"``), for messages.
    inputs : mapping of str to path-like, optional
        The command's input files by option (``{"--config": "c.toml"}``); ``None`` values
        (options not given) are ignored.

    Returns
    -------
    Path
        The path, checked (nothing is written).

    Raises
    ------
    OutputPathError
        With a one-line reason naming *path* and *option*.
    """
    name = os.fspath(path)
    if not name.strip():
        raise OutputPathError(f"{option}: empty file name")
    if name.endswith(("/", os.sep)):
        raise OutputPathError(f"{option} {name!r} names a folder, not a file")
    target = Path(name)
    try:
        info = os.stat(target)
    except FileNotFoundError:
        info = None
    except NotADirectoryError:
        raise OutputPathError(f"{option} {name!r}: a parent of it is not a folder") from None
    except OSError as exc:
        raise OutputPathError(f"{option} {name!r}: {exc.strerror}") from None
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise OutputPathError(f"{option} {name!r} is a folder; give a file name")
    if info is not None and not stat.S_ISREG(info.st_mode):
        raise OutputPathError(f"{option} {name!r} is not a regular file; refusing to replace it")
    for parent in target.absolute().parents:
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise OutputPathError(f"{option} {name!r}: {os.fspath(parent)!r} is not a folder")
            break
    for in_option, in_path in (inputs or {}).items():
        if in_path is None or not os.fspath(in_path) or not os.path.lexists(in_path):
            continue  # not given, or not a file (a built-in name such as --reference circle)
        if _same_file(target, Path(in_path)):
            raise OutputPathError(
                f"{option} {name!r} is the input {in_option}; refusing to overwrite an input"
            )
    return target


class OutputFiles:
    """The output files of one command, written all together or not at all.

    Construction checks every output (:func:`check_output_file`, no two outputs the same
    file) and creates its temporary beside it, so an unwritable output fails before any
    work.  While the transaction is active (``with OutputFiles(...)``), every write through
    :func:`atomic_path` to a declared output is staged; :meth:`commit` renames the staged
    files into place (undoing the renames already done if one fails), :meth:`rollback`
    deletes them.  Leaving the ``with`` block normally commits, by an exception rolls back.
    A staged output is not at its final path before the commit (a command must not read
    back a file it declared as output).

    Parameters
    ----------
    outputs : mapping of str to path-like
        Output files by option (``{"--plot": "p.png", "--csv": None}``); ``None`` values
        (options not given) are skipped.
    inputs : mapping of str to path-like, optional
        The command's input files by option; an output that is one of them is refused.
    """

    def __init__(
        self,
        outputs: Mapping[str, _PathLike | None],
        inputs: Mapping[str, _PathLike | None] | None = None,
    ) -> None:
        self._labels: dict[str, str] = {}
        self._targets: dict[str, Path] = {}
        for option, value in outputs.items():
            if value is None:
                continue
            target = check_output_file(value, option, inputs)
            key = os.path.realpath(target)
            if key in self._labels:
                raise OutputPathError(
                    f"{option} and {self._labels[key]} name the same file {os.fspath(value)!r}"
                )
            self._labels[key] = option
            self._targets[key] = target
        self._temps: dict[str, Path] = {}
        self._created: list[Path] = []  # folders made for the outputs, removed again on rollback
        self._written: set[str] = set()
        self._token: contextvars.Token[OutputFiles | None] | None = None
        self._closed = False
        try:
            for key, target in self._targets.items():
                self._temps[key] = _new_temp_file(target, None, self._created)
        except BaseException:
            self.rollback()
            raise

    @property
    def targets(self) -> list[Path]:
        """The declared output files (as given).

        Returns
        -------
        list of Path
            The files a command may write, in the order declared.
        """
        return list(self._targets.values())

    def declares(self, path: _PathLike) -> bool:
        """True if *path* is one of the declared outputs.

        Parameters
        ----------
        path : path-like
            A file about to be written.

        Returns
        -------
        bool
            Whether *path* may be written.
        """
        return os.path.realpath(path) in self._targets

    @contextlib.contextmanager
    def stage(self, path: _PathLike) -> Iterator[Path]:
        """Yield the temporary of declared output *path*; it is committed with the others.

        Parameters
        ----------
        path : path-like
            A declared output file.

        Yields
        ------
        Path
            The temporary file to write.
        """
        key = os.path.realpath(path)
        if self._closed or key not in self._targets:
            raise OutputPathError(f"{os.fspath(path)!r} is not an output of this command")
        target, tmp = self._targets[key], self._temps[key]
        with _errors_name_target(tmp, target):
            yield tmp
        self._written.add(key)

    def commit(self) -> list[Path]:
        """Rename every written output into place (all or none); delete unused temporaries.

        Returns
        -------
        list of Path
            The files written.
        """
        if self._closed:
            return []
        done: list[tuple[Path, Path | None]] = []
        try:
            for key in [k for k in self._targets if k in self._written]:  # declaration order
                target, tmp = self._targets[key], self._temps[key]
                check_output_file(target, self._labels[key])  # again: it may have changed meanwhile
                backup = None
                if os.path.lexists(target):
                    backup = _old_name(target)
                    os.replace(target, backup)
                try:
                    _replace(tmp, target)
                except BaseException:
                    if backup is not None:
                        os.replace(backup, target)
                    raise
                done.append((target, backup))
        except BaseException:
            for target, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is not None:
                        os.replace(backup, target)
                    else:
                        os.unlink(target)
            self.rollback()
            raise
        for _target, backup in done:
            if backup is not None:
                with contextlib.suppress(OSError):
                    os.unlink(backup)
        self.rollback()  # removes the temporaries of outputs that were never written
        return [target for target, _ in done]

    def rollback(self) -> None:
        """Delete every temporary; no declared output is touched."""
        for tmp in self._temps.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
        _remove_created(sorted(set(self._created), key=lambda p: len(p.parts), reverse=True))
        self._closed = True

    def __enter__(self) -> OutputFiles:
        self._token = _TRANSACTION.set(self)
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if self._token is not None:
            _TRANSACTION.reset(self._token)
            self._token = None
        if exc_type is None:
            self.commit()
        else:
            self.rollback()


_TRANSACTION: contextvars.ContextVar[OutputFiles | None] = contextvars.ContextVar(
    "dmeda_output_files", default=None
)


def is_staged(path: _PathLike, suffix: str | None = None) -> bool:
    """Whether :func:`atomic_path` of *path* stages the write (an output of the active transaction).

    Its temporary then exists already (made when the output was declared).

    Parameters
    ----------
    path : path-like
        The file to write.
    suffix : str, optional
        As for :func:`atomic_path`.

    Returns
    -------
    bool
        True if the write goes to the active :class:`OutputFiles`' temporary of *path*.
    """
    txn = _TRANSACTION.get()
    if txn is None:  # the usual case outside a command: no path to resolve
        return False
    target = Path(path)
    return txn.declares(target) and suffix in (None, target.suffix)


def atomic_path(
    path: _PathLike, suffix: str | None = None, create: bool = True
) -> contextlib.AbstractContextManager[Path]:
    """Yield a temporary path beside *path*; rename it onto *path* if the block succeeds.

    The temporary is removed when the block raises, or when the entered block is dropped
    unexited (not by a process forked inside the block: the temporary is its parent's).  If
    *path* is an output of the active :class:`OutputFiles` transaction, the write is staged
    and committed with the others.

    Parameters
    ----------
    path : path-like
        The file to write.
    suffix : str, optional
        Suffix of the temporary (default: that of *path*).
    create : bool
        Create the temporary (empty).  With False, a free name for it is yielded, to be
        created exclusively (``O_CREAT | O_EXCL``, mode ``0o666``: the umask applies) by the
        block; a staged output's temporary exists either way.  A block that raises the
        :class:`FileExistsError` of that creation (naming the temporary) leaves the file of
        that name alone: it is not the toolbox's.

    Returns
    -------
    context manager
        Its block gets the temporary file to write (a :class:`~pathlib.Path`).
    """
    return _AtomicPath(path, suffix, create)


class _AtomicPath:
    """The block of :func:`atomic_path`: a class, not a generator, for it is entered at every
    write (a generator's frame and contextlib's wrapper cost more than writing a small file)."""

    def __init__(self, path: _PathLike, suffix: str | None, create: bool) -> None:
        self._target = path if isinstance(path, Path) else Path(path)
        self._suffix, self._create = suffix, create
        self._staged: contextlib.AbstractContextManager[Path] | None = None
        self._created: list[Path] = []
        self._tmp, self._owner = self._target, -1
        self._open = False  # entered, not exited, not staged: the temporary is this block's
        self._renamed = False  # the block renamed the temporary onto the target itself

    def __enter__(self) -> Path:
        txn = _TRANSACTION.get()
        if txn is not None and is_staged(self._target, self._suffix):
            self._staged = txn.stage(self._target)
            return self._staged.__enter__()
        make = _new_temp_file if self._create else _new_temp_name
        self._tmp = make(self._target, self._suffix, self._created)
        self._owner, self._open = os.getpid(), True
        return self._tmp

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: Any) -> bool:
        if self._staged is not None:
            return bool(self._staged.__exit__(kind, exc, tb))
        self._open, done, another = False, False, False
        try:
            if exc is None:
                if not self._renamed:
                    _replace(self._tmp, self._target, chmod=self._create)  # else the block made it 0o666
                done = True
            elif isinstance(exc, OSError) and _names_temp(exc, [self._tmp]):
                # the block's exclusive creation of the temporary failed: what has its name is not ours
                another = isinstance(exc, FileExistsError) and not self._create
                raise _write_error(exc, self._target) from exc
        finally:
            if not done:
                self._discard(keep=another)
        return False

    def renamed(self) -> None:
        """The block has renamed its temporary onto the target itself (a writer thread that
        ends the file while its caller goes on): leaving the block without an error renames
        nothing; with one, it removes what is left of the temporary, as always."""
        self._renamed = True

    def __del__(self) -> None:
        if getattr(self, "_open", False):  # entered and dropped unexited
            self._open = False
            with contextlib.suppress(OSError):
                self._discard(keep=False)

    def _discard(self, keep: bool) -> None:
        """Remove the temporary (unless *keep*) and the folders made for it; in a forked child
        that drops the block (its copy collected), nothing: the file is the parent's."""
        if os.getpid() != self._owner:
            return
        if not keep and os.path.lexists(self._tmp):
            self._tmp.unlink()
        _remove_created(self._created)


def open_temporary_fd(tmp: _PathLike) -> int:
    """A descriptor of an :func:`atomic_path` temporary open for writing, emptied only if not empty.

    A new temporary is empty and is not truncated: ext4 writes a file that was truncated on open
    out when it is closed (``auto_da_alloc``), about 0.1 ms a megabyte.  A staged one (a declared
    output of :class:`OutputFiles`) is the same file at each write and may hold an earlier one.

    Parameters
    ----------
    tmp : path-like
        The temporary (it exists: :func:`atomic_path` made it).

    Returns
    -------
    int
        A descriptor open for writing at offset 0 of the empty file; the caller closes it.
    """
    fd = os.open(tmp, os.O_WRONLY)
    try:
        if os.fstat(fd).st_size:
            os.ftruncate(fd, 0)
    except BaseException:
        os.close(fd)
        raise
    return fd


def open_temporary(tmp: _PathLike) -> BinaryIO:
    """An :func:`atomic_path` temporary open for binary writing (:func:`open_temporary_fd`).

    Parameters
    ----------
    tmp : path-like
        The temporary.

    Returns
    -------
    BinaryIO
        The file, empty, to be closed by the caller (a ``with`` block).
    """
    return os.fdopen(open_temporary_fd(tmp), "wb")


def atomic_write_bytes(path: _PathLike, data: bytes) -> Path:
    """Write *data* to *path* atomically.

    Parameters
    ----------
    path : path-like
        Target file.
    data : bytes
        Content.

    Returns
    -------
    Path
        *path*.
    """
    # not Path.write_bytes: its truncating open makes ext4 write the file out at the close
    # (auto_da_alloc, about 0.1 ms a megabyte); a new temporary is empty already
    with atomic_path(path) as tmp:
        fd = open_temporary_fd(tmp)
        try:
            write_all(fd, data, tmp)
        finally:
            os.close(fd)
    return Path(path)


def write_all(fd: int, data: Any, name: _PathLike | None = None) -> int:
    """Write all of *data* (a bytes-like object) to the descriptor *fd*.

    Parameters
    ----------
    fd : int
        Open for writing.
    data : bytes-like
        What to write.
    name : path-like, optional
        The file's name, given to an error that names none (a full disk's ``ENOSPC`` names no
        file): an :func:`atomic_path` temporary's is then reported as the user's file.

    Returns
    -------
    int
        The bytes written.

    Raises
    ------
    OSError
        The write failed, or took no bytes (``EIO``: an error, not a loop without end).
    """
    view, done = memoryview(data).cast("B"), 0
    try:
        while done < len(view):
            wrote = os.write(fd, view[done:])
            if wrote <= 0:
                raise OSError(errno.EIO, "the file took no bytes")
            done += wrote
    except OSError as exc:
        if name is not None and exc.filename is None and exc.errno:
            raise OSError(exc.errno, exc.strerror, os.fspath(name)) from exc
        raise
    return done


def atomic_write_text(path: _PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write *text* to *path* atomically.

    Parameters
    ----------
    path : path-like
        Target file.
    text : str
        Content.
    encoding : str
        Text encoding.

    Returns
    -------
    Path
        *path*.
    """
    return atomic_write_bytes(path, text.encode(encoding))
