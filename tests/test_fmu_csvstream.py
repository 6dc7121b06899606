"""dmeda_ctrl.fmu.csvstream.CSVStream: the CSV written while its columns fill, byte for byte csv_bytes'."""

from __future__ import annotations

import os
import time

import dmeda_csv_test_tables as tables  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError
from dmeda_ctrl.fmu import csvstream, csvwrite


@pytest.mark.parametrize(("rows", "chunk"), [(700, 256), (700, 7), (1, 256), (300, 300)])
def test_the_streamed_file_is_csv_bytes_of_the_rows_written(tmp_path, writer, rows, chunk):
    """Several chunks, small blocks, a one-row table, a table shorter than its columns: same bytes."""
    full = tables.table(800, seed=rows + chunk)
    path = tmp_path / "r.csv"
    stream = tables.filled_in_chunks(path, full, chunk, rows, chunk_bytes=2000)  # blocks of 12 rows
    expected = csvwrite.csv_bytes({k: v[:rows] for k, v in full.items()})
    assert path.read_bytes() == expected and list(tmp_path.iterdir()) == [path]
    assert stream.stats["rows"] == rows and stream.stats["bytes"] == len(expected)
    assert stream.stats["writer_cpu_seconds"] >= 0.0 and stream.stats["close_wait_seconds"] >= 0.0
    if writer == "compiled":
        assert b",-0.0," in expected and expected.count(b"\n") == rows + 1


def test_aborted_streams_leave_nothing(tmp_path, writer):
    full = tables.table(600, seed=3)
    stream = csvstream.CSVStream(tmp_path / "r.csv", full, chunk_bytes=2000)
    stream.rows_ready(500)
    stream.abort()
    with csvstream.CSVStream(tmp_path / "s.csv", full) as other:  # left without close: aborted
        other.rows_ready(100)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="the CSV stream is closed"):
        stream.close(600)


def test_a_non_finite_value_stops_the_stream_and_removes_the_file(tmp_path, writer):
    """Refused when its block is formatted: the error names the value, column, time and row."""
    full = tables.table(600, seed=4)
    full["y[1]"][420] = np.nan
    stream = csvstream.CSVStream(tmp_path / "r.csv", full, chunk_bytes=2000)
    stream.rows_ready(600)
    with pytest.raises(
        DivergenceError, match=r"non-finite value \(nan\) of y\[1\] at t = 0\.42 s \(row 421\)"
    ):
        stream.close(600)
    assert list(tmp_path.iterdir()) == []


def test_a_writer_error_reaches_the_producer_at_its_next_call(tmp_path, writer):
    full = tables.table(100, seed=5)
    full["x"][50] = np.inf
    stream = csvstream.CSVStream(tmp_path / "r.csv", full)
    stream.rows_ready(100)
    deadline = time.monotonic() + 30
    while stream._writer.error() is None and time.monotonic() < deadline:  # the writer fails on row 51
        time.sleep(1e-3)
    with pytest.raises(DivergenceError, match=r"\(inf\) of x at t = 0\.05 s \(row 51\)"):
        stream.rows_ready(100)
    stream.abort()
    assert list(tmp_path.iterdir()) == []


def test_a_table_longer_than_the_columns_or_shorter_than_said_ready_is_refused(tmp_path):
    full = tables.table(50, seed=6)
    stream = csvstream.CSVStream(tmp_path / "r.csv", full)
    stream.rows_ready(40)
    with pytest.raises(ValueError, match="a table of 30 rows: 40 are written, 50 at most"):
        stream.close(30)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="CSV columns differ in length"):
        csvstream.CSVStream(tmp_path / "r.csv", {"a": np.zeros(3), "b": np.zeros(4)})
    with pytest.raises(ValueError, match="CSV columns must be 1-D"):
        csvstream.CSVStream(tmp_path / "r.csv", {"a": np.zeros(3), "b": np.zeros((3, 1))})
    assert list(tmp_path.iterdir()) == []


