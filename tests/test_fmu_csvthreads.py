"""The writer threads of streamed CSV tables (dmeda_ctrl.fmu.csvthreads and the compiled
writer of fmu/c/csvstream.h): which writer a table takes, their start, their pool of parked
threads, their wake-ups, their failures, a fork, an interrupt and a stream dropped or collected
while a writer works."""

from __future__ import annotations

import os
import time

import dmeda_csv_test_tables as tables  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.fmu import csvstream, csvthreads, csvwrite


def test_a_stream_that_cannot_start_its_python_writer_closes_its_file_and_leaves_nothing(
    tmp_path, monkeypatch
):
    import gc
    import warnings

    def refuse(*args):
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(csvstream, "_C_WRITER", False)
    monkeypatch.setattr(csvthreads._thread, "start_new_thread", refuse)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always", ResourceWarning)
        with pytest.raises(RuntimeError, match="can't start new thread"):
            csvstream.CSVStream(tmp_path / "run.csv", {"time": np.zeros(3)})
        gc.collect()
    assert list(tmp_path.iterdir()) == []
    assert not [w for w in seen if issubclass(w.category, ResourceWarning)]


def test_a_stream_whose_compiled_writer_cannot_start_closes_its_file_and_leaves_nothing(
    tmp_path, monkeypatch
):
    lib = csvwrite._library()
    if isinstance(lib, str):
        pytest.fail(f"the compiled CSV formatter is unavailable: {lib}")
    monkeypatch.setattr(lib, "dmeda_csv_stream_open", lambda *args: None)
    with pytest.raises(MemoryError, match="the CSV writer thread could not be started"):
        csvstream.CSVStream(tmp_path / "run.csv", {"time": np.zeros(3)})
    assert list(tmp_path.iterdir()) == []


def test_numeric_columns_take_the_compiled_writer_others_the_python_one(tmp_path, writer):
    full = tables.table(300, seed=9)
    direct = tables.filled_in_chunks(
        tmp_path / "a.csv", {k: v.astype(np.float64) for k, v in full.items()}, 100, 300
    )
    converted = tables.filled_in_chunks(tmp_path / "b.csv", full, 100, 300)  # an int32 column: converted
    assert direct.stats["writer"] == ("compiled" if writer == "compiled" else "python")
    assert converted.stats["writer"] == "python"
    assert (tmp_path / "a.csv").read_bytes() == csvwrite.csv_bytes(
        {k: v.astype(np.float64) for k, v in full.items()}
    )


def test_a_write_that_takes_no_bytes_is_an_error_not_a_loop(monkeypatch):
    monkeypatch.setattr(csvstream.os, "write", lambda fd, data: 0)
    with pytest.raises(OSError, match="the file took no bytes"):
        csvstream._write_all(1, b"abc")


def _os_threads() -> int:
    return len(os.listdir("/proc/self/task"))


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in /proc")
def test_writer_threads_are_reused_and_at_most_four_wait(tmp_path):
    """Ten tables at once take ten writer threads; closed, four stay parked for the next tables
    (a table no longer costs a thread's start and join) and the rest end. Each file is exact."""
    if csvwrite.formatter_status() != "compiled":
        pytest.fail(f"the compiled CSV formatter is unavailable: {csvwrite.formatter_status()}")
    full = tables.table(2000, seed=21)
    full = {k: v.astype(np.float64) for k, v in full.items()}  # numeric: the compiled writer
    want = csvwrite.csv_bytes(full)
    for stream in [csvstream.CSVStream(tmp_path / "warm.csv", full) for _ in range(4)]:
        stream.close(2000)  # four threads parked
    before = _os_threads()
    streams = [csvstream.CSVStream(tmp_path / f"r{i}.csv", full, chunk_bytes=4096) for i in range(10)]
    for s in streams:
        s.rows_ready(2000)
    assert _os_threads() == before + 6  # four parked ones taken, six started
    for s in streams:
        s.close(2000)
    deadline = time.monotonic() + 10
    while _os_threads() > before and time.monotonic() < deadline:
        time.sleep(0.01)
    assert _os_threads() == before  # the six beyond MAX_PARKED ended
    assert all((tmp_path / f"r{i}.csv").read_bytes() == want for i in range(10))
    again = csvstream.CSVStream(tmp_path / "again.csv", full)
    assert _os_threads() == before  # a parked thread took it
    again.close(2000)
    assert (tmp_path / "again.csv").read_bytes() == want


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_forked_child_leaves_the_parents_table_alone_and_streams_its_own(tmp_path, writer):
    """A child forked while a table is open: dropping or aborting the parent's stream there
    neither removes the parent's temporary nor waits for a writer the child does not have;
    saying rows ready or closing it there is refused; a table of its own is written (its
    writer pool starts empty)."""
    import gc

    full = tables.numeric(3000, seed=5)
    want = csvwrite.csv_bytes(full)
    stream = csvstream.CSVStream(tmp_path / "parent.csv", full, chunk_bytes=2000)
    assert isinstance(stream._writer, csvstream._CWriter) == (writer == "compiled")
    stream.rows_ready(1000)
    pid = os.fork()
    if pid == 0:  # the child: any failure is its exit code
        code = 1
        try:
            with pytest.raises(ValueError, match="opened by process"):
                stream.rows_ready(2000)  # the writer's lock: perhaps held at the fork, for ever here
            with pytest.raises(ValueError, match="opened by process"):
                stream.close(3000)
            stream.abort()
            mine = csvstream.CSVStream(tmp_path / "child.csv", full)
            mine.rows_ready(3000)
            mine.close(3000)
            code = 0 if (tmp_path / "child.csv").read_bytes() == want else 2
            del stream
            gc.collect()
        finally:
            os._exit(code)
    deadline = time.monotonic() + 60
    while (done := os.waitpid(pid, os.WNOHANG)) == (0, 0) and time.monotonic() < deadline:
        time.sleep(0.01)
    if done == (0, 0):
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        pytest.fail("the child hung")
    assert os.waitstatus_to_exitcode(done[1]) == 0
    stream.close(3000)
    assert (tmp_path / "parent.csv").read_bytes() == want


