"""Bounded reads of input files (``dmeda_ctrl/io/inputs.py``).

The boundaries of the size limit (exactly at the limit is allowed), the error class and
message of every refusal, a file that is larger than its ``stat`` says (``/proc``), and a
FIFO swapped in after the ``stat`` (must not block).
"""

from __future__ import annotations

import os

import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.io import inputs
from dmeda_ctrl.io.inputs import loads_json, read_bytes_file, read_json_file, read_text_file, read_toml_file


class _MyError(Exception):
    pass


def test_the_limit_is_inclusive(tmp_path, monkeypatch):
    """Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py."""
    f = tmp_path / "f"
    f.write_bytes(b"abcde")
    assert read_bytes_file(f, limit=5) == b"abcde"
    with pytest.raises(
        _MyError, match=r"map '.*/f' has 5 bytes, more than the limit of 4 \(set DMEDA_MAX_INPUT_BYTES"
    ):
        read_bytes_file(f, "map", _MyError, 4)
    monkeypatch.setenv("DMEDA_MAX_INPUT_BYTES", "5")
    assert read_bytes_file(f) == b"abcde"
    monkeypatch.setenv("DMEDA_MAX_INPUT_BYTES", "4")
    with pytest.raises(ConfigError, match="more than the limit of 4"):
        read_bytes_file(f)


def test_a_file_larger_than_its_stat_is_cut_at_the_limit():
    """``/proc`` files report size 0: the read itself stops at limit + 1 bytes and refuses.

    Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py.
    """
    data = read_bytes_file("/proc/self/status", limit=100_000)
    assert len(data) > 20
    assert read_bytes_file("/proc/self/status", limit=len(data) + 50)[:4] == data[:4]
    with pytest.raises(
        _MyError, match=r"status file '/proc/self/status' has more than the limit of 20 bytes \(set"
    ):
        read_bytes_file("/proc/self/status", "status file", _MyError, limit=20)


def test_refusals_raise_the_given_error(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py."""
    f = tmp_path / "plain"
    f.write_text("x")
    cases = [
        (tmp_path / "missing", f"thing '{tmp_path / 'missing'}' does not exist"),
        (tmp_path, f"thing '{tmp_path}' is a folder"),
        (f / "below", "cannot read thing .*: Not a directory"),
        (tmp_path / ("n" * 300), "cannot read thing .*: File name too long"),
    ]
    for path, match in cases:
        with pytest.raises(_MyError, match=match):
            read_bytes_file(path, "thing", _MyError)


def test_a_fifo_swapped_in_after_the_stat_is_refused_without_blocking(tmp_path, monkeypatch):
    """Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py."""
    fifo, regular = tmp_path / "fifo", tmp_path / "regular"
    os.mkfifo(fifo)
    regular.write_text("x")
    real_stat = os.stat
    monkeypatch.setattr(
        inputs.os, "stat", lambda name, *a, **k: real_stat(regular if name == str(fifo) else name)
    )
    with pytest.raises(_MyError, match=f"input '{fifo}' is not a regular file"):
        read_bytes_file(fifo, "input", _MyError)


def test_text_and_json_files(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py."""
    f = tmp_path / "t.json"
    f.write_text('{"a": [1, 2.5]}', encoding="utf-8")
    assert read_text_file(f, limit=15) == '{"a": [1, 2.5]}'
    assert read_json_file(f) == {"a": [1, 2.5]}
    with pytest.raises(_MyError, match="more than the limit of 14"):
        read_json_file(f, "cfg", _MyError, limit=14)
    bad = tmp_path / "latin.txt"
    bad.write_bytes("caf\xe9".encode("latin-1"))
    with pytest.raises(_MyError, match=f"text '{bad}' is not UTF-8 text"):
        read_text_file(bad, "text", _MyError)
    broken = tmp_path / "b.json"
    broken.write_text('{\n  "a": 1,\n  "b": }')
    with pytest.raises(
        _MyError, match=f"scenario '{broken}' is not valid JSON: Expecting value at line 3 column 8"
    ):
        read_json_file(broken, "scenario", _MyError)


def test_loads_json_errors_name_what_was_parsed():
    """Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py."""
    assert loads_json(b'{"x": null}') == {"x": None}
    with pytest.raises(_MyError, match="reply is not valid JSON: not UTF-8 text"):
        loads_json(b'{"a": "\xff\xfe\xfd"}', "reply", _MyError)
    with pytest.raises(_MyError, match="reply is not valid JSON: nested too deeply"):
        loads_json("[" * 100_000 + "]" * 100_000, "reply", _MyError)
    with pytest.raises(ConfigError, match="JSON text is not valid JSON: Extra data at line 1 column 3"):
        loads_json("1 2")


def test_a_read_that_fails_is_a_one_line_error():
    """``/proc/self/mem`` is a regular file whose read at offset 0 fails (EIO).

    Written against a mutation-run survivor of dmeda_ctrl/io/inputs.py.
    """
    with pytest.raises(_MyError, match="cannot read memory '/proc/self/mem': Input/output error"):
        read_bytes_file("/proc/self/mem", "memory", _MyError)


# -- Bounded reads ---------------------------------------------------------------------------------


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


def test_deeply_nested_json_is_not_valid_json(tmp_path):
    with pytest.raises(ConfigError, match="not valid JSON: nested too deeply"):
        loads_json("[" * 100000 + "]" * 100000, "scenario")
    f = tmp_path / "x.json"
    f.write_text('{"a": ')
    with pytest.raises(ConfigError, match=r"JSON file '.*x.json' is not valid JSON: .* line 1"):
        read_json_file(f)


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


class _TomlError(ValueError):
    """The caller's error type."""


def test_toml_files_parse_and_refuse_with_the_callers_error_naming_the_file(tmp_path):
    """The tables of a TOML file; invalid TOML, TOML nested deeper than the parser goes, and a
    file that cannot be read or decoded raise the caller's error, naming the file (its path, or
    the label the caller gives)."""
    good = tmp_path / "good.toml"
    good.write_text('[a]\nx = 1.5\nname = "é"\n', encoding="utf-8")
    assert read_toml_file(good, error=_TomlError) == {"a": {"x": 1.5, "name": "é"}}
    bad = tmp_path / "bad.toml"
    bad.write_text("[a\n")
    with pytest.raises(_TomlError, match=rf"^{bad}: invalid TOML: "):
        read_toml_file(bad, error=_TomlError)
    with pytest.raises(_TomlError, match=r"^bad\.toml: invalid TOML: "):
        read_toml_file(bad, error=_TomlError, label="bad.toml")
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(_TomlError, match=r"^deep\.toml: invalid TOML: nested too deeply$"):
        read_toml_file(deep, error=_TomlError, label="deep.toml")
    (tmp_path / "latin1.toml").write_bytes(b'x = "\xe9"\n')
    with pytest.raises(_TomlError, match="latin1.toml"):
        read_toml_file(tmp_path / "latin1.toml", "system file", error=_TomlError)
    with pytest.raises(_TomlError):
        read_toml_file(tmp_path / "missing.toml", error=_TomlError)