def test_float64_and_int64_columns_are_formatted_in_place_others_block_by_block(tmp_path, writer):
    """In place (the stream reads the live arrays) and converted per block: the same bytes."""
    full = tables.table(700, seed=7)
    full["count"] = full["count"].astype(np.int64)
    stream = tables.filled_in_chunks(tmp_path / "a.csv", full, 256, 700, chunk_bytes=5000)
    assert stream._direct
    expected = csvwrite.csv_bytes(full)
    full["count"] = full["count"].astype(np.int16)
    full["flag"] = full["count"] % 2 == 0
    converted = tables.filled_in_chunks(tmp_path / "b.csv", full, 256, 700, chunk_bytes=5000)
    assert not converted._direct
    assert (tmp_path / "a.csv").read_bytes() == expected
    assert (tmp_path / "b.csv").read_bytes() == csvwrite.csv_bytes(full)


def test_close_formats_what_a_slow_writer_has_not_begun(tmp_path, monkeypatch):
    """A Python writer stuck in its block (no free core): close takes the rest, the same bytes."""
    monkeypatch.setattr(csvstream, "_C_WRITER", False)
    full = tables.table(2000, seed=8)
    stream = csvstream.CSVStream(tmp_path / "r.csv", full)
    blocks = stream._writer._blocks
    rows, started = blocks.rows, []

    def slow_rows(*args, **kwargs):
        started.append(args[2])
        time.sleep(0.2)
        yield from rows(*args, **kwargs)

    blocks.rows = slow_rows
    stream.rows_ready(100)
    deadline = time.monotonic() + 30
    while not started and time.monotonic() < deadline:  # the writer is in its block of rows 0..99
        time.sleep(1e-3)
    stream.close(2000)
    assert started == [0] and stream.stats["batches"] == 1 and stream.stats["tail_rows"] == 1900
    assert (tmp_path / "r.csv").read_bytes() == csvwrite.csv_bytes(full)


def test_a_failed_write_of_the_writer_reaches_the_producer_and_leaves_nothing(tmp_path, monkeypatch, writer):
    """The writer's write fails (a full disk: /dev/full): the error, and no file."""
    if not os.path.exists("/dev/full"):
        pytest.skip("needs /dev/full (Linux)")
    real_open, header = os.open, []

    def full_disk(path, flags, mode=0o777):  # the temporary exists (atomic_path made it)
        return real_open("/dev/full", os.O_WRONLY)

    def header_only_once(fd, data):  # the header is written by the stream itself, before the writer
        if not header:
            header.append(data)
            return len(data)
        return real_write_all(fd, data)

    real_write_all = csvstream._write_all
    monkeypatch.setattr(csvstream.os, "open", full_disk)
    monkeypatch.setattr(csvstream, "_write_all", header_only_once)
    stream = csvstream.CSVStream(tmp_path / "r.csv", tables.table(200, seed=10))
    stream.rows_ready(200)
    with pytest.raises(OSError, match=r"cannot write .*r\.csv.: No space left on device"):
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            stream.rows_ready(200)
            time.sleep(1e-3)
    stream.abort()
    assert list(tmp_path.iterdir()) == []


def test_rows_said_ready_after_close_or_abort_are_refused(tmp_path, writer):
    """The writer is gone (the compiled one's handle freed): a ValueError, not a crash."""
    full = {k: v.astype(np.float64) for k, v in tables.table(50, seed=11).items()}  # direct: the C writer
    stream = csvstream.CSVStream(tmp_path / "r.csv", full)
    assert stream._direct
    stream.rows_ready(10)
    stream.close(20)
    with pytest.raises(ValueError, match="the CSV stream is closed"):
        stream.rows_ready(30)
    aborted = csvstream.CSVStream(tmp_path / "s.csv", full)
    aborted.abort()
    with pytest.raises(ValueError, match="the CSV stream is closed"):
        aborted.rows_ready(5)
    assert list(tmp_path.iterdir()) == [tmp_path / "r.csv"]
    assert (tmp_path / "r.csv").read_bytes() == csvwrite.csv_bytes({k: v[:20] for k, v in full.items()})


def test_a_failed_write_at_close_removes_the_file_and_frees_the_writer_once(tmp_path, monkeypatch):
    """The closing thread's own write fails (after the writer's): an OSError, no file, and the
    compiled writer's handle freed once although the stream counts as closed (no abort follows)."""
    freed = tables.count_frees(monkeypatch)

    def failing_write_all(fd, data):  # the header (the constructor's) goes through, the rest not
        if os.fstat(fd).st_size:
            raise OSError(28, "No space left on device")
        return real_write_all(fd, data)

    real_write_all = csvstream._write_all
    monkeypatch.setattr(csvstream, "_write_all", failing_write_all)
    columns = {f"c{j}": np.arange(1000.0) + j for j in range(64)}  # 256 rows are split at close
    with (
        pytest.raises(OSError, match=r"cannot write .*r\.csv.: No space left on device"),
        csvstream.CSVStream(tmp_path / "r.csv", columns) as stream,
    ):
        assert stream._writer.facts()["writer"] == "compiled"
        stream.close(1000)
    assert len(freed) == 1 and list(tmp_path.iterdir()) == []


