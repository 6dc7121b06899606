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

import _thread
import contextlib
import ctypes
import os
import threading
import time
import weakref
from collections.abc import Iterator, Mapping
from typing import Any, NoReturn

import numpy as np

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.io import atomic_path, is_staged, open_temporary_fd
from dmeda_ctrl.io import write_all as _write_all  # the tests replace it here

from . import csvwrite
from .csvwrite import CHUNK_BYTES, _Blocks, _prepared, _quoted_name, _refuse_nonfinite

__all__ = ["CSVStream", "WRITER_BLOCK_BYTES"]

#: Buffer size of the writer thread's blocks of rows [bytes] (about 0.1 ms of formatting, so
#: :meth:`CSVStream.close` waits little for the block under way).
WRITER_BLOCK_BYTES = 1 << 17

#: Fewest values left at :meth:`CSVStream.close` that are split between the writer and the closing
#: thread; fewer are left to the writer (formatting them costs less than the closing thread's
#: fresh buffer: its page faults, about 0.1 ms).
_MIN_SPLIT_CELLS = 16384

#: This process's id (the one element), renewed in a child forked by :func:`os.fork`: a test
#: of it costs no system call.
_PROCESS = [os.getpid()]
if hasattr(os, "register_at_fork"):  # POSIX: where there is no fork, there is no child
    os.register_at_fork(after_in_child=lambda: _PROCESS.__setitem__(0, os.getpid()))

#: The dtypes formatted in place (dtype objects: an array's is the same object, found by
#: identity; a scalar type would be converted at every comparison).
_DIRECT = (np.dtype(np.float64), np.dtype(np.int64))

#: The compiled writer's three words at the start of its table (``c/csvstream.h``).
_WORDS = ctypes.c_long * 3

#: The compiled writer's facts (``dmeda_csv_stream_facts``: seven), and the rows it took (the
#: eighth, where ``dmeda_csv_stream_close`` stopped it).
_FACTS = ctypes.c_long * 8

#: Whether the writer may be the compiled one (the tests switch it off to run the Python writer).
_C_WRITER = True


class _Aborted(Exception):
    """Thrown into the temporary file's context: the stream was abandoned (the file goes)."""


