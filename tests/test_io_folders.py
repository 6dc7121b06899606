"""The output-folder rule, its marker and the atomic folder write (``dmeda_ctrl/io/folders.py``).

Failures of the operating system (a rename, a chmod, a removal that fails) are provoked by
patching the one ``os`` function for the one path concerned, since the tests may run as root.
"""

from __future__ import annotations

import errno
import hashlib
import inspect
import json
import os
import shutil
import stat
from pathlib import Path

import pytest
from test_io_files import _names

from dmeda_ctrl.errors import OutputPathError, OutputWriteError
from dmeda_ctrl.io import (
    JSON_SCHEMA,
    OUTPUT_MARKER,
    atomic_directory,
    check_output_directory,
    dumps_json,
    folders,
    output_directory,
)

MARKER_LIMIT = 2**24  # bytes: a larger marker is not read


def _dmeda_folder(path: Path, files: tuple[str, ...] = ("a.txt",)) -> Path:
    with output_directory(path, "dmeda test") as tmp:
        for f in files:
            (tmp / f).write_text(f)
    return path


def _marker(files: dict[str, str]) -> str:
    """A marker of the current format recording each file name with its text."""
    records = {
        name: {"bytes": len(text.encode()), "sha256": hashlib.sha256(text.encode()).hexdigest()}
        for name, text in files.items()
    }
    return json.dumps({"command": "dmeda test", "files": records, "folders": []})


# --------------------------------------------------------------------------- the marker
def test_marker_that_is_a_symbolic_link_is_no_marker(tmp_path):
    """Kills the ``S_ISREG`` test of the marker removed / ``or`` -> ``and``: a marker that is
    a link to a valid marker elsewhere does not make a user's folder replaceable.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text(_marker({"thesis.tex": "precious"}))
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    (out / OUTPUT_MARKER).symlink_to(elsewhere)
    with pytest.raises(OutputPathError, match="not empty and was not written by dmeda"):
        check_output_directory(out, force=True)


@pytest.mark.parametrize("size, readable", [(MARKER_LIMIT, True), (MARKER_LIMIT + 1, False)])
def test_marker_size_limit_is_16_mib(tmp_path, size, readable):
    """Kills ``st_size > 2**24`` -> ``>=``, ``3**24``, ``2**25``: a valid marker padded with
    spaces to exactly 2**24 bytes is read, one byte more is not.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("a")
    text = _marker({"a.txt": "a"})
    (out / OUTPUT_MARKER).write_text(text + " " * (size - len(text)))
    assert (out / OUTPUT_MARKER).stat().st_size == size
    if readable:
        assert check_output_directory(out, force=True) == out.resolve()
    else:
        with pytest.raises(OutputPathError, match="not written by dmeda"):
            check_output_directory(out, force=True)


def test_marker_is_written_in_the_canonical_json_form(tmp_path):
    """Kills ``indent=2`` -> ``indent=3``: the marker is ``dumps_json(..., indent=2)`` plus a
    newline, byte for byte.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    out = _dmeda_folder(tmp_path / "out")
    text = (out / OUTPUT_MARKER).read_text()
    assert text == dumps_json(json.loads(text), indent=2) + "\n"
    assert '\n  "command": "dmeda test"' in text


# --------------------------------------------------------------------------- folder entries
def test_folder_entries_cap(tmp_path):
    """Kills ``len(out) > cap`` removed / ``>=``: up to *cap* entries are listed, more give None.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    for name in ("a", "b", "c"):
        (tmp_path / name).write_text(name)
    assert folders._folder_entries(tmp_path, cap=3) == {"a", "b", "c"}
    assert folders._folder_entries(tmp_path, cap=2) is None


def test_folder_with_too_many_entries_is_refused(tmp_path, monkeypatch):
    """Kills the ``entries is None`` refusal removed (a cap of 3 instead of 100 000).

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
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
    """Kills ``extra[:3]`` -> ``[:4]`` and ``len(extra) > 3`` -> ``>=`` / ``> 4``.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    out = _dmeda_folder(tmp_path / "out")
    for name in extra:
        (out / name).write_text("mine")
    with pytest.raises(OutputPathError) as info:
        check_output_directory(out, force=True)
    assert f"holds files dmeda did not write {shown}; choose a new folder" in str(info.value)