def test_close_names_the_first_non_finite_row_when_the_rest_has_one_too(tmp_path, writer):
    """A NaN in the writer's half (its last block) and one in the closing thread's half: the
    error names the first, as csv_bytes does, although the closing thread finds the later first."""
    n = 20000
    columns = {"time": np.arange(n) * 1e-3, "x": np.zeros(n)}  # close splits 10000 + 10000
    columns["x"][[9999, 10000]] = np.nan
    with pytest.raises(DivergenceError, match=r"of x at t = 9\.999 s \(row 10000\)") as first:
        csvwrite.csv_bytes(columns)
    stream = csvstream.CSVStream(tmp_path / "r.csv", columns)
    with pytest.raises(DivergenceError, match=r"of x at t = 9\.999 s \(row 10000\)") as streamed:
        stream.close(n)
    assert streamed.value.t == first.value.t and list(tmp_path.iterdir()) == []


def test_a_stream_to_a_staged_output_written_before_holds_only_its_own_rows(tmp_path, writer):
    """A declared output's temporary is the same file at each write: a stream after an aborted
    longer one (a retried run) leaves nothing of it."""
    from dmeda_ctrl.io import OutputFiles

    path, full = tmp_path / "r.csv", tables.table(400, seed=12)
    with OutputFiles({"--csv": path}):
        first = csvstream.CSVStream(path, full)
        first.rows_ready(400)
        deadline = time.monotonic() + 30
        while os.fstat(first._fd).st_size < 4000 and time.monotonic() < deadline:
            time.sleep(1e-3)  # the writer has written rows into the staged temporary
        first.abort()  # a diverged first attempt
        tables.filled_in_chunks(path, full, 50, 30)
    assert path.read_bytes() == csvwrite.csv_bytes({k: v[:30] for k, v in full.items()})
    assert list(tmp_path.iterdir()) == [path]


def test_a_failed_rename_or_close_at_close_frees_the_writer_and_closes_the_file_once(tmp_path, monkeypatch):
    """The rename into place fails (the compiled writer's handle is still freed, once), or the
    file's close does (an NFS write-back error: the descriptor is not closed a second time, which
    could close another thread's file of the same number); either way no file is left."""
    import dmeda_ctrl.io.files as files

    freed = tables.count_frees(monkeypatch)

    def refused(tmp, target, chmod=True):
        raise PermissionError(13, "Permission denied")

    columns = {"time": np.arange(100.0), "x": np.zeros(100)}
    with monkeypatch.context() as m:
        m.setattr(files, "_replace", refused)
        with pytest.raises(PermissionError), csvstream.CSVStream(tmp_path / "r.csv", columns) as stream:
            stream.close(100)
    assert len(freed) == 1 and list(tmp_path.iterdir()) == []
    real_close, closed = os.close, []

    def failing_close(fd):
        closed.append(fd)
        real_close(fd)
        if len(closed) == 1:
            raise OSError(5, "Input/output error")

    stream = csvstream.CSVStream(tmp_path / "s.csv", columns)
    stream.rows_ready(50)
    monkeypatch.setattr(csvstream.os, "close", failing_close)
    with pytest.raises(OSError, match=r"cannot write .*s\.csv.: Input/output error"):
        stream.close(100)
    assert len(closed) == 1 and len(freed) == 2 and list(tmp_path.iterdir()) == []


