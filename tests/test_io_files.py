"""Atomic output files and the output-file transaction (``dmeda_ctrl/io/files.py``)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from dmeda_ctrl.errors import OutputPathError, OutputWriteError
from dmeda_ctrl.io import (
    OutputFiles,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    check_output_file,
    is_staged,
    output_directory,
)
from dmeda_ctrl.io import files as files_mod


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# --------------------------------------------------------------------------- atomic writes
def test_atomic_write_leaves_no_temp(tmp_path):
    target = tmp_path / "a" / "b.txt"
    atomic_write_text(target, "hello")
    assert target.read_text() == "hello"
    assert _names(target.parent) == ["b.txt"]


def test_atomic_path_temp_carries_pid_and_suffix(tmp_path):
    with atomic_path(tmp_path / "fig.png") as tmp:
        assert tmp.name.startswith(f".fig.png.dmeda-tmp-{os.getpid()}-") and tmp.suffix == ".png"
        tmp.write_bytes(b"x")
    assert _names(tmp_path) == ["fig.png"]


def test_atomic_path_failure_keeps_old_content(tmp_path):
    target = tmp_path / "x.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="boom"), atomic_path(target) as tmp:
        tmp.write_text("new")
        raise RuntimeError("boom")
    assert target.read_text() == "old" and _names(tmp_path) == ["x.csv"]


def test_unwritable_output_names_the_users_path_not_the_temp():
    with pytest.raises(OutputPathError) as info:
        atomic_write_text("/proc/dmeda-test.csv", "x")
    assert "/proc/dmeda-test.csv" in str(info.value) and "dmeda-tmp" not in str(info.value)


# --------------------------------------------------------------------------- output files
def test_check_output_file_refusals(tmp_path):
    inp = tmp_path / "map.map"
    inp.write_text("x")
    (tmp_path / "link.map").symlink_to(inp)
    with pytest.raises(OutputPathError, match="is the input MAP"):
        check_output_file(inp, "--plot", {"MAP": inp})
    with pytest.raises(OutputPathError, match="is the input MAP"):
        check_output_file(tmp_path / "link.map", "--plot", {"MAP": inp})
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_file(tmp_path, "--csv")
    with pytest.raises(OutputPathError, match="names a folder"):
        check_output_file(f"{tmp_path}/", "--csv")
    with pytest.raises(OutputPathError, match="not a regular file"):
        check_output_file("/dev/null", "--csv")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_file(inp / "x.csv", "--csv")
    with pytest.raises(OutputPathError, match="empty file name"):
        check_output_file("", "--csv")
    # a built-in name that is no file is not an input file
    assert check_output_file(tmp_path / "circle", "--csv", {"--reference": "circle"}) == tmp_path / "circle"
    assert check_output_file(inp, "--csv", {"--config": None}) == inp  # an existing output is replaced


def test_output_files_commit_together(tmp_path):
    a, b = tmp_path / "a.png", tmp_path / "b.csv"
    a.write_text("old a")
    with OutputFiles({"--plot": a, "--csv": b, "--svg": None}) as files:
        atomic_write_text(a, "new a")
        assert a.read_text() == "old a" and not b.exists()  # staged, not yet in place
        atomic_write_text(b, "new b")
        assert files.targets == [a, b]
    assert a.read_text() == "new a" and b.read_text() == "new b"
    assert _names(tmp_path) == ["a.png", "b.csv"]


def test_output_files_failure_writes_nothing(tmp_path):
    a, b = tmp_path / "a.png", tmp_path / "b.csv"
    a.write_text("old a")
    with pytest.raises(RuntimeError, match="computation failed"), OutputFiles({"--plot": a, "--csv": b}):
        atomic_write_text(a, "new a")
        raise RuntimeError("computation failed")
    assert a.read_text() == "old a" and not b.exists()
    assert _names(tmp_path) == ["a.png"]


def test_output_files_unwritable_output_fails_before_any_work(tmp_path):
    p = tmp_path / "p.png"
    with pytest.raises(OutputPathError, match="/proc/dmeda-x.csv"):
        OutputFiles({"--plot": p, "--csv": "/proc/dmeda-x.csv"})
    assert _names(tmp_path) == []


def test_output_files_same_file_twice_refused(tmp_path):
    with pytest.raises(OutputPathError, match="--csv and --plot name the same file"):
        OutputFiles({"--plot": tmp_path / "x", "--csv": tmp_path / "x"})


def test_output_files_unwritten_output_is_not_created(tmp_path):
    with OutputFiles({"--plot": tmp_path / "p.png"}):
        pass
    assert _names(tmp_path) == []


def test_output_files_commit_failure_restores_every_file(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    with pytest.raises(OutputPathError, match="b.txt"), OutputFiles({"--a": a, "--b": b}):
        atomic_write_text(a, "new a")
        atomic_write_text(b, "new b")
        b.mkdir()  # something puts a non-empty folder where b goes: its rename fails after a's
        (b / "x").write_text("x")
    assert a.read_text() == "old a"  # a's rename was undone
    assert [n for n in _names(tmp_path) if n.startswith(".")] == []


def test_commit_failure_is_reported_without_temp_names(tmp_path):
    b = tmp_path / "b.txt"
    with pytest.raises(OutputPathError) as info, OutputFiles({"--b": b}):
        atomic_write_text(b, "new")
        b.mkdir()
        (b / "x").write_text("x")
    assert "b.txt" in str(info.value) and "dmeda-tmp" not in str(info.value)


def test_failed_writes_leave_no_new_folders(tmp_path):
    with pytest.raises(RuntimeError), OutputFiles({"--csv": tmp_path / "a" / "b" / "x.csv"}):
        raise RuntimeError("failed")
    with pytest.raises(RuntimeError), output_directory(tmp_path / "c" / "d", "dmeda test"):
        raise RuntimeError("failed")
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "e" / "f.txt"):
        raise RuntimeError("failed")
    assert _names(tmp_path) == []
    with OutputFiles({"--csv": tmp_path / "a" / "b" / "x.csv"}):
        atomic_write_text(tmp_path / "a" / "b" / "x.csv", "ok")
    assert (tmp_path / "a" / "b" / "x.csv").read_text() == "ok"


# -- Written against the survivors of the mutation run of dmeda_ctrl/io/files.py -------------------


# --------------------------------------------------------------------------- atomic writes
def _failing_write_bytes(monkeypatch: pytest.MonkeyPatch, fraction: float = 0.5) -> list[Path]:
    """Make the write of a temporary's bytes write *fraction* of the data, then fail with
    ENOSPC naming no file, as a full disk does (other descriptors write as usual).

    Returns the temporaries opened for writing.
    """
    calls: list[Path] = []
    fds: set[int] = set()
    real_open, real_write = files_mod.open_temporary_fd, os.write

    def opening(tmp):
        calls.append(Path(tmp))
        fd = real_open(tmp)
        fds.add(fd)
        return fd

    def write(fd, data):
        if fd not in fds:
            return real_write(fd, data)
        real_write(fd, bytes(data)[: int(len(data) * fraction)])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files_mod, "open_temporary_fd", opening)
    monkeypatch.setattr(os, "write", write)
    return calls


def test_write_failing_part_way_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch):
    """Kills "write the target directly" in atomic_write_bytes: a disk-full error half-way
    through the write leaves the previous content whole and no temporary beside it.

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    target = tmp_path / "table.csv"
    target.write_text("old content\n")
    calls = _failing_write_bytes(monkeypatch)
    with pytest.raises(OutputWriteError, match=r"cannot write '.*table\.csv': No space left on device"):
        atomic_write_text(target, "new content\n" * 1000)
    monkeypatch.undo()
    assert calls and all(c != target for c in calls)  # the bytes went to a temporary
    assert target.read_text() == "old content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_new_file_failing_part_way_leaves_nothing(tmp_path, monkeypatch):
    """No half-written file appears where none existed (nor the folder made for it).

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    target = tmp_path / "sub" / "fig.png"
    _failing_write_bytes(monkeypatch, fraction=0.9)
    with pytest.raises(OutputWriteError, match="No space left"):
        atomic_write_bytes(target, b"\x89PNG" + bytes(4096))
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_atomic_path_yields_a_temporary_and_renames_it_at_the_end(tmp_path):
    """Kills ``atomic_path`` yielding the target itself: inside the block the target still
    has its old content; the new content appears only when the block succeeds.

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    target = tmp_path / "x.json"
    target.write_text("old")
    with atomic_path(target) as tmp:
        assert tmp != target and tmp.parent == target.parent
        tmp.write_text("new, half")
        assert target.read_text() == "old"
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_atomic_write_returns_the_target_and_passes_foreign_os_errors_through(tmp_path):
    """The return value is the target; an OSError about another file raised inside the block
    is not turned into an error about the target (it propagates as it is).

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    assert atomic_write_bytes(tmp_path / "a.bin", b"x") == tmp_path / "a.bin"
    assert atomic_write_text(str(tmp_path / "b.txt"), "x") == tmp_path / "b.txt"
    foreign = OSError(errno.ENOSPC, "No space left on device", "/elsewhere/input.csv")
    with pytest.raises(OSError) as info, atomic_path(tmp_path / "c.txt") as tmp:
        tmp.write_text("half")
        raise foreign
    assert info.value is foreign
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.txt"]


# --------------------------------------------------------------------------- output files
def test_output_may_not_be_an_input_through_a_dangling_link_or_a_hard_link(tmp_path):
    """``_same_file``: the same path (even a dangling symbolic link, which samefile cannot
    compare) and a hard link to the input are refused; a different file is accepted.

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    data = tmp_path / "data.csv"
    data.write_text("1,2\n")
    dangling = tmp_path / "gone.csv"
    dangling.symlink_to(tmp_path / "missing.csv")
    with pytest.raises(OutputPathError, match="is the input --reference"):
        check_output_file(dangling, "--csv", {"--reference": dangling})
    hard = tmp_path / "hard.csv"
    os.link(data, hard)
    with pytest.raises(OutputPathError, match="is the input --config"):
        check_output_file(hard, "--csv", {"--config": data})
    other = tmp_path / "out.csv"
    assert check_output_file(other, "--csv", {"--config": data}) == other  # new file
    other.write_text("old")
    assert check_output_file(other, "--csv", {"--config": data}) == other  # existing other file


