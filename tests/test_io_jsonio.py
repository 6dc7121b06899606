"""Strict JSON and the versions block (``dmeda_ctrl/io/jsonio.py``).

Cross-check: the converted value parsed back by the standard library's ``json`` equals
the expected plain-Python value, type by type.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import platform
import sys
from pathlib import PurePosixPath

import numpy as np
import pytest

from dmeda_ctrl import __version__
from dmeda_ctrl.io.jsonio import JSON_SCHEMA, dumps_json, to_jsonable, versions


def test_schema_version_is_one():
    """Written against a mutation-run survivor of dmeda_ctrl/io/jsonio.py."""
    assert JSON_SCHEMA == 1


def test_versions_name_each_package_or_none():
    """Written against a mutation-run survivor of dmeda_ctrl/io/jsonio.py."""
    v = versions()
    assert list(v) == ["dmeda_ctrl", "casadi", "control", "fmpy", "numpy", "scipy", "python"]
    assert v["dmeda_ctrl"] == __version__ and v["python"] == platform.python_version()
    for dist in ("casadi", "control", "fmpy", "numpy", "scipy"):  # the three sources agree
        assert v[dist] == importlib.metadata.version(dist), dist


def test_versions_come_from_the_module_then_the_dist_info_then_metadata(monkeypatch, tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/io/jsonio.py."""
    import types

    monkeypatch.setitem(sys.modules, "casadi", types.SimpleNamespace(__version__="7.7"))
    monkeypatch.setitem(sys.modules, "control", types.SimpleNamespace(__version__=None))  # not a str
    for name in ("control", "fmpy", "numpy", "scipy"):
        if name != "control":
            monkeypatch.delitem(sys.modules, name, raising=False)
    (tmp_path / "Control-8.8.dist-info").mkdir()  # case-insensitive, first on the path wins
    (tmp_path / "numpy-6.6.dist-info").mkdir()
    (tmp_path / "numpy-6.6.dist-info.bak").mkdir()  # not a dist-info folder
    (tmp_path / "numpyx-5.5.dist-info").mkdir()  # another distribution
    monkeypatch.setattr(sys, "path", [str(tmp_path / "missing"), str(tmp_path)])

    def metadata(name):
        if name == "fmpy":
            raise importlib.metadata.PackageNotFoundError(name)
        return "9.9"

    monkeypatch.setattr(importlib.metadata, "version", metadata)  # the module jsonio imports last
    v = versions()
    assert (v["casadi"], v["control"], v["numpy"], v["scipy"], v["fmpy"]) == (
        "7.7",
        "8.8",
        "6.6",
        "9.9",
        None,
    )


@pytest.mark.parametrize(
    "value, expected",
    [(1.5, 1.5), (-0.0, -0.0), (math.inf, "inf"), (-math.inf, "-inf"), (math.nan, None), (1e308, 1e308)],
)
def test_floats_follow_the_infinity_convention(value, expected):
    """Written against a mutation-run survivor of dmeda_ctrl/io/jsonio.py."""
    for v in (value, np.float64(value), np.float32(value) if abs(value) < 1e38 else value):
        out = to_jsonable(v)
        assert out == expected or (expected is None and out is None)
        assert type(out) is type(expected)


@dataclasses.dataclass
class _Thing:
    a: int

    def to_dict(self):
        return {"a": np.int64(self.a), "t": (np.bool_(True), complex(2.0, -math.inf))}


def test_containers_numpy_paths_and_to_dict():
    """Written against a mutation-run survivor of dmeda_ctrl/io/jsonio.py."""
    obj = {
        1: np.arange(3, dtype=np.int32),
        "m": np.array([[1.5, np.nan], [np.inf, -2.0]]),
        "b": [np.bool_(False), True, np.False_],
        "i": np.uint8(7),
        "c": complex(-1.0, 0.5),
        "p": PurePosixPath("/tmp/x.csv"),
        "d": _Thing(4),
        "s": "text",
        "n": None,
    }
    out = to_jsonable(obj)
    assert out == {
        "1": [0, 1, 2],
        "m": [[1.5, None], ["inf", -2.0]],
        "b": [False, True, False],
        "i": 7,
        "c": [-1.0, 0.5],
        "p": "/tmp/x.csv",
        "d": {"a": 4, "t": [True, [2.0, "-inf"]]},
        "s": "text",
        "n": None,
    }
    assert type(out["i"]) is int and type(out["b"][0]) is bool and type(out["d"]["a"]) is int
    assert type(out["1"][0]) is int
    assert json.loads(dumps_json(obj)) == out


def test_dumps_json_is_strict_and_indents_on_request():
    """Written against a mutation-run survivor of dmeda_ctrl/io/jsonio.py."""
    assert dumps_json({"a": [1, 2]}) == '{"a": [1, 2]}'
    assert dumps_json({"a": 1}, indent=2) == '{\n  "a": 1\n}'
    assert dumps_json([math.nan, math.inf]) == '[null, "inf"]'


# -- Strict JSON and the versions block ------------------------------------------------------------


# --------------------------------------------------------------------------- JSON
def test_dumps_json_strict_with_explicit_infinity():
    text = dumps_json({"x": np.float64(1.0), "a": np.arange(3), "inf": float("inf"), "nan": np.nan})
    assert text == '{"x": 1.0, "a": [0, 1, 2], "inf": "inf", "nan": null}'
    assert to_jsonable([-np.inf, complex(1.0, np.inf)]) == ["-inf", [1.0, "inf"]]


def test_versions_block():
    v = versions()
    assert set(v) >= {"dmeda_ctrl", "casadi", "control", "fmpy", "numpy"}
    assert v["numpy"] == np.__version__