def test_an_abort_whose_file_close_fails_still_removes_the_temporary(tmp_path, monkeypatch, writer):
    real_close = os.close

    def failing_close(fd):
        real_close(fd)
        raise OSError(5, "Input/output error")

    stream = csvstream.CSVStream(tmp_path / "r.csv", tables.table(100, seed=13))
    stream.rows_ready(100)
    monkeypatch.setattr(csvstream.os, "close", failing_close)
    stream.abort()  # called from cleanup paths: it raises nothing of the abandoned file
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("ready", [0, 137, 1000])
def test_close_splits_a_long_rest_with_the_writer_and_gives_the_same_bytes(tmp_path, writer, ready):
    """64 columns: close shares more than 256 rows left (the writer's half, the closing thread's
    half and what the writer had not begun of its own); the text is csv_bytes' all the same."""
    rng = np.random.default_rng(ready)
    bits = rng.integers(0, 2**64, size=(1200, 64), dtype=np.uint64).view(np.float64)
    columns = {"time": np.arange(1000) * 1e-3}
    columns.update({f"c{j}": bits[:, j][np.isfinite(bits[:, j])][:1000] for j in range(63)})
    columns["c7"][::3] = -0.0
    stream = csvstream.CSVStream(tmp_path / "r.csv", columns)
    stream.rows_ready(ready)
    stream.close(1000)
    assert (tmp_path / "r.csv").read_bytes() == csvwrite.csv_bytes(columns)
    assert stream.stats["writer"] == ("compiled" if writer == "compiled" else "python")
    assert stream.stats["rows"] == 1000 and stream.stats["bytes"] == (tmp_path / "r.csv").stat().st_size


def test_a_stream_dropped_unclosed_stops_its_writer_and_leaves_nothing(tmp_path, writer):
    """No close, no abort, no with: collected, it aborts (its writer reads the columns it holds)."""
    import gc

    full = tables.table(3000, seed=12)
    stream = csvstream.CSVStream(tmp_path / "r.csv", full, chunk_bytes=2000)
    stream.rows_ready(3000)
    del stream
    gc.collect()
    # a Python writer formatting a block holds the stream until the block is done: it aborts then
    assert tables.within(30, lambda: not list(tmp_path.iterdir())), list(tmp_path.iterdir())


def test_a_stream_dropped_unclosed_is_aborted_at_once_not_at_a_cyclic_collection(tmp_path, writer):
    """The stream is in no reference cycle (the compiled writer's wrapper referred back to it):
    dropped, it aborts there and then, even with the cyclic collector off."""
    import gc

    stream = csvstream.CSVStream(tmp_path / "r.csv", tables.numeric(3000, seed=16))
    stream.rows_ready(1000)
    assert tables.within(
        30, lambda: list(tmp_path.iterdir())
    )  # the compiled writer has created its temporary
    gc.disable()
    try:
        del stream
        # at once, or (a Python writer formatting a block holds the stream) when that block is
        # done: never only at a cyclic collection, which is off
        assert tables.within(30, lambda: not list(tmp_path.iterdir())), list(tmp_path.iterdir())
    finally:
        gc.enable()


def test_a_file_name_with_a_nul_is_refused_before_any_file_is_made(tmp_path, writer):
    """As os.open refuses it: the compiled writer opened the name cut at the NUL (another file,
    left behind with the whole table, the error only at the rename)."""
    with pytest.raises(ValueError, match="embedded null byte"):
        csvstream.CSVStream(os.path.join(tmp_path, "a\0b.csv"), tables.numeric(30, seed=17))
    assert list(tmp_path.iterdir()) == []


def test_a_committed_table_is_renamed_by_the_writer_while_the_caller_goes_on(tmp_path, writer):
    """commit(): the compiled writer writes the rest, closes the file and renames it into place on
    its own thread (the whole table is there before close); the other writers leave it all to
    close(). Either way close() ends with the same bytes and nothing else in the folder."""
    full = tables.numeric(700, seed=21)
    path = tmp_path / "r.csv"
    stream = csvstream.CSVStream(path, full)
    stream.rows_ready(300)
    stream.commit(700)
    if writer == "compiled":
        assert tables.within(10.0, path.exists) and path.read_bytes() == csvwrite.csv_bytes(full)
    else:
        time.sleep(0.05)
        assert not path.exists()
    stream.close(700)
    assert path.read_bytes() == csvwrite.csv_bytes(full) and os.listdir(tmp_path) == ["r.csv"]
    assert stream.stats["rows"] == 700 and stream.stats["bytes"] == len(csvwrite.csv_bytes(full))


def test_a_commit_to_a_staged_output_is_left_to_its_transaction(tmp_path, writer):
    """A declared output is renamed by its OutputFiles when the command succeeds, not by the writer."""
    from dmeda_ctrl.io import OutputFiles

    path, full = tmp_path / "r.csv", tables.numeric(200, seed=24)
    with OutputFiles({"--csv": path}):
        stream = csvstream.CSVStream(path, full)
        stream.commit(200)
        stream.close(200)
        assert not path.exists()
    assert path.read_bytes() == csvwrite.csv_bytes(full) and os.listdir(tmp_path) == ["r.csv"]


