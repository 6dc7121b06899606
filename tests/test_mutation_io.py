"""Tests written against mutants of ``dmeda_ctrl/io/folders.py`` and ``temporaries.py`` that
survived ``tests/test_io.py`` (docs/testing.rst).

Failures of the operating system (a rename, a chmod, a removal that fails) are provoked by
patching the one ``os`` function for the one path concerned, since the tests may run as root.
"""

from __future__ import annotations

import errno
import inspect
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from dmeda_ctrl.errors import OutputPathError, OutputWriteError
from dmeda_ctrl.io import (
    OUTPUT_MARKER,
    atomic_directory,
    atomic_write_text,
    check_output_directory,
    clean_stale_fmu_folders,
    clean_stale_temporaries,
    dumps_json,
    folders,
    output_directory,
    temporaries,
)

MARKER_LIMIT = 2**24  # bytes: a larger marker is not read


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _dmeda_folder(path: Path, files: tuple[str, ...] = ("a.txt",)) -> Path:
    with output_directory(path, "dmeda test") as tmp:
        for f in files:
            (tmp / f).write_text(f)
    return path


def _marker(files: list[str]) -> str:
    return json.dumps({"command": "dmeda test", "files": files})


# --------------------------------------------------------------------------- the marker
def test_marker_that_is_a_symbolic_link_is_no_marker(tmp_path):
    """Kills the ``S_ISREG`` test of the marker removed / ``or`` -> ``and``: a marker that is
    a link to a valid marker elsewhere does not make a user's folder replaceable."""
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text(_marker(["thesis.tex"]))
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    (out / OUTPUT_MARKER).symlink_to(elsewhere)
    with pytest.raises(OutputPathError, match="not empty and was not written by dmeda"):
        check_output_directory(out, force=True)


