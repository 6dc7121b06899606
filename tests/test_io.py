"""Bounded reads, atomic output, the output-folder rule, the output-file transaction, stale
temporaries and the JSON conventions of :mod:`dmeda_ctrl.io`."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError, OutputPathError
from dmeda_ctrl.io import (
    JSON_SCHEMA,
    OUTPUT_MARKER,
    OutputFiles,
    atomic_directory,
    atomic_path,
    atomic_write_text,
    check_output_directory,
    check_output_file,
    clean_stale_fmu_folders,
    clean_stale_temporaries,
    dumps_json,
    loads_json,
    output_directory,
    read_bytes_file,
    read_json_file,
    read_text_file,
    to_jsonable,
    versions,
)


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
def _dmeda_folder(path: Path) -> Path:
    with output_directory(path, "dmeda test") as tmp:
        (tmp / "a.txt").write_text("a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("b")
    return path


def test_output_directory_writes_marker_with_file_list(tmp_path):
    out = _dmeda_folder(tmp_path / "out")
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
    out = _dmeda_folder(tmp_path / "out")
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
    out = _dmeda_folder(tmp_path / "out")
    (out / "a.txt").unlink()
    assert check_output_directory(out, force=True) == out.resolve()


def test_recorded_folder_turned_into_a_file_is_refused(tmp_path):
    out = _dmeda_folder(tmp_path / "out")
    shutil.rmtree(out / "sub")
    (out / "sub").write_text("the user's file, named like dmeda's folder")
    with pytest.raises(OutputPathError, match="'sub' is no longer the folder dmeda wrote"):
        check_output_directory(out, force=True)


def test_recorded_file_turned_into_a_link_is_refused(tmp_path):
    out = _dmeda_folder(tmp_path / "out")
    (tmp_path / "elsewhere.txt").write_text("a")  # same content, but not the file dmeda wrote
    (out / "a.txt").unlink()
    (out / "a.txt").symlink_to(tmp_path / "elsewhere.txt")
    with pytest.raises(OutputPathError, match="'a.txt' was changed"):
        check_output_directory(out, force=True)


def test_marker_copied_along_does_not_make_user_files_deletable(tmp_path):
    """The user copies dmeda's marker into their own folder: same names, other contents."""
    out = _dmeda_folder(tmp_path / "out")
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
    _dmeda_folder(tmp_path / "empty")
    assert (tmp_path / "empty" / "a.txt").is_file()


def test_earlier_output_needs_force(tmp_path):
    out = _dmeda_folder(tmp_path / "out")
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
    out = _dmeda_folder(tmp_path / "out")
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputPathError, match=r"files dmeda did not write \(notes.txt\)"):
        check_output_directory(out, force=True)


def test_user_file_added_while_running_is_protected(tmp_path):
    out = _dmeda_folder(tmp_path / "out")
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


def test_stale_fmu_folders(tmp_path, dead_pid):
    (tmp_path / f"dmeda_fmu_{dead_pid}_abc").mkdir()
    (tmp_path / f"dmeda_fmu_{os.getpid()}_def").mkdir()
    (tmp_path / "dmeda_fmu_other").mkdir()
    (tmp_path / f"dmeda_fmu_{dead_pid}_file").write_text("a file, not an extraction folder")
    assert clean_stale_fmu_folders(tmp_path) == [tmp_path / f"dmeda_fmu_{dead_pid}_abc"]
    assert _names(tmp_path) == sorted(
        [f"dmeda_fmu_{os.getpid()}_def", "dmeda_fmu_other", f"dmeda_fmu_{dead_pid}_file"]
    )


# --------------------------------------------------------------------------- inputs
def test_read_bytes_file_refuses_special_files(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="not a regular file"):
        read_bytes_file(fifo, "map file")  # must not block
    with pytest.raises(ConfigError, match="not a regular file"):
        read_bytes_file("/dev/zero", "reference file")
    with pytest.raises(ConfigError, match="is a folder"):
        read_bytes_file(tmp_path)
    with pytest.raises(ConfigError, match="does not exist"):
        read_bytes_file(tmp_path / "nope")


def test_read_bytes_file_size_limit(tmp_path, monkeypatch):
    f = tmp_path / "big"
    f.write_bytes(b"x" * 2000)
    monkeypatch.setenv("DMEDA_MAX_INPUT_BYTES", "1000")
    with pytest.raises(ConfigError, match="more than the limit of 1000.*DMEDA_MAX_INPUT_BYTES"):
        read_bytes_file(f)
    assert read_bytes_file(f, limit=5000) == b"x" * 2000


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


def test_a_leading_byte_order_mark_is_dropped(tmp_path):
    """Saved with a UTF-8 BOM by a Windows editor: the text (a map, TOML, JSON) reads as without;
    only the leading mark goes, one inside the text stays."""
    from dmeda_ctrl.config import load_config

    f = tmp_path / "bom.txt"
    f.write_bytes(b"\xef\xbb\xbftype octile\nx\xef\xbb\xbfy\n")
    assert read_text_file(f, "map file") == "type octile\nx\ufeffy\n"
    (tmp_path / "bom.json").write_bytes(b'\xef\xbb\xbf{"a": 1}')
    assert read_json_file(tmp_path / "bom.json") == {"a": 1}
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf[robot]\nmass = 21.5\n")
    assert load_config(tmp_path / "bom.toml").robot.mass == 21.5


def test_deeply_nested_json_is_not_valid_json(tmp_path):
    with pytest.raises(ConfigError, match="not valid JSON: nested too deeply"):
        loads_json("[" * 100000 + "]" * 100000, "scenario")
    f = tmp_path / "x.json"
    f.write_text('{"a": ')
    with pytest.raises(ConfigError, match=r"JSON file '.*x.json' is not valid JSON: .* line 1"):
        read_json_file(f)


# --------------------------------------------------------------------------- JSON
def test_dumps_json_strict_with_explicit_infinity():
    text = dumps_json({"x": np.float64(1.0), "a": np.arange(3), "inf": float("inf"), "nan": np.nan})
    assert text == '{"x": 1.0, "a": [0, 1, 2], "inf": "inf", "nan": null}'
    assert to_jsonable([-np.inf, complex(1.0, np.inf)]) == ["-inf", [1.0, "inf"]]


def test_versions_block():
    v = versions()
    assert set(v) >= {"dmeda_ctrl", "casadi", "control", "fmpy", "numpy"}
    assert v["numpy"] == np.__version__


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