# --------------------------------------------------------------------------- check_output_directory
@pytest.mark.parametrize("name", ["", "   "])
def test_empty_folder_name_is_refused_as_such(name):
    """Kills the empty-name check removed (the name would resolve to the current folder).

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    with pytest.raises(OutputPathError, match="^output folder: empty name$"):
        check_output_directory(name, force=True)


def test_unlistable_folder_is_refused_with_the_reason(tmp_path, monkeypatch):
    """Kills the translation of an ``iterdir`` failure removed.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    out = tmp_path / "out"
    out.mkdir()

    def iterdir(self: Path):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "iterdir", iterdir)
    with pytest.raises(OutputPathError, match=r"output folder '.*out': Permission denied"):
        check_output_directory(out)


def test_output_directory_default_is_no_force(tmp_path):
    """Kills ``force: bool = False`` -> ``True`` in ``output_directory``.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    out = _dmeda_folder(tmp_path / "out")
    with pytest.raises(OutputPathError, match="pass --force"), output_directory(out, "dmeda test"):
        pytest.fail("the block must not run")
    assert (out / "a.txt").read_text() == "a.txt"


# --------------------------------------------------------------------------- atomic_directory
def test_atomic_directory_refuses_a_file_and_a_non_empty_folder_without_overwrite(tmp_path):
    """Kills the two refusals at the start of ``atomic_directory`` removed.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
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
    """Kills ``clean_stale_temporaries(target.parent)`` removed.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    stale = tmp_path / f".out.dmeda-tmp-{dead_pid}-abc"
    stale.mkdir()
    (stale / "half.png").write_text("x")
    with atomic_directory(tmp_path / "out") as tmp:
        (tmp / "a.txt").write_text("a")
    assert _names(tmp_path) == ["out"]


def test_atomic_directory_failing_to_make_its_temporary_removes_the_new_folders(tmp_path, monkeypatch):
    """Kills ``_remove_created(created)`` and the ``_write_error`` raise removed: mkdtemp
    failing with ENOSPC is an OutputWriteError naming the target; the folders made for it
    are gone.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """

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
    """Written against a mutation-run survivor of dmeda_ctrl/io/folders.py."""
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
    the folder gets ``0o777 & ~umask`` like a folder made by ``mkdir`` (not mkdtemp's 0o700).

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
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
    """Kills the raise after a failing ``chmod`` of the new folder removed.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    _failing_write_keeps_the_old_folder(tmp_path, monkeypatch, "chmod", lambda out, path, *_: _is_temp(path))