def test_the_compiled_writer_creates_the_file_itself_and_a_failure_there_names_the_users_file(
    tmp_path, monkeypatch
):
    """The temporary is created by the writer thread (O_EXCL): a name that exists already is
    refused at the next call, as an error about the user's file (never the temporary's name),
    and the file of that name, not the toolbox's, stays."""
    from dmeda_ctrl.errors import OutputPathError
    from dmeda_ctrl.io import temporaries

    if csvwrite.formatter_status() != "compiled":
        pytest.fail(f"the compiled CSV formatter is unavailable: {csvwrite.formatter_status()}")
    full = tables.numeric(500, seed=2)
    stream = csvstream.CSVStream(tmp_path / "ok.csv", full)
    assert stream._fd == -1  # nothing opened on this thread
    stream.close(500)
    assert (tmp_path / "ok.csv").read_bytes() == csvwrite.csv_bytes(full)
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "ok.csv").stat().st_mode & 0o777 == 0o666 & ~umask  # as any new file's
    monkeypatch.setattr(temporaries.os, "urandom", lambda n: b"\x01" * n)
    taken = tmp_path / f".run.csv.dmeda-tmp-{os.getpid()}-{'01' * 6}.csv"
    taken.write_text("another's")
    stream = csvstream.CSVStream(tmp_path / "run.csv", full)
    with pytest.raises(OutputPathError, match=r"cannot write '.*run\.csv': File exists") as err:
        stream.rows_ready(250)  # raises if the writer has failed by now, else the close does
        stream.close(500)
    assert "dmeda-tmp" not in str(err.value)
    assert not (tmp_path / "run.csv").exists()
    assert taken.read_text() == "another's"  # not the toolbox's file: left alone


@pytest.mark.skipif(not hasattr(os, "fork"), reason="sets RLIMIT_FSIZE (POSIX)")
def test_a_failed_block_write_of_the_compiled_writer_reaches_the_producer_and_leaves_nothing(tmp_path):
    """A file size limit (RLIMIT_FSIZE, 64 KiB) makes the writer's block write fail after the
    header: EFBIG at the next call, the temporary removed."""
    import resource

    if csvwrite.formatter_status() != "compiled":
        pytest.fail(f"the compiled CSV formatter is unavailable: {csvwrite.formatter_status()}")
    full = tables.numeric(4000, seed=3)  # about 300 KB of text
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (1 << 16, hard))
    try:
        stream = csvstream.CSVStream(tmp_path / "r.csv", full, chunk_bytes=1 << 15)
        with pytest.raises(
            OSError, match=r"cannot write .*r\.csv.: File too large"
        ):  # at a later chunk, or at the close
            for rows in range(100, 4001, 100):
                stream.rows_ready(rows)
                time.sleep(1e-3)
            stream.close(4000)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    stream.abort()
    assert list(tmp_path.iterdir()) == []


def test_a_stream_dropped_while_the_python_writer_formats_its_block_is_aborted_by_that_writer(
    tmp_path, monkeypatch
):
    """The writer's own reference is the last one: released after its block, the stream's
    __del__ (an abort) runs on the writer thread and must not wait for that very block (it did,
    forever, and the temporary stayed)."""
    import threading

    monkeypatch.setattr(csvstream, "_C_WRITER", False)
    stream = csvstream.CSVStream(tmp_path / "r.csv", tables.table(2000, seed=14))
    blocks = stream._writer._blocks
    rows, started, go = blocks.rows, threading.Event(), threading.Event()

    def held_rows(*args, **kwargs):
        started.set()
        go.wait(30)
        yield from rows(*args, **kwargs)

    blocks.rows = held_rows
    stream.rows_ready(100)
    assert started.wait(30)  # the writer holds the stream (a strong reference) in its block
    del stream
    go.set()
    assert tables.within(10, lambda: not list(tmp_path.iterdir())), list(tmp_path.iterdir())


