"""The CSV of a run written while it steps: a writer thread beside the stepping loop.

:class:`CSVStream` formats the rows a run has finished (:meth:`CSVStream.rows_ready`) on a
second thread and appends them to a temporary file; :meth:`CSVStream.close` shares what is left
between that thread and the caller and renames the file into place, byte for byte
:func:`~dmeda_ctrl.fmu.csvwrite.csv_bytes` of the rows.  With the compiled formatter and
float64/int64 columns (a run's record arrays) the writer is a C thread of the formatter's library
(``c/csvfmt.c``, ``c/csvstream.h``): it formats and writes without Python, so it never holds the
GIL the stepping loop needs between its chunks.  Those threads are pooled (a closed table's
thread waits for the next one) and spin a while before they sleep, so neither a table nor a
block of rows costs a thread's start or a wake-up between CPUs; rows are handed over by
storing their count in a word of the writer's table, which it spins on (no foreign call,
unless it sleeps or has stopped).  :meth:`CSVStream.commit` leaves that thread the last rows
and the end of the file (closing it, renaming it into place) while the caller goes on: a run
builds its result meanwhile, and :meth:`CSVStream.close` only waits for what is not done.
Otherwise the writer is a Python thread around the same formatter (or the ``repr`` fallback).

A process forked while a stream is open leaves it alone: there, dropping or aborting it
neither removes the parent's temporary nor waits for the parent's writer, and saying rows
ready or closing it is refused (the writer's lock may have been held at the fork, for ever
in the child).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator, Mapping
from typing import Any, NoReturn, cast

import numpy as np

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.io import atomic_path, is_staged, open_temporary_fd
from dmeda_ctrl.io import write_all as _write_all  # the tests replace it here

from . import csvwrite
from .csvthreads import _CWriter, _PythonWriter
from .csvwrite import CHUNK_BYTES, _Blocks, _prepared, _quoted_name, _refuse_nonfinite

__all__ = ["CSVStream", "WRITER_BLOCK_BYTES"]

#: Buffer size of the writer thread's blocks of rows [bytes] (about 0.1 ms of formatting, so
#: :meth:`CSVStream.close` waits little for the block under way).
WRITER_BLOCK_BYTES = 1 << 17

#: This process's id (the one element), renewed in a child forked by :func:`os.fork`: a test
#: of it costs no system call.
_PROCESS = [os.getpid()]
if hasattr(os, "register_at_fork"):  # POSIX: where there is no fork, there is no child
    os.register_at_fork(after_in_child=lambda: _PROCESS.__setitem__(0, os.getpid()))

#: The dtypes formatted in place (dtype objects: an array's is the same object, found by
#: identity; a scalar type would be converted at every comparison).
_DIRECT = (np.dtype(np.float64), np.dtype(np.int64))

#: Whether the writer may be the compiled one (the tests switch it off to run the Python writer).
_C_WRITER = True


class _Aborted(Exception):
    """Thrown into the temporary file's context: the stream was abandoned (the file goes)."""