def test_failing_to_move_the_old_folder_aside_names_the_target(tmp_path, monkeypatch):
    """Kills the raise after a failing ``os.replace(target, old)`` removed.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    _failing_write_keeps_the_old_folder(
        tmp_path, monkeypatch, "replace", lambda out, src, *_: Path(src) == out.resolve()
    )


def test_failing_to_move_the_new_folder_in_puts_the_old_one_back(tmp_path, monkeypatch):
    """Kills the ``os.replace(old, target)`` roll-back (and its ``if``) and the raise removed:
    the old folder is back under its name, nothing else is left.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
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
    not the clean-up's.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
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
    old one stays as a stale ``.out.dmeda-old-PID`` for a later run to clean.

    Written against a mutation-run survivor of dmeda_ctrl/io/folders.py.
    """
    out = tmp_path / "out"
    out.mkdir()
    (out / "stuck.txt").write_text("old")
    _stuck_unlink(monkeypatch, "stuck.txt")
    with atomic_directory(out) as tmp:
        (tmp / "new.txt").write_text("new")
    assert _names(out) == ["new.txt"]
    assert _names(tmp_path) == sorted([f".out.dmeda-old-{os.getpid()}", "out"])


# -- The output-folder rule ------------------------------------------------------------------------


def test_atomic_directory_rolls_back(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError, match="boom"), atomic_directory(out) as tmp:
        (tmp / "new.txt").write_text("new")
        raise RuntimeError("boom")
    assert _names(out) == ["keep.txt"]
    assert _names(tmp_path) == ["out"]


def test_atomic_directory_replaces(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with atomic_directory(out) as tmp:
        (tmp / "new.txt").write_text("new")
    assert _names(out) == ["new.txt"]
    assert _names(tmp_path) == ["out"]


# --------------------------------------------------------------------------- output folders
def _dmeda_folder_with_marker(path: Path) -> Path:
    with output_directory(path, "dmeda test") as tmp:
        (tmp / "a.txt").write_text("a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("b")
    return path


def test_output_directory_writes_marker_with_file_list(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    marker = json.loads((out / OUTPUT_MARKER).read_text())
    assert marker["command"] == "dmeda test" and marker["schema"] == JSON_SCHEMA
    sha = {name: hashlib.sha256(name.encode()).hexdigest() for name in ("a", "b")}
    assert marker["files"] == {
        "a.txt": {"bytes": 1, "sha256": sha["a"]},
        "sub/b.txt": {"bytes": 1, "sha256": sha["b"]},
    }
    assert marker["folders"] == ["sub"]
    assert _names(tmp_path) == ["out"]


def test_output_edited_since_is_not_replaced(tmp_path):
    """A file dmeda wrote and the user changed since (same size or not) is named and kept."""
    out = _dmeda_folder_with_marker(tmp_path / "out")
    for edit in ("A", "a with the user's notes"):
        (out / "sub" / "b.txt").write_text(edit)
        with pytest.raises(OutputPathError, match=r"'sub/b.txt' was changed since dmeda wrote it"):
            check_output_directory(out, force=True)
        with pytest.raises(OutputPathError), output_directory(out, "dmeda test", force=True):
            pytest.fail("the block must not run")
        assert (out / "sub" / "b.txt").read_text() == edit
    (out / "sub" / "b.txt").write_text("b")  # put back as dmeda wrote it: replaceable again
    assert check_output_directory(out, force=True) == out.resolve()


def test_output_file_deleted_by_the_user_is_replaceable(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    (out / "a.txt").unlink()
    assert check_output_directory(out, force=True) == out.resolve()


def test_recorded_folder_turned_into_a_file_is_refused(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    shutil.rmtree(out / "sub")
    (out / "sub").write_text("the user's file, named like dmeda's folder")
    with pytest.raises(OutputPathError, match="'sub' is no longer the folder dmeda wrote"):
        check_output_directory(out, force=True)


def test_recorded_file_turned_into_a_link_is_refused(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    (tmp_path / "elsewhere.txt").write_text("a")  # same content, but not the file dmeda wrote
    (out / "a.txt").unlink()
    (out / "a.txt").symlink_to(tmp_path / "elsewhere.txt")
    with pytest.raises(OutputPathError, match="'a.txt' was changed"):
        check_output_directory(out, force=True)


def test_marker_copied_along_does_not_make_user_files_deletable(tmp_path):
    """The user copies dmeda's marker into their own folder: same names, other contents."""
    out = _dmeda_folder_with_marker(tmp_path / "out")
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "a.txt").write_text("my own a")
    (mine / "sub" / "b.txt").write_text("my own b")
    shutil.copy(out / OUTPUT_MARKER, mine / OUTPUT_MARKER)
    with pytest.raises(OutputPathError, match="'a.txt' was changed since dmeda wrote it"):
        check_output_directory(mine, force=True)
    assert (mine / "a.txt").read_text() == "my own a"