def test_a_stream_in_a_cycle_collected_as_its_python_writer_takes_a_block_is_aborted(tmp_path, monkeypatch):
    """The collector clears the writer's weak reference, then runs __del__ (an abort, which
    waits for the writer's block): the writer, finding its stream gone, must still end the
    block (it returned with the block unfinished: the collection waited forever)."""
    import gc
    import threading
    import weakref

    monkeypatch.setattr(csvstream, "_C_WRITER", False)
    stream = csvstream.CSVStream(tmp_path / "r.csv", tables.table(2000, seed=15))
    stream.cycle = stream  # collected by the cycle collector only
    gone, main, real, taken = weakref.ref(stream), threading.get_ident(), time, threading.Event()

    class HeldClock:  # the writer, having taken its block, reads its clock until the stream is unreachable
        def __getattr__(self, name):
            return getattr(real, name)

        def thread_time(self):
            if threading.get_ident() != main:
                taken.set()
            deadline = real.monotonic() + 30
            while threading.get_ident() != main and gone() is not None and real.monotonic() < deadline:
                real.sleep(1e-3)
            return real.thread_time()

    monkeypatch.setattr(csvthreads, "time", HeldClock())
    stream.rows_ready(100)
    assert taken.wait(30)  # the writer has taken rows 0..99
    del stream
    collector = threading.Thread(target=gc.collect, daemon=True)
    collector.start()
    collector.join(10)
    assert not collector.is_alive(), "the collection hung in the stream's abort"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in /proc")
def test_a_parked_writer_whose_buffer_cannot_grow_goes_back_to_the_pool(tmp_path):
    """The growth of a parked thread's buffer fails (a fault injected) while another table ends
    and fills the pool: the thread must park all the same, not wait for ever outside the pool
    (a thread and its buffer lost).  A C program around csvfmt.c, with realloc replaced."""
    import subprocess
    from pathlib import Path

    from dmeda_ctrl.fmu import build

    source = Path(__file__).resolve().parent / "fixtures" / "fmu" / "csvstream_pool.c"
    c_dir = Path(csvwrite.__file__).resolve().parent / "c"
    (tmp_path / "csvfmt_pow10.h").write_text(csvwrite._header())
    program, files = tmp_path / "csvstream_pool", tmp_path / "tables"
    files.mkdir()
    cc = [build.find_compiler(), "-O1", "-pthread", f"-I{c_dir}", f"-I{tmp_path}", str(source)]
    subprocess.run([*cc, "-o", str(program)], check=True, capture_output=True, timeout=120)
    run = subprocess.run([str(program), str(files)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr


def test_a_compiled_writer_gone_to_sleep_is_woken_by_the_next_rows_not_only_by_the_close(tmp_path):
    """The producer only stores the word of ready rows while the writer spins for them; once the
    writer has slept (after its 0.5 ms of spinning) the next rows_ready must wake it, so the rows
    are written before close() (the file grows to the whole table while the stream is open)."""
    full = tables.numeric(3000, seed=11)
    expected = csvwrite.csv_bytes(full)
    stream = csvstream.CSVStream(tmp_path / "run.csv", full, chunk_bytes=4096)
    try:
        assert isinstance(stream._writer, csvstream._CWriter)
        asleep = tables.within(5, lambda: stream._writer._words[1])
        assert asleep, "the writer never went to sleep waiting for rows"
        stream.rows_ready(len(full["time"]))
        assert tables.within(5, lambda: tables.size(stream._tmp) == len(expected))  # written before the close
    finally:
        stream.close(len(full["time"]))
    assert (tmp_path / "run.csv").read_bytes() == expected


def test_rows_fewer_than_a_block_that_wait_are_written_before_the_close(tmp_path):
    """A writer takes whole blocks while rows keep coming; rows that wait (the producer has
    paused, or ended its run and builds its result) are written as they are, not left for
    close() to wait for."""
    full = tables.numeric(5000, seed=13)
    stream = csvstream.CSVStream(tmp_path / "run.csv", full)  # one block holds them all
    try:
        assert isinstance(stream._writer, csvstream._CWriter)
        stream.rows_ready(40)
        expected = len(csvwrite.csv_bytes({k: v[:40] for k, v in full.items()}))
        assert tables.within(
            5, lambda: tables.size(stream._tmp) == expected
        )  # the 40 rows, with the stream open
    finally:
        stream.close(5000)
    assert (tmp_path / "run.csv").read_bytes() == csvwrite.csv_bytes(full)


def test_an_interrupt_as_the_compiled_writer_starts_leaks_no_writer_and_no_file(tmp_path, monkeypatch):
    """A KeyboardInterrupt right after the C open returns (before its handle is kept): the writer
    is stopped and freed (it would have created the file later) and the temporary is gone."""
    freed = tables.count_frees(monkeypatch)

    class Interrupted:
        @staticmethod
        def from_address(address):
            raise KeyboardInterrupt

    monkeypatch.setattr(csvthreads, "_WORDS", Interrupted)
    with pytest.raises(KeyboardInterrupt):
        csvstream.CSVStream(tmp_path / "run.csv", {"time": np.zeros(300)})
    assert len(freed) == 1 and freed[0]
    time.sleep(0.05)
    assert list(tmp_path.iterdir()) == []