def test_output_below_a_dangling_link_or_with_a_too_long_name_is_refused(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/io/files.py."""
    link = tmp_path / "lnk"
    link.symlink_to(tmp_path / "nowhere")
    with pytest.raises(OutputPathError, match=r"--plot '.*lnk/p\.png': '.*lnk' is not a folder"):
        check_output_file(link / "p.png", "--plot")
    with pytest.raises(OutputPathError, match="--csv '.*': File name too long"):
        check_output_file(tmp_path / ("x" * 300), "--csv")


def _fail_rename_onto(monkeypatch: pytest.MonkeyPatch, victim: Path) -> None:
    """``os.replace(temporary, victim)`` fails with EIO; every other rename works."""
    real = os.replace

    def replace(src, dst, **kw):
        if Path(dst) == victim and ".dmeda-tmp-" in os.fspath(src):
            raise OSError(errno.EIO, "Input/output error", os.fspath(src))
        return real(src, dst, **kw)

    monkeypatch.setattr(os, "replace", replace)


def test_commit_failing_after_the_backup_restores_every_file(tmp_path, monkeypatch):
    """A rename failing after the old file was moved aside: the old file comes back, an
    output committed before it is undone (restored, or removed if it was new), nothing else
    is left in the folder.

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    a.write_text("old a")
    c.write_text("old c")
    _fail_rename_onto(monkeypatch, c)
    with (
        pytest.raises(OutputWriteError, match=r"cannot write '.*c\.txt': Input/output error"),
        OutputFiles({"--a": a, "--b": b, "--c": c}),
    ):
        for path in (a, b, c):
            atomic_write_text(path, "new")
    assert a.read_text() == "old a" and c.read_text() == "old c"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "c.txt"]