def test_marker_of_an_earlier_version_names_only_is_refused(tmp_path):
    """Names alone cannot prove the files unchanged: refuse, saying how to proceed."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / OUTPUT_MARKER).write_text('{"command": "dmeda demo", "files": ["summary.json"]}')
    for force in (False, True):
        with pytest.raises(
            OutputPathError, match="earlier dmeda version.*move or delete the folder yourself"
        ):
            check_output_directory(out, force=force)
    assert (out / "summary.json").read_text() == "{}"


@pytest.mark.parametrize(
    "files",
    [
        {"a.txt": {"bytes": 1}},
        {"a.txt": {"bytes": -1, "sha256": "0" * 64}},
        {"a.txt": {"bytes": 1.0, "sha256": "0" * 64}},
        {"a.txt": {"bytes": 1, "sha256": "xyz"}},
        {"a.txt": "a"},
        ["a.txt", 3],
    ],
)
def test_malformed_file_records_are_no_marker(tmp_path, files):
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("a")
    (out / OUTPUT_MARKER).write_text(json.dumps({"command": "dmeda test", "files": files}))
    with pytest.raises(OutputPathError, match="not written by dmeda"):
        check_output_directory(out, force=True)


@pytest.mark.parametrize("name", ["a" * 300, "/".join(["b" * 200] * 30)])
def test_output_folder_name_too_long_is_a_plain_refusal(tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputPathError, match="File name too long"):
        check_output_directory(name)


def test_missing_and_empty_folders_are_written(tmp_path):
    assert check_output_directory(tmp_path / "new" / "deeper") == (tmp_path / "new" / "deeper").resolve()
    (tmp_path / "empty").mkdir()
    _dmeda_folder_with_marker(tmp_path / "empty")
    assert (tmp_path / "empty" / "a.txt").is_file()


def test_earlier_output_needs_force(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    with pytest.raises(OutputPathError, match="pass --force"):
        check_output_directory(out)
    with output_directory(out, "dmeda test", force=True) as tmp:
        (tmp / "c.txt").write_text("c")
    assert _names(out) == [OUTPUT_MARKER, "c.txt"]


@pytest.mark.parametrize("force", [False, True])
def test_user_folder_is_refused_even_with_force(tmp_path, force):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(OutputPathError, match="not written by dmeda"):
        check_output_directory(out, force=force)
    with pytest.raises(OutputPathError), output_directory(out, "dmeda test", force=force):
        pytest.fail("the block must not run")
    assert (out / "thesis.tex").read_text() == "precious"


def test_user_file_added_to_dmeda_output_is_protected(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputPathError, match=r"files dmeda did not write \(notes.txt\)"):
        check_output_directory(out, force=True)


def test_user_file_added_while_running_is_protected(tmp_path):
    out = _dmeda_folder_with_marker(tmp_path / "out")
    with (
        pytest.raises(OutputPathError, match="did not write"),
        output_directory(out, "dmeda test", force=True) as tmp,
    ):
        (tmp / "new.txt").write_text("new")
        (out / "notes.txt").write_text("mine")  # the user saves a file meanwhile
    assert (out / "notes.txt").read_text() == "mine" and (out / "a.txt").is_file()
    assert _names(tmp_path) == ["out"]


@pytest.mark.parametrize(
    "content",
    ["not json", '{"command": "other tool", "files": []}', '{"command": "dmeda demo"}', "[" * 100000],
)
def test_invalid_marker_is_no_marker(tmp_path, content):
    out = tmp_path / "out"
    out.mkdir()
    (out / OUTPUT_MARKER).write_text(content)
    with pytest.raises(OutputPathError, match="not written by dmeda"):
        check_output_directory(out, force=True)


def test_marker_folder_is_no_marker(tmp_path):
    out = tmp_path / "out"
    (out / OUTPUT_MARKER).mkdir(parents=True)
    with pytest.raises(OutputPathError, match="not written by dmeda"):
        check_output_directory(out, force=True)


def test_current_folder_ancestors_home_root_refused(tmp_path, monkeypatch):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    for path in (".", "", "..", str(tmp_path / "a"), "/", os.path.expanduser("~")):
        with pytest.raises(OutputPathError, match="refusing|empty name"):
            check_output_directory(path, force=True)


def test_file_symlink_and_path_below_a_file_refused(tmp_path):
    f = tmp_path / "report.txt"
    f.write_text("x")
    with pytest.raises(OutputPathError, match="not a folder"):
        check_output_directory(f, force=True)
    with pytest.raises(OutputPathError, match="is not a folder"):
        check_output_directory(f / "sub", force=True)
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with pytest.raises(OutputPathError, match="symbolic link"):
        check_output_directory(tmp_path / "link")