class CSVStream:
    """The CSV of :func:`~dmeda_ctrl.fmu.csvwrite.csv_bytes` written while its columns fill.

    The columns are arrays of the table's full length, filled row by row in order (the record
    arrays of a run).  :meth:`rows_ready` says how many leading rows are final; the writer
    thread formats them, a block of at most :data:`WRITER_BLOCK_BYTES` at a time, and appends
    them to a temporary file beside *path*.  :meth:`close` shares what is left with the writer
    (the writer the first half, the calling thread the second, and whatever the writer has not
    begun of its half when that is done), appends it and renames the file into place;
    :meth:`abort` stops the writer and removes the temporary.  The text is byte for byte that
    of :func:`~dmeda_ctrl.fmu.csvwrite.csv_bytes` of the first *rows* rows.  A NaN or infinity
    is refused when its block is formatted, before any of its text is written: the stream stops
    and :meth:`close` (or the next :meth:`rows_ready`) raises
    :class:`~dmeda_ctrl.errors.DivergenceError` with the temporary removed.

    Parameters
    ----------
    path : path
        Target ``.csv`` file (written through :func:`dmeda_ctrl.io.atomic_path`).
    columns : mapping
        Column name -> 1-D array, all of the same length (the most rows the table can have).
    chunk_bytes : int, optional
        Buffer size of a block of rows [bytes] (default :data:`~dmeda_ctrl.fmu.csvwrite.CHUNK_BYTES`).

    Attributes
    ----------
    stats : dict
        After :meth:`close`: ``rows``, ``bytes``, ``batches`` (blocks the writer formatted),
        ``writer`` (``"compiled"`` or ``"python"``), ``writer_cpu_seconds`` (CPU time of the
        writer thread), ``tail_rows`` (rows :meth:`close` formatted itself),
        ``open_seconds`` (wall time of the constructor: the temporary, the header, the writer's
        start) and ``close_wait_seconds`` (wall time of :meth:`close`).

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> t, y = np.zeros(3), np.zeros(3)
    >>> path = os.path.join(tempfile.mkdtemp(), "run.csv")
    >>> stream = CSVStream(path, {"time": t, "y": y})
    >>> t[0], y[0] = 0.0, 0.5
    >>> stream.rows_ready(1)                   # row 0 is final: the writer may format it
    >>> t[1], y[1] = 0.1, -0.0
    >>> stream.close(2)                        # the table has two rows (the third stays unused)
    >>> open(path).read()
    'time,y\\n0.0,0.5\\n0.1,-0.0\\n'
    """

    def __init__(
        self, path: str | os.PathLike[str], columns: Mapping[str, Any], chunk_bytes: int | None = None
    ) -> None:
        began = time.perf_counter()
        self.names = list(columns)
        self._columns = [np.asarray(v) for v in columns.values()]
        self._n = self._columns[0].size if self._columns else 0
        # float64/int64 columns are formatted in place; others are converted block by block
        self._direct = True
        for a in self._columns:  # one pass (this is on the stepping's path)
            if a.ndim != 1:
                raise ValueError("CSV columns must be 1-D")
            if a.size != self._n:
                raise ValueError(f"CSV columns differ in length: {sorted({a.size for a in self._columns})}")
            if a.dtype not in _DIRECT:
                self._direct = False
        writer_bytes = min(CHUNK_BYTES if chunk_bytes is None else int(chunk_bytes), WRITER_BLOCK_BYTES)
        # the closing thread's formatters of the tail and of the writer's rest (each its own
        # buffer), made when close() has rows to format
        self._chunk_bytes = chunk_bytes
        self._spare: list[_Blocks | None] = [None, None]
        self._ready, self._closed, self._pid = 0, False, os.getpid()
        self.stats: dict[str, Any] = {"rows": 0, "bytes": 0, "batches": 0, "writer_cpu_seconds": 0.0}
        lib = csvwrite._library()
        compiled = _C_WRITER and self._direct and not isinstance(lib, str)
        # the compiled writer creates the file itself, off this thread's path (a staged output's
        # temporary exists: it is emptied, not created)
        create = not is_staged(path)
        self._path, self._staged, self._committed, self._writer_ends = path, not create, -1, False
        self._target: Any = atomic_path(path, create=not compiled)  # renamed() marks the writer's rename
        tmp = self._target.__enter__()
        self._tmp, self._fd = tmp, -1
        try:
            header = (",".join(_quoted_name(k) for k in self.names) + "\n").encode()
            if compiled:
                file = (tmp, create, header)
                self._writer: _CWriter | _PythonWriter = _CWriter(self, lib, writer_bytes, file)
            else:
                self._fd = open_temporary_fd(tmp)
                self.stats["bytes"] = _write_all(self._fd, header)
                self._writer = _PythonWriter(self, _Blocks(self.names, writer_bytes, self._n))
        except BaseException as exc:
            if self._fd >= 0:
                os.close(self._fd)  # before the temporary goes
            self._target.__exit__(type(exc), exc, exc.__traceback__)
            raise
        self.stats["open_seconds"] = time.perf_counter() - began

    def __enter__(self) -> CSVStream:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._closed:
            self.abort()

    def __del__(self) -> None:
        # a stream dropped unclosed: its writer must stop before the columns it reads can go
        # (in a forked child the table and its writer are the parent's: left alone)
        if not getattr(self, "_closed", True) and getattr(self, "_pid", None) == os.getpid():
            with contextlib.suppress(Exception):
                self.abort()

    def rows_ready(self, rows: int) -> None:
        """Rows ``0 .. rows-1`` are final: the writer may format them.

        Parameters
        ----------
        rows : int
            Leading rows that will not change any more.

        Raises
        ------
        DivergenceError, OutputWriteError, OutputPathError
            What stopped the writer: a non-finite value, or a failed write or creation of the
            file (reported as one of the user's file: ``cannot write 'run.csv': ...``).
        ValueError
            The stream is closed or aborted (its writer is gone), or this is a process
            forked from the one that opened it.
        """
        # called after every chunk of a run's steps: one cheap test (not os.getpid(), a system call)
        if self._closed or self._pid != _PROCESS[0]:
            self._check_owner()
            raise ValueError("the CSV stream is closed")
        rows = min(int(rows), self._n)
        if rows > self._ready:
            self._ready = rows
            error = self._writer.ready(rows)
        else:
            error = self._writer.error()
        if error is not None:
            self._fail(error)

    def commit(self, rows: int) -> None:
        """End the table after *rows* rows and keep it, without waiting: :meth:`close` completes it.

        The compiled writer formats what is left, closes the file and renames it into place on
        its own thread while the caller goes on (a run builds its result meanwhile); the rename
        is the commit: an :meth:`abort` after it leaves the whole table in place.  When much is
        left, the writer goes on from the front and :meth:`close` takes the rest from the back
        (as it always shares a long rest) and renames the file, unless little is left by then:
        that is the writer's too, the rename included.  With the
        Python writer, or a target staged by an :class:`~dmeda_ctrl.io.OutputFiles`
        transaction, nothing happens here: :meth:`close` does it all.

        Parameters
        ----------
        rows : int
            Rows of the table (all final: at least those said ready, at most the columns' length).

        Raises
        ------
        DivergenceError, OutputWriteError, OutputPathError
            What stopped the writer already (the temporary is removed).
        ValueError
            As :meth:`close`.
        """
        rows = self._check_rows(rows)
        if self._staged or not isinstance(self._writer, _CWriter) or self._committed >= 0:
            return
        self._committed = self._ready = rows
        self._writer_ends = self._writer.commit(rows, os.fsencode(self._path)) == rows
        error = self._writer.error_now()
        if error is not None:
            self._fail(error)

    def close(self, rows: int) -> None:
        """End the table after *rows* rows: format what the writer has not taken, rename into place.

        Parameters
        ----------
        rows : int
            Rows of the table (at least those said ready, at most the columns' length).

        Raises
        ------
        DivergenceError, OutputWriteError, OutputPathError
            What stopped the writer or the rest (the first non-finite row is named; a failed
            write is reported as one of the user's file); the temporary is removed.
        ValueError
            *rows* outside the ready rows and the columns' length.
        """
        began, rows = time.perf_counter(), self._check_rows(rows)
        try:  # what the writer has not taken is shared: this thread formats its part
            if isinstance(self._writer, _CWriter):
                mid, tail = self._take_from_the_back(rows)
            else:
                mid = self._writer.split(rows)
                tail = self._text(mid, rows, 0)
            front_start = self._writer.stop()  # what it has not taken of its part: formatted here too
            front = self._text(front_start, mid, 1)
        except DivergenceError:
            self.abort()
            self._refuse_first_nonfinite(rows)  # the table's first, wherever it was met
            raise
        except BaseException:
            self.abort()
            raise
        error = self._writer.error()
        if error is not None:
            self._fail(error)
        self._closed = True  # no abort() follows: the writer is freed here, whatever fails next
        self.stats.update(self._writer.facts())
        renamed, fd = self._writer.renamed(), self._writer.file(self._fd)
        self._fd = -1
        self._writer.release()
        if renamed > 0:  # the committed writer's close or rename failed (an errno): the temporary goes
            exc = OSError(renamed, os.strerror(renamed), os.fspath(self._tmp))
            self._target.__exit__(OSError, exc, None)  # raises it as the user's file's
            raise exc
        if renamed == 0:  # the committed writer closed and renamed the file
            self._target.renamed()
        else:
            self._write_rest(fd, front + tail)
        self._target.__exit__(None, None, None)
        self.stats["bytes"] += self.stats.pop("writer_bytes")
        self.stats.update(rows=rows, tail_rows=rows - mid + max(0, mid - front_start))
        self.stats["close_wait_seconds"] = time.perf_counter() - began

    def _take_from_the_back(self, rows: int) -> tuple[int, list[Any]]:
        """The compiled writer's rest shared with it: the first row of the part this thread
        formats and that part's text.  Little left is all the writer's (stopped here, nothing
        formatted); more, this thread takes a block at a time from the back while the writer
        goes on from the front, until they meet: neither waits for the other, whenever this
        thread begins (after a commit, the writer has gone on meanwhile: what it has not taken is
        asked again, and if it is little now, it is the writer's after all)."""
        writer = cast(_CWriter, self._writer)  # close() comes here with the compiled writer only
        if self._committed < 0:
            ends = writer.end(rows) == rows
        elif not self._writer_ends:  # shared at the commit: what is left now may be little
            ends = self._writer_ends = writer.commit(rows, os.fsencode(self._path)) == rows
        else:
            ends = True
        if ends:
            return rows, []  # all the writer's (and a commit's rename: close() reads how it went)
        blocks, end = [], rows
        while not writer.failed() and (first := writer.steal()) >= 0:  # failed: reported after
            blocks.append(self._text(first, end, 0, copy=True))
            end = first
        return end, [piece for block in reversed(blocks) for piece in block]

    def _refuse_first_nonfinite(self, rows: int) -> None:
        """Raise :class:`DivergenceError` at the table's first non-finite value (none: return)."""
        first: tuple[int, int] | None = None
        for j, column in enumerate(self._columns):
            if column.dtype.kind != "f":
                continue
            finite = np.isfinite(column[:rows])
            if not finite.all():
                row = int(np.argmin(finite))
                if first is None or row < first[0]:
                    first = (row, j)
        if first is not None:
            _refuse_nonfinite(self.names, self._columns, *first)

    def _check_rows(self, rows: int) -> int:
        """*rows* as an int, if this process's open stream can end there (else aborted, ValueError)."""
        self._check_owner()
        if self._closed:
            raise ValueError("the CSV stream is closed")
        rows = int(rows)
        if not self._ready <= rows <= self._n or 0 <= self._committed != rows:
            self.abort()
            said = (
                f"{self._committed} were committed" if self._committed >= 0 else f"{self._ready} are written"
            )
            raise ValueError(f"a table of {rows} rows: {said}, {self._n} at most")
        return rows

    def _write_rest(self, fd: int, pieces: list[Any]) -> None:
        """Append the closing thread's *pieces* and close the file (a failure: as the user's file's)."""
        try:
            try:
                for piece in pieces:
                    self.stats["bytes"] += _write_all(fd, piece)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.close(fd)
                raise
            os.close(fd)  # once: the descriptor is gone even when this fails
        except BaseException as exc:
            named = self._about_file(exc)
            self._target.__exit__(type(named), named, exc.__traceback__)  # raises it as the user's file's
            raise

    def abort(self) -> None:
        """Stop the writer and remove the temporary (nothing is left of the table).

        In a process forked from the one that opened the stream, nothing: the table, its
        temporary and its writer are the parent's.
        """
        if os.getpid() != self._pid:
            return
        self._abandon(_Aborted("the CSV stream was abandoned"))

    def _fail(self, error: BaseException) -> NoReturn:
        """Abort on the writer's *error* and raise it (a failed write as one about the user's file)."""
        error = self._about_file(error)
        self._abandon(error)  # raises the error naming the user's file, if it names the temporary
        raise error

    def _about_file(self, exc: BaseException) -> BaseException:
        """A failed write on the file's descriptor (no name: a full disk, an I/O error) as one
        naming the temporary, which the temporary's context reports as the user's file."""
        if type(exc) is OSError and exc.errno and exc.filename is None:  # not an OSError subclass
            return OSError(exc.errno, exc.strerror, os.fspath(self._tmp))
        return exc

    def _abandon(self, cause: BaseException) -> None:
        """Stop the writer, close the file, remove the temporary (*cause* thrown into its context)."""
        self._writer.stop(now=True)
        fd, self._fd = self._writer.file(self._fd), -1
        self._writer.release()
        if self._closed:
            return
        self._closed = True
        if fd >= 0:
            with contextlib.suppress(OSError):  # the table goes anyway: its close's error must not keep it
                os.close(fd)
        with contextlib.suppress(_Aborted):
            self._target.__exit__(type(cause), cause, cause.__traceback__)

    def _check_owner(self) -> None:
        if os.getpid() != self._pid:
            raise ValueError(f"the CSV stream was opened by process {self._pid} (this is a forked child)")

    def _append(self, piece: Any) -> int:
        """Write *piece* at the end of the file (the Python writer's blocks): the bytes written."""
        return _write_all(self._fd, piece)

    def _text(self, r0: int, r1: int, spare: int, copy: bool = False) -> list[Any]:
        """The text of rows ``r0:r1`` kept until written, by the closing thread's formatter
        *spare* (0 the tail's, 1 the rest's): its buffer itself if it is one block (unless *copy*:
        the buffer is used again before the text is written)."""
        if r1 <= r0:
            return []
        blocks = self._spare[spare]
        if blocks is None:
            blocks = self._spare[spare] = _Blocks(self.names, self._chunk_bytes, self._n)
        if r1 - r0 <= blocks.per_block and not copy:
            return list(self._pieces(r0, r1, blocks))
        return [bytes(p) for p in self._pieces(r0, r1, blocks)]  # the buffer is reused: copies

    def _pieces(self, r0: int, r1: int, blocks: _Blocks) -> Iterator[Any]:
        """The text of rows ``r0:r1`` (formatted in place, or converted first)."""
        if r1 <= r0:
            return iter(())
        if self._direct:
            return blocks.rows(self._columns, True, r0, r1)
        arrays, numeric = _prepared(dict(zip(self.names, (c[r0:r1] for c in self._columns))))
        return blocks.rows(arrays, numeric, 0, r1 - r0, row0=r0)
