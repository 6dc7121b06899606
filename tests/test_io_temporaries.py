"""Stale temporaries of killed runs and the temporaries of a write (``dmeda_ctrl/io/temporaries.py``).

Failures of the operating system (a rename, a chmod, a removal that fails) are provoked by
patching the one ``os`` function for the one path concerned, since the tests may run as root.
"""

from __future__ import annotations

import errno
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from test_io_folders import _fail, _is_temp, _names, _stuck_unlink

from dmeda_ctrl.errors import OutputPathError, OutputWriteError
from dmeda_ctrl.io import (
    atomic_directory,
    atomic_write_text,
    clean_stale_fmu_folders,
    clean_stale_temporaries,
    temporaries,
)

# -- From the mutation run of dmeda_ctrl/io/temporaries.py -----------------------------------------


# --------------------------------------------------------------------------- temporaries
@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_written_files_follow_the_umask_and_leave_it_alone(tmp_path, umask):
    """Kills the ``chmod`` of a written file removed (mkstemp's 0o600 would stay) and the
    restoring ``os.umask(mask)`` removed from ``_umask`` (the process's umask would become 0).

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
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
    live answer ``return True`` -> None / False (its temporary would be removed).

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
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
    cannot be asked about, so its entry is not touched.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    temp = tmp_path / f".out.dmeda-tmp-{10**30}-abc"
    temp.write_text("x")
    assert clean_stale_temporaries(tmp_path) == []
    assert temp.exists()


def test_entries_of_other_users_are_left_alone(tmp_path, dead_pid, monkeypatch):
    """Kills ``getuid is None or ...`` -> ``is not None`` in ``_mine``: seen from another user
    (a patched ``os.getuid``) our stale temporaries are not theirs to clean.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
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
    stat-ed and would stay): a stale link is removed, what it points to is kept.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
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
    like an extraction folder is not one (not removed, not reported), its target is kept.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("keep")
    (tmp_path / f"dmeda_fmu_{dead_pid}_link").symlink_to(real)
    assert clean_stale_fmu_folders(tmp_path) == []
    assert _names(tmp_path) == sorted(["real", f"dmeda_fmu_{dead_pid}_link"])
    assert _names(real) == ["keep.txt"]


def test_unlistable_folders_give_nothing(tmp_path):
    """Kills ``return handled`` / ``return removed`` -> None when the folder cannot be listed.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    assert clean_stale_temporaries(tmp_path / "missing") == []
    assert clean_stale_fmu_folders(tmp_path / "missing") == []


class _VanishedEntry:
    """A directory entry removed between the listing and its ``stat``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def stat(self, follow_symlinks: bool = True) -> os.stat_result:
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", self.name)


def test_entries_vanishing_during_the_clean_are_skipped(tmp_path, dead_pid, monkeypatch):
    """Kills the ``continue`` after a failing ``entry.stat`` removed (both cleaners).

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    names = [f".out.dmeda-tmp-{dead_pid}-abc", f"dmeda_fmu_{dead_pid}_abc"]
    monkeypatch.setattr(temporaries.os, "scandir", lambda base: iter([_VanishedEntry(n) for n in names]))
    assert clean_stale_temporaries(tmp_path) == []
    assert clean_stale_fmu_folders(tmp_path) == []


def test_a_stale_entry_that_cannot_be_removed_does_not_fail_the_clean(tmp_path, dead_pid, monkeypatch):
    """Kills ``rmtree(..., ignore_errors=True)`` -> ``False`` in ``_remove`` and in
    ``clean_stale_fmu_folders``: a file that cannot be removed leaves its folder in place and
    the clean goes on.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    for name in (f".out.dmeda-tmp-{dead_pid}-abc", f"dmeda_fmu_{dead_pid}_abc"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "stuck.txt").write_text("x")
    _stuck_unlink(monkeypatch, "stuck.txt")
    assert clean_stale_temporaries(tmp_path) == [tmp_path / f".out.dmeda-tmp-{dead_pid}-abc"]
    assert clean_stale_fmu_folders(tmp_path) == [tmp_path / f"dmeda_fmu_{dead_pid}_abc"]