@pytest.mark.parametrize("size, readable", [(MARKER_LIMIT, True), (MARKER_LIMIT + 1, False)])
def test_marker_size_limit_is_16_mib(tmp_path, size, readable):
    """Kills ``st_size > 2**24`` -> ``>=``, ``3**24``, ``2**25``: a valid marker padded with
    spaces to exactly 2**24 bytes is read, one byte more is not."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("a")
    text = _marker(["a.txt"])
    (out / OUTPUT_MARKER).write_text(text + " " * (size - len(text)))
    assert (out / OUTPUT_MARKER).stat().st_size == size
    if readable:
        assert check_output_directory(out, force=True) == out.resolve()
    else:
        with pytest.raises(OutputPathError, match="not written by dmeda"):
            check_output_directory(out, force=True)


def test_marker_is_written_in_the_canonical_json_form(tmp_path):
    """Kills ``indent=2`` -> ``indent=3``: the marker is ``dumps_json(..., indent=2)`` plus a
    newline, byte for byte."""
    out = _dmeda_folder(tmp_path / "out")
    text = (out / OUTPUT_MARKER).read_text()
    assert text == dumps_json(json.loads(text), indent=2) + "\n"
    assert '\n  "command": "dmeda test"' in text


# --------------------------------------------------------------------------- folder entries
def test_folder_entries_cap(tmp_path):
    """Kills ``len(out) > cap`` removed / ``>=``: up to *cap* entries are listed, more give None."""
    for name in ("a", "b", "c"):
        (tmp_path / name).write_text(name)
    assert folders._folder_entries(tmp_path, cap=3) == {"a", "b", "c"}
    assert folders._folder_entries(tmp_path, cap=2) is None


def test_folder_with_too_many_entries_is_refused(tmp_path, monkeypatch):
    """Kills the ``entries is None`` refusal removed (a cap of 3 instead of 100 000)."""
    out = _dmeda_folder(tmp_path / "out", ("a.txt", "b.txt", "c.txt", "d.txt"))
    real = folders._folder_entries
    monkeypatch.setattr(folders, "_folder_entries", lambda folder, cap=3: real(folder, cap))
    with pytest.raises(
        OutputPathError, match="holds more than 100,000 entries, more than dmeda checks; choose"
    ):
        check_output_directory(out, force=True)
    assert "more than :data:`MAX_CHECKED_ENTRIES` (100 000) entries" in " ".join(
        check_output_directory.__doc__.split()
    )
    assert inspect.signature(real).parameters["cap"].default == folders.MAX_CHECKED_ENTRIES == 100_000


@pytest.mark.parametrize(
    "extra, shown",
    [(("u1", "u2", "u3"), "(u1, u2, u3)"), (("u1", "u2", "u3", "u4"), "(u1, u2, u3, ...)")],
)
def test_extra_files_shown_are_the_first_three(tmp_path, extra, shown):
    """Kills ``extra[:3]`` -> ``[:4]`` and ``len(extra) > 3`` -> ``>=`` / ``> 4``."""
    out = _dmeda_folder(tmp_path / "out")
    for name in extra:
        (out / name).write_text("mine")
    with pytest.raises(OutputPathError) as info:
        check_output_directory(out, force=True)
    assert f"holds files dmeda did not write {shown}; choose a new folder" in str(info.value)


# --------------------------------------------------------------------------- check_output_directory
@pytest.mark.parametrize("name", ["", "   "])
def test_empty_folder_name_is_refused_as_such(name):
    """Kills the empty-name check removed (the name would resolve to the current folder)."""
    with pytest.raises(OutputPathError, match="^output folder: empty name$"):
        check_output_directory(name, force=True)


def test_unlistable_folder_is_refused_with_the_reason(tmp_path, monkeypatch):
    """Kills the translation of an ``iterdir`` failure removed."""
    out = tmp_path / "out"
    out.mkdir()

    def iterdir(self: Path):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "iterdir", iterdir)
    with pytest.raises(OutputPathError, match=r"output folder '.*out': Permission denied"):
        check_output_directory(out)


def test_output_directory_default_is_no_force(tmp_path):
    """Kills ``force: bool = False`` -> ``True`` in ``output_directory``."""
    out = _dmeda_folder(tmp_path / "out")
    with pytest.raises(OutputPathError, match="pass --force"), output_directory(out, "dmeda test"):
        pytest.fail("the block must not run")
    assert (out / "a.txt").read_text() == "a.txt"


# --------------------------------------------------------------------------- atomic_directory
def test_atomic_directory_refuses_a_file_and_a_non_empty_folder_without_overwrite(tmp_path):
    """Kills the two refusals at the start of ``atomic_directory`` removed."""
    f = tmp_path / "report.txt"
    f.write_text("x")
    with pytest.raises(OutputPathError, match="exists and is not a folder"), atomic_directory(f):
        pytest.fail("the block must not run")
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("keep")
    with pytest.raises(OutputPathError, match="is not empty"), atomic_directory(out, overwrite=False):
        pytest.fail("the block must not run")
    assert f.read_text() == "x" and _names(out) == ["keep.txt"]
    with atomic_directory(tmp_path / "empty", overwrite=False) as tmp:
        (tmp / "new.txt").write_text("new")
    assert _names(tmp_path / "empty") == ["new.txt"]


def test_atomic_directory_cleans_stale_temporaries_beside_it(tmp_path, dead_pid):
    """Kills ``clean_stale_temporaries(target.parent)`` removed."""
    stale = tmp_path / f".out.dmeda-tmp-{dead_pid}-abc"
    stale.mkdir()
    (stale / "half.png").write_text("x")
    with atomic_directory(tmp_path / "out") as tmp:
        (tmp / "a.txt").write_text("a")
    assert _names(tmp_path) == ["out"]


def test_atomic_directory_failing_to_make_its_temporary_removes_the_new_folders(tmp_path, monkeypatch):
    """Kills ``_remove_created(created)`` and the ``_write_error`` raise removed: mkdtemp
    failing with ENOSPC is an OutputWriteError naming the target; the folders made for it
    are gone."""

    def mkdtemp(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "new" / "x"))

    monkeypatch.setattr(folders.tempfile, "mkdtemp", mkdtemp)
    target = tmp_path / "new" / "deeper" / "out"
    with (
        pytest.raises(OutputWriteError, match=r"cannot write '.*deeper/out': No space left on device"),
        atomic_directory(target),
    ):
        pytest.fail("the block must not run")
    assert _names(tmp_path) == []


def test_atomic_directory_under_a_file_names_the_target(tmp_path):
    f = tmp_path / "report.txt"
    f.write_text("x")
    with (
        pytest.raises(OutputPathError, match=r"cannot write '.*report.txt/sub/out'"),
        atomic_directory(f / "sub" / "out"),
    ):
        pytest.fail("the block must not run")


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_output_folder_permissions_follow_the_umask(tmp_path, umask):
    """Kills the ``chmod`` of the new folder removed, ``&`` -> ``|`` and ``0o777`` -> ``0o1000``:
    the folder gets ``0o777 & ~umask`` like a folder made by ``mkdir`` (not mkdtemp's 0o700)."""
    old = os.umask(umask)
    try:
        with atomic_directory(tmp_path / "out") as tmp:
            (tmp / "a.txt").write_text("a")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o777 & ~umask


def _fail(monkeypatch, name: str, when) -> None:
    """Patch ``os.NAME`` to raise EIO when ``when(*args)`` is true."""
    real = getattr(os, name)

    def patched(*args, **kwargs):
        if when(*args):
            raise OSError(errno.EIO, "Input/output error", os.fspath(args[0]))
        return real(*args, **kwargs)

    monkeypatch.setattr(os, name, patched)


def _is_temp(path) -> bool:
    return ".dmeda-tmp-" in os.fspath(path)


def _failing_write_keeps_the_old_folder(tmp_path: Path, monkeypatch, name: str, when) -> None:
    """``atomic_directory`` over an existing ``out`` while ``os.NAME`` fails when ``when(out, *args)``:
    one-line error naming the target, the old folder kept under its name, nothing else left."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    _fail(monkeypatch, name, lambda *args: when(out, *args))
    with (
        pytest.raises(OutputWriteError, match=r"cannot write '.*out': Input/output error"),
        atomic_directory(out) as tmp,
    ):
        (tmp / "new.txt").write_text("new")
    assert _names(tmp_path) == ["out"] and _names(out) == ["old.txt"]


def test_chmod_failure_names_the_target_and_keeps_the_old_folder(tmp_path, monkeypatch):
    """Kills the raise after a failing ``chmod`` of the new folder removed."""
    _failing_write_keeps_the_old_folder(tmp_path, monkeypatch, "chmod", lambda out, path, *_: _is_temp(path))


def test_failing_to_move_the_old_folder_aside_names_the_target(tmp_path, monkeypatch):
    """Kills the raise after a failing ``os.replace(target, old)`` removed."""
    _failing_write_keeps_the_old_folder(
        tmp_path, monkeypatch, "replace", lambda out, src, *_: Path(src) == out.resolve()
    )


def test_failing_to_move_the_new_folder_in_puts_the_old_one_back(tmp_path, monkeypatch):
    """Kills the ``os.replace(old, target)`` roll-back (and its ``if``) and the raise removed:
    the old folder is back under its name, nothing else is left."""
    _failing_write_keeps_the_old_folder(tmp_path, monkeypatch, "replace", lambda out, src, *_: _is_temp(src))
    with (
        pytest.raises(OutputWriteError, match="cannot write"),
        atomic_directory(tmp_path / "fresh") as tmp,
    ):
        (tmp / "new.txt").write_text("new")
    assert _names(tmp_path) == ["out"]


def _stuck_unlink(monkeypatch, stuck: str) -> None:
    """``os.unlink`` of a file named *stuck* fails (as on a file the user may not remove)."""
    real = os.unlink

    def unlink(path, *args, **kwargs):
        if os.fspath(path).endswith(stuck):
            raise PermissionError(errno.EPERM, "Operation not permitted", os.fspath(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(os, "unlink", unlink)


def test_a_failing_clean_up_does_not_hide_the_error_of_the_block(tmp_path, monkeypatch):
    """Kills ``rmtree(tmp, ignore_errors=True)`` -> ``False``: the block's own error is raised,
    not the clean-up's."""
    _stuck_unlink(monkeypatch, "stuck.txt")
    with (
        pytest.raises(RuntimeError, match="boom"),
        atomic_directory(tmp_path / "out") as tmp,
    ):
        (tmp / "stuck.txt").write_text("x")
        raise RuntimeError("boom")
    assert not (tmp_path / "out").exists()


def test_a_failing_removal_of_the_old_folder_does_not_fail_the_write(tmp_path, monkeypatch):
    """Kills ``rmtree(old, ignore_errors=True)`` -> ``False``: the new folder is in place; the
    old one stays as a stale ``.out.dmeda-old-PID`` for a later run to clean."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "stuck.txt").write_text("old")
    _stuck_unlink(monkeypatch, "stuck.txt")
    with atomic_directory(out) as tmp:
        (tmp / "new.txt").write_text("new")
    assert _names(out) == ["new.txt"]
    assert _names(tmp_path) == sorted([f".out.dmeda-old-{os.getpid()}", "out"])


# --------------------------------------------------------------------------- temporaries
@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_written_files_follow_the_umask_and_leave_it_alone(tmp_path, umask):
    """Kills the ``chmod`` of a written file removed (mkstemp's 0o600 would stay) and the
    restoring ``os.umask(mask)`` removed from ``_umask`` (the process's umask would become 0)."""
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "a.txt", "a")
        current = os.umask(umask)
    finally:
        os.umask(old)
    assert current == umask
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o666 & ~umask


def test_temporaries_of_a_running_process_are_left_and_the_process_is_not_signalled(tmp_path):
    """Kills ``os.kill(pid, 0)`` -> ``os.kill(pid, 1)`` (SIGHUP would end the process) and the
    live answer ``return True`` -> None / False (its temporary would be removed)."""
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        temp = tmp_path / f".out.dmeda-tmp-{child.pid}-abc"
        temp.write_text("being written")
        old = tmp_path / f".q.csv.dmeda-old-{child.pid}"
        old.write_text("previous q")
        assert clean_stale_temporaries(tmp_path) == []
        with pytest.raises(subprocess.TimeoutExpired):
            child.wait(timeout=0.5)  # still running: it was asked about, not signalled
        assert _names(tmp_path) == sorted([temp.name, old.name])
    finally:
        child.kill()
        child.wait()


def test_a_pid_too_large_to_ask_about_is_left_alone(tmp_path):
    """Kills ``return True`` on OverflowError -> None / False: a PID beyond the OS's range
    cannot be asked about, so its entry is not touched."""
    temp = tmp_path / f".out.dmeda-tmp-{10**30}-abc"
    temp.write_text("x")
    assert clean_stale_temporaries(tmp_path) == []
    assert temp.exists()


def test_entries_of_other_users_are_left_alone(tmp_path, dead_pid, monkeypatch):
    """Kills ``getuid is None or ...`` -> ``is not None`` in ``_mine``: seen from another user
    (a patched ``os.getuid``) our stale temporaries are not theirs to clean."""
    (tmp_path / f".out.dmeda-tmp-{dead_pid}-abc").write_text("x")
    (tmp_path / f"dmeda_fmu_{dead_pid}_abc").mkdir()
    uid = os.getuid()
    monkeypatch.setattr(os, "getuid", lambda: uid + 1)
    assert clean_stale_temporaries(tmp_path) == []
    assert clean_stale_fmu_folders(tmp_path) == []
    monkeypatch.setattr(os, "getuid", lambda: uid)
    assert len(clean_stale_temporaries(tmp_path)) == 1
    assert len(clean_stale_fmu_folders(tmp_path)) == 1
    assert _names(tmp_path) == []


def test_stale_symbolic_links_are_removed_without_following_them(tmp_path, dead_pid):
    """Kills ``entry.stat(follow_symlinks=False)`` -> ``True`` (a dangling link could not be
    stat-ed and would stay): a stale link is removed, what it points to is kept."""
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("keep")
    dangling = tmp_path / f".a.dmeda-tmp-{dead_pid}-x"
    dangling.symlink_to(tmp_path / "nowhere")
    to_dir = tmp_path / f".b.dmeda-tmp-{dead_pid}-y"
    to_dir.symlink_to(real)
    assert sorted(clean_stale_temporaries(tmp_path)) == sorted([dangling, to_dir])
    assert _names(tmp_path) == ["real"] and _names(real) == ["keep.txt"]


def test_fmu_folder_names_on_a_symbolic_link_are_not_followed(tmp_path, dead_pid):
    """Kills ``follow_symlinks=False`` -> ``True`` in ``clean_stale_fmu_folders``: a link named
    like an extraction folder is not one (not removed, not reported), its target is kept."""
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("keep")
    (tmp_path / f"dmeda_fmu_{dead_pid}_link").symlink_to(real)
    assert clean_stale_fmu_folders(tmp_path) == []
    assert _names(tmp_path) == sorted(["real", f"dmeda_fmu_{dead_pid}_link"])
    assert _names(real) == ["keep.txt"]


def test_unlistable_folders_give_nothing(tmp_path):
    """Kills ``return handled`` / ``return removed`` -> None when the folder cannot be listed."""
    assert clean_stale_temporaries(tmp_path / "missing") == []
    assert clean_stale_fmu_folders(tmp_path / "missing") == []


class _VanishedEntry:
    """A directory entry removed between the listing and its ``stat``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def stat(self, follow_symlinks: bool = True) -> os.stat_result:
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", self.name)


def test_entries_vanishing_during_the_clean_are_skipped(tmp_path, dead_pid, monkeypatch):
    """Kills the ``continue`` after a failing ``entry.stat`` removed (both cleaners)."""
    names = [f".out.dmeda-tmp-{dead_pid}-abc", f"dmeda_fmu_{dead_pid}_abc"]
    monkeypatch.setattr(temporaries.os, "scandir", lambda base: iter([_VanishedEntry(n) for n in names]))
    assert clean_stale_temporaries(tmp_path) == []
    assert clean_stale_fmu_folders(tmp_path) == []


def test_a_stale_entry_that_cannot_be_removed_does_not_fail_the_clean(tmp_path, dead_pid, monkeypatch):
    """Kills ``rmtree(..., ignore_errors=True)`` -> ``False`` in ``_remove`` and in
    ``clean_stale_fmu_folders``: a file that cannot be removed leaves its folder in place and
    the clean goes on."""
    for name in (f".out.dmeda-tmp-{dead_pid}-abc", f"dmeda_fmu_{dead_pid}_abc"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "stuck.txt").write_text("x")
    _stuck_unlink(monkeypatch, "stuck.txt")
    assert clean_stale_temporaries(tmp_path) == [tmp_path / f".out.dmeda-tmp-{dead_pid}-abc"]
    assert clean_stale_fmu_folders(tmp_path) == [tmp_path / f"dmeda_fmu_{dead_pid}_abc"]


def test_errors_about_the_temporary_folder_name_the_target(tmp_path):
    """Kills ``_names_temp`` / ``_errors_name_target`` changes: an OSError inside the block
    about a path in the temporary folder names the target instead (and is an
    OutputPathError); one about another path is re-raised as it is."""
    target = tmp_path / "out"
    with pytest.raises(OutputPathError) as info, atomic_directory(target) as tmp:
        (tmp / "missing" / "x.txt").write_text("x")
    assert str(info.value) == f"cannot write {os.fspath(target.resolve())!r}: No such file or directory"
    assert "dmeda-tmp" not in str(info.value)
    elsewhere = tmp_path / "elsewhere" / "x.txt"
    with pytest.raises(FileNotFoundError) as info2, atomic_directory(target):
        elsewhere.write_text("x")
    assert info2.value.filename == os.fspath(elsewhere)
    with pytest.raises(OSError, match="no file name") as info3, atomic_directory(target):
        raise OSError(errno.EIO, "no file name")
    assert type(info3.value) is OSError
    assert _names(tmp_path) == []


def test_errors_naming_the_temporary_as_second_file_name_the_target(tmp_path):
    """Kills ``(exc.filename, exc.filename2)`` losing its second name (a rename's target)."""
    target = tmp_path / "out"
    with (
        pytest.raises(OutputWriteError, match=r"cannot write '.*out': Input/output error"),
        atomic_directory(target) as tmp,
    ):
        # OSError(errno, strerror, filename, winerror, filename2), as a failing rename raises
        raise OSError(errno.EIO, "Input/output error", "/somewhere/else", None, os.fspath(tmp / "f"))


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd (Linux)")
def test_writes_do_not_leak_file_descriptors(tmp_path):
    """Kills ``os.close(fd)`` of the temporary removed (one descriptor leaked per write)."""
    atomic_write_text(tmp_path / "warm.txt", "x")
    before = len(os.listdir("/proc/self/fd"))
    for i in range(20):
        atomic_write_text(tmp_path / f"{i}.txt", "x")
    assert len(os.listdir("/proc/self/fd")) <= before


def test_a_failing_rename_of_a_written_file_is_an_error_naming_it(tmp_path, monkeypatch):
    """Kills the raise after a failing ``chmod``/``os.replace`` of the temporary file removed
    (the write would silently not happen)."""
    (tmp_path / "b.txt").write_text("old")
    _fail(monkeypatch, "replace", lambda src, dst, *_: _is_temp(src))
    for name in ("a.txt", "b.txt"):
        with pytest.raises(OutputWriteError, match=rf"cannot write '.*{name}': Input/output error"):
            atomic_write_text(tmp_path / name, "new")
    assert (tmp_path / "b.txt").read_text() == "old" and not (tmp_path / "a.txt").exists()


@pytest.mark.parametrize("tag", ["", "ssp_", "build_", "123_"])
def test_fmu_temp_folders_are_read_back_as_this_live_process_s(tag, tmp_path):
    """The one naming rule of FMU temporary folders is the one the stale-folder cleaner parses:
    the pid it reads is this process's, whatever the tag, so a live folder is never removed."""
    import tempfile

    from dmeda_ctrl.io import clean_stale_fmu_folders, fmu_temp_prefix
    from dmeda_ctrl.io.temporaries import _FMU_STALE

    folder = Path(tempfile.mkdtemp(prefix=fmu_temp_prefix(tag), dir=tmp_path))
    assert int(_FMU_STALE.match(folder.name)["pid"]) == os.getpid()
    assert clean_stale_fmu_folders(tmp_path) == [] and folder.is_dir()