def test_output_files_commit_returns_the_written_files_once(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/io/files.py."""
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    files = OutputFiles({"--a": a, "--b": b})
    with files:
        atomic_write_text(b, "b")
    assert b.read_text() == "b" and not a.exists()
    assert files.commit() == []  # closed: a second commit does nothing
    files = OutputFiles({"--a": a})
    with files:
        atomic_write_text(a, "a")
        assert files.commit() == [a]  # written now, inside the block
        assert a.read_text() == "a"


def test_stage_refuses_undeclared_or_closed_outputs_and_names_the_target(tmp_path, monkeypatch):
    """Written against a mutation-run survivor of dmeda_ctrl/io/files.py."""
    a = tmp_path / "a.txt"
    with OutputFiles({"--a": a}) as files:
        with (
            pytest.raises(OutputPathError, match="is not an output of this command"),
            files.stage(tmp_path / "b"),
        ):
            pass
        calls = _failing_write_bytes(monkeypatch)
        with pytest.raises(OutputWriteError) as info:
            atomic_write_text(a, "new")
        monkeypatch.undo()
        assert calls and ".dmeda-tmp-" in calls[0].name  # the staged temporary got the bytes
        assert "a.txt" in str(info.value) and "dmeda-tmp" not in str(info.value)
    with pytest.raises(OutputPathError, match="is not an output"), files.stage(a):
        pass
    files.rollback()
    assert files.commit() == []


def test_foreign_os_error_in_a_staged_write_propagates_and_rolls_back(tmp_path):
    """An OSError about another file inside a staged write is neither swallowed nor renamed,
    and the output is not committed.

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    a = tmp_path / "a.txt"
    foreign = OSError(errno.EIO, "Input/output error", "/elsewhere/input.csv")
    with pytest.raises(OSError) as info, OutputFiles({"--a": a}), atomic_path(a) as tmp:
        tmp.write_text("half")
        raise foreign
    assert info.value is foreign
    assert list(tmp_path.iterdir()) == []


def test_transaction_ends_with_its_block(tmp_path):
    """After the ``with`` block, a write to a former output goes straight to its file.

    Written against a mutation-run survivor of dmeda_ctrl/io/files.py.
    """
    a = tmp_path / "a.txt"
    with OutputFiles({"--a": a}):
        atomic_write_text(a, "staged")
        assert not a.exists()
    atomic_write_text(a, "direct")
    assert a.read_text() == "direct"
    with pytest.raises(RuntimeError, match="boom"), OutputFiles({"--a": a}):
        raise RuntimeError("boom")
    atomic_write_text(a, "direct again")
    assert a.read_text() == "direct again"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_a_name_at_the_file_system_limit_is_writable(tmp_path):
    """255 characters is a legal name: its temporary must not exceed the limit (it did, with
    the whole name inside '.NAME.dmeda-tmp-PID-XXXX.SUFFIX'); one more is a plain refusal."""
    target = tmp_path / ("c" * 251 + ".csv")
    atomic_write_text(target, "x")
    assert target.read_text() == "x" and _names(tmp_path) == [target.name]
    with output_directory(tmp_path / ("d" * 255), "dmeda test") as tmp:
        (tmp / "a.txt").write_text("a")
    assert (tmp_path / ("d" * 255) / "a.txt").is_file()
    with pytest.raises(OutputPathError, match="File name too long"):
        atomic_write_text(tmp_path / ("e" * 256), "x")


def test_open_temporary_empties_a_temporary_that_holds_an_earlier_write(tmp_path):
    """Opened without truncation: a new temporary is written as it is, one that holds an earlier
    write (a staged output written again) is emptied first."""
    from dmeda_ctrl.io import open_temporary, open_temporary_fd

    path = tmp_path / "out.bin"
    with OutputFiles({"--out": path}):
        for data in (b"a longer first write\n", b"short\n"):
            with atomic_path(path) as tmp, open_temporary(tmp) as fh:
                fh.write(data)
    assert path.read_bytes() == b"short\n" and list(tmp_path.iterdir()) == [path]
    held = tmp_path / "held.tmp"
    held.write_bytes(b"earlier")
    fd = open_temporary_fd(held)
    try:
        assert os.fstat(fd).st_size == 0 and os.write(fd, b"x") == 1
    finally:
        os.close(fd)
    assert held.read_bytes() == b"x"


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_a_child_forked_inside_atomic_path_that_drops_the_block_leaves_the_temporary(tmp_path):
    """The child's copy of the open block is collected there: the parent's temporary stays,
    and the parent's block still renames it into place."""
    import gc

    block = atomic_path(tmp_path / "out.txt")
    tmp = block.__enter__()
    tmp.write_text("parent")
    pid = os.fork()
    if pid == 0:
        del block
        gc.collect()
        os._exit(0 if tmp.exists() else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0 and tmp.exists()
    block.__exit__(None, None, None)
    assert (tmp_path / "out.txt").read_text() == "parent"


def test_an_entered_atomic_path_dropped_unexited_removes_its_temporary_and_the_folders_it_made(tmp_path):
    """Entered by hand (as a stream keeps it open) and dropped with no exit: nothing is left;
    exited, the block is not undone again when it is dropped."""
    import gc

    block = atomic_path(tmp_path / "made" / "out.txt")
    tmp = block.__enter__()
    tmp.write_text("half")
    del block
    gc.collect()
    assert _names(tmp_path) == []
    block = atomic_path(tmp_path / "kept.txt")
    block.__enter__().write_text("whole")
    block.__exit__(None, None, None)
    del block
    gc.collect()
    assert (tmp_path / "kept.txt").read_text() == "whole"


def test_atomic_path_without_create_removes_only_a_temporary_the_block_created(tmp_path):
    """create=False: the block creates the temporary exclusively.  Failing after that, the
    temporary goes; failing *because* the name exists (EEXIST on its name), the file there is
    not the toolbox's and stays (the error names the user's file); never created, nothing."""
    with pytest.raises(OSError, match="disk"), atomic_path(tmp_path / "a.txt", create=False) as tmp:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL))
        raise OSError(errno.ENOSPC, "disk full")
    assert _names(tmp_path) == []
    with (
        pytest.raises(OutputPathError, match=r"cannot write '.*b\.txt': File exists") as err,
        atomic_path(tmp_path / "b.txt", create=False) as tmp,
    ):
        tmp.write_text("another's")  # a file of that name appears first
        os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
    assert "dmeda-tmp" not in str(err.value) and tmp.read_text() == "another's"
    tmp.unlink()
    with pytest.raises(ValueError, match="before"), atomic_path(tmp_path / "c.txt", create=False):
        raise ValueError("before the file")
    assert _names(tmp_path) == []
    with atomic_path(tmp_path / "d.txt", create=False) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        os.write(fd, b"d")
        os.close(fd)
    assert (tmp_path / "d.txt").read_bytes() == b"d" and _names(tmp_path) == ["d.txt"]