def _min_split(stream: CSVStream) -> int:
    """Fewest rows :meth:`CSVStream.close` shares with the writer (:data:`_MIN_SPLIT_CELLS`)."""
    return max(1, _MIN_SPLIT_CELLS // max(1, len(stream.names)))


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
        self._target = atomic_path(path, create=not compiled)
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
        (as it always shares a long rest) and renames the file.  With the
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
        if self._committed >= 0 and self._writer_ends:
            self._close_committed(rows, began)
            return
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
        fd, self._fd = self._writer.file(self._fd), -1
        self._writer.release()
        try:
            try:
                for piece in front + tail:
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
        self._target.__exit__(None, None, None)
        self.stats["bytes"] += self.stats.pop("writer_bytes")
        self.stats.update(rows=rows, tail_rows=rows - mid + max(0, mid - front_start))
        self.stats["close_wait_seconds"] = time.perf_counter() - began

    def _take_from_the_back(self, rows: int) -> tuple[int, list[Any]]:
        """The compiled writer's rest shared with it: the first row of the part this thread
        formats and that part's text.  Little left is all the writer's (stopped here, nothing
        formatted); more, this thread takes a block at a time from the back while the writer
        goes on from the front, until they meet: neither waits for the other, whenever this
        thread begins (after a commit, the writer has gone on meanwhile)."""
        writer = self._writer
        if not isinstance(writer, _CWriter) or (self._committed < 0 and writer.end(rows) == rows):
            return rows, []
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

    def _close_committed(self, rows: int, began: float) -> None:
        """Wait for the writer that :meth:`commit` left the rest and the rename to; what failed is raised."""
        self._writer.stop()
        error = self._writer.error()
        if error is not None:
            self._fail(error)  # it stopped before the rename: the temporary goes
        self._closed = True
        self.stats.update(self._writer.facts())
        renamed, fd = self._writer.renamed(), self._writer.file(-1)
        self._writer.release()
        if renamed > 0:  # closing or renaming the file failed (an errno): the temporary goes
            exc = OSError(renamed, os.strerror(renamed), os.fspath(self._tmp))
            self._target.__exit__(OSError, exc, None)  # raises it as the user's file's
            raise exc
        if renamed == 0:
            self._target.renamed()
        elif fd >= 0:  # not renamed, no error (not reached): closed and renamed here
            os.close(fd)
        self._target.__exit__(None, None, None)
        self.stats["bytes"] += self.stats.pop("writer_bytes")
        self.stats.update(rows=rows, tail_rows=0)
        self.stats["close_wait_seconds"] = time.perf_counter() - began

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


class _CWriter:
    """The compiled writer thread (``c/csvfmt.c``): formats and writes with no Python, no GIL."""

    def __init__(self, stream: CSVStream, lib: Any, block_bytes: int, file: tuple[Any, bool, bytes]) -> None:
        """*file*: the temporary's path, whether it is to be created (else emptied), the header."""
        # the stream's names and columns, not the stream: a reference to it would make a cycle,
        # and a stream dropped unclosed would be aborted only by a cyclic collection (its
        # temporary left meanwhile, its writer busy); the pointers stay valid: this keeps them
        self._names, self._columns, self._min_split = stream.names, stream._columns, _min_split(stream)
        self._lib, self._ready_rows = lib, lib.dmeda_csv_stream_ready
        path, create, header = file
        self._path, name = os.fspath(path), os.fsencode(path)
        if b"\0" in name:  # C would open the name cut at the NUL: another file (as os.open refuses it)
            raise ValueError("embedded null byte")
        per_block = max(1, block_bytes // (csvwrite.MAX_CELL * len(stream.names) + 1))
        self._block_rows = per_block  # also the blocks the closing thread takes from the back
        lead = (len(stream.names), stream._n, int(create), per_block)
        desc, self._desc = csvwrite.column_table(stream._columns, lead)  # kept: C reads the pointers
        self._h: int | None = None
        self._error: BaseException | None = None
        self._taken: int | None = None
        self._final: list[int] | None = None
        self._target_name = b""
        # C stores the handle here too: an interrupt (KeyboardInterrupt) as the call returns,
        # before its result is assigned, cannot leak a writer that would create the file later
        box = ctypes.c_void_p()
        try:
            lib.dmeda_csv_stream_open(desc, name, header, len(header), ctypes.byref(box))
            if not box.value:
                raise MemoryError("the CSV writer thread could not be started (memory or threads)")
            # at the handle: ready (stored here, no call), the writer asleep, its error (either set: a call)
            self._words: Any = _WORDS.from_address(box.value)
            self._h = box.value
        except BaseException:
            if box.value:  # stopped (it creates no file after this), its file closed, freed
                self._h, self._taken = box.value, None
                self.stop(now=True)
                fd = self._facts()[5]
                if fd >= 0:
                    os.close(fd)
                lib.dmeda_csv_stream_free(box.value)
                self._h = None
            raise

    def ready(self, rows: int) -> BaseException | None:
        """Rows ``0 .. rows-1`` are final; what stopped the writer, if it stopped.

        The writer spins on the word of ready rows: storing it is enough, unless it sleeps
        (then it is woken) or has stopped (then its error is read).
        """
        words = self._words
        words[0] = rows
        if (words[1] or words[2]) and self._ready_rows(self._h, rows):
            self._read_error()
        return self._error

    def end(self, rows: int) -> int:
        """The table ends after *rows*: all that is left is the writer's if it is little (then it
        is also stopped here, and its facts read, in the same call: returns *rows*), else it is
        shared (:meth:`steal`: returns -1)."""
        out = _FACTS()
        answer = int(self._lib.dmeda_csv_stream_close(self._h, rows, self._min_split, out))
        if answer == rows:
            self._taken, self._final = int(out[7]), list(out[:7])
        return answer

    def steal(self) -> int:
        """The first row of the last block the writer has not taken, now the caller's (-1: none left)."""
        return int(self._lib.dmeda_csv_stream_steal(self._h, self._block_rows))

    def commit(self, rows: int, target: bytes) -> int:
        """The table ends after *rows*: the writer takes all that is left, then closes the file
        and renames it onto *target* (returns *rows*), or, if much is left, shares it
        (:meth:`steal`: returns -1)."""
        self._target_name = target  # C keeps the pointer: kept here until the handle is freed
        return int(self._lib.dmeda_csv_stream_commit(self._h, rows, self._min_split, target))

    def failed(self) -> bool:
        """Whether the writer has stopped on an error (its error word: no call)."""
        return bool(self._words[2])

    def error_now(self) -> BaseException | None:
        """What stopped the writer so far (its error word, read with no call unless it is set)."""
        if self._error is None and self._words[2]:
            self._read_error()
        return self._error

    def renamed(self) -> int:
        """How the commit's rename went, once stopped: 0 done, an errno (closing or renaming
        failed), -1 not done."""
        return self._facts()[6] if self._h is not None else -1

    def stop(self, now: bool = False) -> int:
        if self._h is not None and self._taken is None:
            self._taken = int(self._lib.dmeda_csv_stream_stop(self._h, int(now)))
        return self._taken or 0

    def _facts(self) -> list[int]:
        """The writer's state (read once it is stopped: it changes no more)."""
        if self._final is not None:
            return self._final
        out = _FACTS()
        self._lib.dmeda_csv_stream_facts(self._h, out)
        if self._taken is not None:
            self._final = list(out[:7])
        return list(out[:7])

    def file(self, fd: int) -> int:
        """The descriptor of the file the writer opened (-1: none), once it is stopped."""
        return self._facts()[5] if self._h is not None else -1

    def error(self) -> BaseException | None:
        """What stopped the writer: reported by :meth:`ready`, or read once it is stopped."""
        if self._error is None and self._h is not None and self._taken is not None:
            self._read_error()
        return self._error

    def _read_error(self) -> None:
        err, bad, *_ = self._facts()
        if err == -1:
            row, col = divmod(bad, len(self._names))
            try:
                _refuse_nonfinite(self._names, self._columns, row, col)
            except DivergenceError as exc:
                self._error = exc
        elif err == -2:
            self._error = MemoryError("the CSV writer thread could not allocate its scratch space")
        elif err > 0:  # opening or writing the temporary: reported as the user's file
            self._error = OSError(err, os.strerror(err), self._path)

    def facts(self) -> dict[str, Any]:
        _, _, written, batches, cpu_ns, *_ = self._facts()
        return {
            "writer": "compiled",
            "writer_bytes": written,
            "batches": batches,
            "writer_cpu_seconds": cpu_ns * 1e-9,
        }

    def release(self) -> None:
        if self._h is not None:
            self.error()  # kept: the facts go with the handle
            self._words = None  # they go with the handle
            self._lib.dmeda_csv_stream_free(self._h)
            self._h = None


class _PythonWriter:
    """A Python writer thread around the formatter (non-numeric columns, or no compiled library)."""

    def __init__(self, stream: CSVStream, blocks: _Blocks) -> None:
        # a weak reference: the thread must not keep a dropped stream alive (its __del__ aborts)
        self._stream, self._blocks = weakref.ref(stream), blocks
        self._min_split = _min_split(stream)
        self._cond = threading.Condition()
        # rows [0, _taken) are the writer's (written, or its current block while _busy); it
        # takes none at or beyond _limit (close() formats those)
        self._ready, self._taken, self._busy, self._limit = 0, 0, False, stream._n
        self._stop = False
        self._error: BaseException | None = None
        self._facts: dict[str, Any] = {
            "writer": "python",
            "writer_bytes": 0,
            "batches": 0,
            "writer_cpu_seconds": 0.0,
        }
        # not threading.Thread: its start() waits until the new thread runs, milliseconds on
        # a busy machine; the writer needs no join (close/abort wait for its block only)
        _thread.start_new_thread(self._work, ())

    def ready(self, rows: int) -> BaseException | None:
        with self._cond:
            self._ready = rows
            self._cond.notify_all()
        return self._error

    def split(self, rows: int) -> int:
        """Leave the writer the first half of rows ``_taken:rows`` (all final); the middle row."""
        with self._cond:
            start = self._taken
            mid = start + (rows - start) // 2 if rows - start >= self._min_split else start
            self._ready, self._limit = max(self._ready, mid), mid
            self._cond.notify_all()
            return mid

    def stop(self, now: bool = False) -> int:
        """Take no new block; wait until the current one is written."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
            while self._busy:
                self._cond.wait()
            return self._taken

    def error(self) -> BaseException | None:
        return self._error

    def facts(self) -> dict[str, Any]:
        return dict(self._facts)

    def file(self, fd: int) -> int:
        """The stream's own descriptor *fd* (this writer appends to it)."""
        return fd

    def release(self) -> None:
        return None

    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._stop and min(self._ready, self._limit) <= self._taken:
                    self._cond.wait()
                if self._stop:
                    return
                r0 = self._taken
                r1 = min(self._ready, self._limit, r0 + self._blocks.per_block)
                self._taken, self._busy = r1, True
            cpu, stream = time.thread_time(), self._stream()
            try:
                if stream is not None:  # else dropped while this block was taken: nobody reads on
                    for piece in stream._pieces(r0, r1, self._blocks):
                        self._facts["writer_bytes"] += _write_all(stream._fd, piece)
                    self._facts["batches"] += 1
            except BaseException as exc:  # noqa: BLE001 - handed to the producer (rows_ready/close)
                self._error = exc
            with self._cond:  # the block is done before this thread may return or drop the stream:
                self._facts["writer_cpu_seconds"] += time.thread_time() - cpu
                self._busy = False  # an abort waits for this (the stream's __del__ too, maybe
                self._cond.notify_all()  # on this very thread when its reference is the last)
            if stream is None or self._error is not None:
                return
            del stream  # not kept while waiting for rows: a dropped stream is collected, aborted