def test_errors_about_the_temporary_folder_name_the_target(tmp_path):
    """Kills ``_names_temp`` / ``_errors_name_target`` changes: an OSError inside the block
    about a path in the temporary folder names the target instead (and is an
    OutputPathError); one about another path is re-raised as it is.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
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
    """Kills ``(exc.filename, exc.filename2)`` losing its second name (a rename's target).

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    target = tmp_path / "out"
    with (
        pytest.raises(OutputWriteError, match=r"cannot write '.*out': Input/output error"),
        atomic_directory(target) as tmp,
    ):
        # OSError(errno, strerror, filename, winerror, filename2), as a failing rename raises
        raise OSError(errno.EIO, "Input/output error", "/somewhere/else", None, os.fspath(tmp / "f"))


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd (Linux)")
def test_writes_do_not_leak_file_descriptors(tmp_path):
    """Kills ``os.close(fd)`` of the temporary removed (one descriptor leaked per write).

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    atomic_write_text(tmp_path / "warm.txt", "x")
    before = len(os.listdir("/proc/self/fd"))
    for i in range(20):
        atomic_write_text(tmp_path / f"{i}.txt", "x")
    assert len(os.listdir("/proc/self/fd")) <= before


def test_a_failing_rename_of_a_written_file_is_an_error_naming_it(tmp_path, monkeypatch):
    """Kills the raise after a failing ``chmod``/``os.replace`` of the temporary file removed
    (the write would silently not happen).

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    (tmp_path / "b.txt").write_text("old")
    _fail(monkeypatch, "replace", lambda src, dst, *_: _is_temp(src))
    for name in ("a.txt", "b.txt"):
        with pytest.raises(OutputWriteError, match=rf"cannot write '.*{name}': Input/output error"):
            atomic_write_text(tmp_path / name, "new")
    assert (tmp_path / "b.txt").read_text() == "old" and not (tmp_path / "a.txt").exists()


@pytest.mark.parametrize("tag", ["", "ssp_", "build_", "123_"])
def test_fmu_temp_folders_are_read_back_as_this_live_process_s(tag, tmp_path):
    """The one naming rule of FMU temporary folders is the one the stale-folder cleaner parses:
    the pid it reads is this process's, whatever the tag, so a live folder is never removed.

    Written against a mutation-run survivor of dmeda_ctrl/io/temporaries.py.
    """
    import tempfile

    from dmeda_ctrl.io import clean_stale_fmu_folders, fmu_temp_prefix
    from dmeda_ctrl.io.temporaries import _FMU_STALE

    folder = Path(tempfile.mkdtemp(prefix=fmu_temp_prefix(tag), dir=tmp_path))
    assert int(_FMU_STALE.match(folder.name)["pid"]) == os.getpid()
    assert clean_stale_fmu_folders(tmp_path) == [] and folder.is_dir()


# -- Stale temporaries -----------------------------------------------------------------------------


# --------------------------------------------------------------------------- stale temporaries
def test_stale_temporaries_of_dead_processes_are_cleaned(tmp_path, dead_pid):
    live = os.getpid()
    (tmp_path / f".out.dmeda-tmp-{dead_pid}-abc").mkdir()
    (tmp_path / f".out.dmeda-tmp-{dead_pid}-abc" / "half.png").write_text("x")
    (tmp_path / f".p.png.dmeda-tmp-{dead_pid}-xyz.png").write_text("half")
    (tmp_path / f".q.csv.dmeda-old-{dead_pid}").write_text("previous q")  # q.csv missing: put back
    (tmp_path / "r.csv").write_text("new r")
    (tmp_path / f".r.csv.dmeda-old-{dead_pid}").write_text("previous r")  # r.csv exists: removed
    (tmp_path / f".s.dmeda-tmp-{live}-abc").write_text("running")  # alive: untouched
    (tmp_path / ".bashrc").write_text("user")
    (tmp_path / f".t.dmeda-tmp-{dead_pid}").write_text("no suffix: not ours")
    handled = clean_stale_temporaries(tmp_path)
    assert len(handled) == 4
    assert _names(tmp_path) == sorted(
        [".bashrc", f".s.dmeda-tmp-{live}-abc", f".t.dmeda-tmp-{dead_pid}", "q.csv", "r.csv"]
    )
    assert (tmp_path / "q.csv").read_text() == "previous q" and (tmp_path / "r.csv").read_text() == "new r"


def test_next_write_cleans_stale_temporaries(tmp_path, dead_pid):
    (tmp_path / f".x.csv.dmeda-tmp-{dead_pid}-k.csv").write_text("half")
    atomic_write_text(tmp_path / "x.csv", "ok")
    assert _names(tmp_path) == ["x.csv"]


def test_a_process_tidies_a_folder_at_its_first_write_there_and_the_next_process_again(
    tmp_path, dead_pid, monkeypatch
):
    """Listing the folder at every write would cost more than writing a small file: a process
    cleans a folder once; what a run killed since then leaves, the next process cleans."""
    monkeypatch.setattr(temporaries, "_TIDIED", set())
    atomic_write_text(tmp_path / "x.csv", "ok")  # the first write here: the folder is tidied
    stale = tmp_path / f".x.csv.dmeda-tmp-{dead_pid}-k.csv"
    stale.write_text("half")
    atomic_write_text(tmp_path / "x.csv", "again")
    assert stale.exists()  # not listed again by this process
    (tmp_path / "sub").mkdir()  # another folder: tidied at its first write
    (tmp_path / "sub" / stale.name).write_text("half")
    atomic_write_text(tmp_path / "sub" / "x.csv", "ok")
    assert _names(tmp_path / "sub") == ["x.csv"]
    code = (
        f"from dmeda_ctrl.io import atomic_write_text; atomic_write_text({str(tmp_path / 'x.csv')!r}, 'new')"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    assert _names(tmp_path) == ["sub", "x.csv"] and (tmp_path / "x.csv").read_text() == "new"


def test_a_relative_folder_is_tidied_again_after_a_change_of_folder(tmp_path, dead_pid, monkeypatch):
    """The same relative name is another folder after a chdir: it is not taken as tidied."""
    monkeypatch.setattr(temporaries, "_TIDIED", set())
    for name in ("a", "b"):
        (tmp_path / name / "out").mkdir(parents=True)
        (tmp_path / name / "out" / f".x.csv.dmeda-tmp-{dead_pid}-k.csv").write_text("half")
        monkeypatch.chdir(tmp_path / name)
        atomic_write_text(Path("out") / "x.csv", "ok")
        assert _names(tmp_path / name / "out") == ["x.csv"]


def test_the_memory_of_tidied_folders_is_bounded(tmp_path, monkeypatch):
    monkeypatch.setattr(temporaries, "_TIDIED", set())
    monkeypatch.setattr(temporaries, "_TIDIED_MAX", 3)
    for i in range(7):
        atomic_write_text(tmp_path / f"d{i}" / "x.csv", "ok")
        assert len(temporaries._TIDIED) <= 3


def test_stale_fmu_folders(tmp_path, dead_pid):
    (tmp_path / f"dmeda_fmu_{dead_pid}_abc").mkdir()
    (tmp_path / f"dmeda_fmu_{os.getpid()}_def").mkdir()
    (tmp_path / "dmeda_fmu_other").mkdir()
    (tmp_path / f"dmeda_fmu_{dead_pid}_file").write_text("a file, not an extraction folder")
    assert clean_stale_fmu_folders(tmp_path) == [tmp_path / f"dmeda_fmu_{dead_pid}_abc"]
    assert _names(tmp_path) == sorted(
        [f"dmeda_fmu_{os.getpid()}_def", "dmeda_fmu_other", f"dmeda_fmu_{dead_pid}_file"]
    )
