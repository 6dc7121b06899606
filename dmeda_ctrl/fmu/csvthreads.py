"""The writer threads of :class:`~dmeda_ctrl.fmu.csvstream.CSVStream` (used by it only).

:class:`_CWriter` wraps a compiled writer thread of the formatter's library (``c/csvfmt.c``,
``c/csvstream.h``): it formats and appends the rows said ready with no Python and no GIL; rows
are handed over by storing their count in a word of the writer's table, and the end of the
table is a commit (the writer ends the file and renames it), or a rest shared with the closing
thread, which takes blocks from the back.  :class:`_PythonWriter` is a Python thread around the
same formatter (columns that must be converted, or no compiled library), whose rest the
closing thread splits in halves.
"""

from __future__ import annotations

import _thread
import ctypes
import os
import threading
import time
import weakref
from typing import Any

from dmeda_ctrl.errors import DivergenceError

from . import csvwrite
from .csvwrite import _Blocks, _refuse_nonfinite

__all__: list[str] = []  # private to fmu.csvstream

# A writer's *stream* is its CSVStream (not imported here: csvstream imports this module), of
# which it reads ``names``, ``_columns`` and ``_n`` and, the Python writer, calls ``_pieces``
# and ``_append``.

#: Fewest values left at :meth:`CSVStream.close` that are shared between the writer and the
#: closing thread; fewer are left to the writer (formatting them costs less than the closing
#: thread's fresh buffer: its page faults, about 0.1 ms).
_MIN_SPLIT_CELLS = 16384

#: The compiled writer's three words at the start of its table (``c/csvstream.h``).
_WORDS = ctypes.c_long * 3

#: The compiled writer's facts (``dmeda_csv_stream_facts``: seven), and the rows it took (the
#: eighth, where ``dmeda_csv_stream_close`` stopped it).
_FACTS = ctypes.c_long * 8


def _min_split(stream: Any) -> int:
    """Fewest rows :meth:`CSVStream.close` shares with the writer (:data:`_MIN_SPLIT_CELLS`)."""
    return max(1, _MIN_SPLIT_CELLS // max(1, len(stream.names)))


class _CWriter:
    """The compiled writer thread (``c/csvfmt.c``): formats and writes with no Python, no GIL."""

    def __init__(self, stream: Any, lib: Any, block_bytes: int, file: tuple[Any, bool, bytes]) -> None:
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
        if self._error is None and self.failed():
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

    def __init__(self, stream: Any, blocks: _Blocks) -> None:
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

    def renamed(self) -> int:
        """-1: this writer renames nothing (:meth:`CSVStream.close` does)."""
        return -1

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
                        self._facts["writer_bytes"] += stream._append(piece)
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