def test_is_staged_says_whether_atomic_path_writes_to_the_transactions_temporary(tmp_path):
    out, other = tmp_path / "run.csv", tmp_path / "other.csv"
    assert not is_staged(out)  # no transaction
    with OutputFiles({"--csv": out}):
        assert is_staged(out) and is_staged(str(out)) and not is_staged(other)
        assert not is_staged(out, suffix=".tmp")  # atomic_path would not stage it either
        with atomic_path(out) as tmp:
            assert tmp.exists()  # the staged temporary, made when the output was declared
            tmp.write_text("x")
    assert out.read_text() == "x" and not is_staged(out)


def test_write_all_writes_what_short_writes_leave_and_refuses_a_write_of_nothing(tmp_path, monkeypatch):
    """A short write (a signal, a pipe) is followed by the rest; a write taking no bytes is an
    error naming the file given (not a loop without end); without a name, none is made up."""
    from dmeda_ctrl.io import write_all

    target = tmp_path / "out.bin"
    real_write = os.write
    fd = os.open(target, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        monkeypatch.setattr(os, "write", lambda f, data: real_write(f, bytes(data)[:3]))
        assert write_all(fd, b"0123456789") == 10
        monkeypatch.setattr(os, "write", lambda f, data: 0)
        with pytest.raises(OSError, match="the file took no bytes") as err:
            write_all(fd, b"x", target)
        assert err.value.errno == errno.EIO and err.value.filename == os.fspath(target)
        with pytest.raises(OSError) as err:
            write_all(fd, b"x")
        assert err.value.filename is None
    finally:
        monkeypatch.undo()
        os.close(fd)
    assert target.read_bytes() == b"0123456789"