def test_an_abort_after_the_commit_keeps_the_whole_table_and_a_failed_rename_names_the_users_file(tmp_path):
    """The rename is the commit: an abort after it leaves the complete table. A folder put where
    the file goes after the stream opened: the writer's rename fails, close() says so of the
    user's path, the temporary goes and the folder is left as it was."""
    from dmeda_ctrl.errors import OutputPathError

    full = tables.numeric(500, seed=22)
    path = tmp_path / "r.csv"
    stream = csvstream.CSVStream(path, full)
    stream.commit(500)
    assert tables.within(10.0, path.exists)
    stream.abort()
    assert path.read_bytes() == csvwrite.csv_bytes(full) and os.listdir(tmp_path) == ["r.csv"]
    folder = tmp_path / "taken.csv"
    stream = csvstream.CSVStream(folder, full)
    folder.mkdir()
    (folder / "keep").write_text("the user's")
    stream.commit(500)
    with pytest.raises(OutputPathError, match=r"cannot write '.*taken\.csv': Is a directory"):
        stream.close(500)
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "taken.csv"] and os.listdir(folder) == ["keep"]


def test_a_close_after_a_commit_must_end_where_the_commit_did(tmp_path):
    """close(30) after commit(40) is refused; the commit stands (its 40 rows are in place)."""
    full = tables.numeric(50, seed=23)
    path = tmp_path / "r.csv"
    stream = csvstream.CSVStream(path, full)
    stream.commit(40)
    assert tables.within(10.0, path.exists)
    with pytest.raises(ValueError, match="a table of 30 rows: 40 were committed, 50 at most"):
        stream.close(30)
    assert path.read_bytes() == csvwrite.csv_bytes({k: v[:40] for k, v in full.items()})
    with pytest.raises(ValueError, match="the CSV stream is closed"):
        stream.commit(40)


def test_a_commit_with_much_left_shares_it_and_close_renames(tmp_path):
    """Nothing said ready before the commit of 9000 rows: the writer goes on from the front, and
    after a pause (a run building its result) close() takes the rest from the back and renames
    the file (nothing is in place before it); the same bytes, the writer's share grown by the
    pause."""
    full = tables.numeric(9000, seed=25)
    path = tmp_path / "r.csv"
    stream = csvstream.CSVStream(path, full)
    stream.commit(9000)
    assert not stream._writer_ends
    time.sleep(0.02)
    assert not path.exists()
    stream.close(9000)
    assert path.read_bytes() == csvwrite.csv_bytes(full) and os.listdir(tmp_path) == ["r.csv"]
    assert 0 <= stream.stats["tail_rows"] < 4500  # the writer took more than half


def test_a_shared_rest_the_writer_has_done_by_the_close_is_left_to_it(tmp_path):
    """The commit shared 9000 rows; by close() the writer has written them all (waited for
    here): close() asks again, finds little left and leaves the writer the end, its rename
    included (no row formatted on the closing thread); the same bytes."""
    full = tables.numeric(9000, seed=27)
    expected, path = csvwrite.csv_bytes(full), tmp_path / "r.csv"
    stream = csvstream.CSVStream(path, full)
    stream.commit(9000)
    assert not stream._writer_ends
    assert tables.within(10, lambda: tables.size(stream._tmp) == len(expected))
    stream.close(9000)
    assert stream._writer_ends and stream.stats["tail_rows"] == 0
    assert path.read_bytes() == expected and os.listdir(tmp_path) == ["r.csv"]


@pytest.mark.parametrize("where", [[8000], [100, 8000], [100]])
def test_a_shared_rest_names_the_tables_first_non_finite_value(tmp_path, where):
    """A NaN in the part the closing thread takes from the back, in the writer's part too, or
    in the writer's only: close() names the first of the table and leaves nothing."""
    full = tables.numeric(9000, seed=26)
    for row in where:
        full["x"][row] = np.nan
    stream = csvstream.CSVStream(tmp_path / "r.csv", full)
    with pytest.raises(
        DivergenceError, match=rf"non-finite value \(nan\) of x at t = .* \(row {where[0] + 1}\)"
    ):
        stream.close(9000)
    assert list(tmp_path.iterdir()) == []
