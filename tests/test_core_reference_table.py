"""dmeda_ctrl.reference_table: the sampled reference planners write and the models read."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dmeda_ctrl.errors import ReferenceFileError
from dmeda_ctrl.reference_table import REFERENCE_LAYOUT, SERIES_KEYS, ReferenceTable, suggest


def _table(n: int = 5, **kw) -> ReferenceTable:
    t = np.linspace(0.0, 2.0, n)
    return ReferenceTable(t, 0.5 * t, 0 * t, 0 * t, 0.5 + 0 * t, 0 * t, **kw)


@settings(deadline=None)  # timing is not what is tested (shared, loaded machines)
@given(
    st.lists(st.floats(0.01, 10.0), min_size=1, max_size=30),
    st.floats(-100.0, 100.0),
    st.floats(-5.0, 5.0),
    st.floats(-5.0, 5.0),
)
def test_save_load_round_trip_and_exact_gradients(steps, t0, a, b):
    """Times with random gaps: the file round-trips exactly, and the finite-difference
    dv of a linear v(t) = a t + b is the slope a (numpy.gradient is exact on lines)."""
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    v = a * t + b
    table = ReferenceTable(t, np.cos(t), np.sin(t), 0.1 * t, v, 0 * t, meta={"planner": "x"}, name="r")
    np.testing.assert_allclose(table.dv, a, rtol=1e-9, atol=1e-9 * (1 + abs(a) * float(np.max(np.abs(t)))))
    np.testing.assert_array_equal(table.domega, 0.0)
    back = ReferenceTable.from_mapping(json.loads(json.dumps(table.to_mapping())))
    for key in SERIES_KEYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(table, key))
    assert back.meta == {"planner": "x"}


def test_construction_unwraps_theta_freezes_arrays_and_orders_columns():
    t = np.arange(4.0)
    theta = np.array([3.0, -3.0, 3.0, -3.0])  # jumps of ~2π - 6
    table = ReferenceTable(t, t, t, theta, t, t, dv=t, domega=2 * t)
    assert np.max(np.abs(np.diff(table.theta))) < np.pi
    np.testing.assert_allclose(np.cos(table.theta), np.cos(theta))
    with pytest.raises(ValueError, match="read-only"):
        table.x[0] = 1.0
    vals = table.values()
    assert vals.shape == (4, REFERENCE_LAYOUT.size)
    np.testing.assert_array_equal(vals[:, REFERENCE_LAYOUT.index("domega_r")], 2 * t)
    assert table.t0 == 0.0 and table.duration == 3.0 and list(table.series()) == list(SERIES_KEYS)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"t": [0.0, 1.0, 1.0]},
            r"reference time 't' must be strictly increasing: t\[2\] = 1.0 <= t\[1\] = 1.0",
        ),
        (
            dict.fromkeys(("t", "x", "y", "theta", "v", "omega"), [0.0]),
            "a reference needs at least 2 samples, got 1",
        ),
        ({"x": [0.0, 1.0]}, "reference field 'x' has 2 samples but 't' has 3"),
        ({"y": [0.0, float("nan"), 1.0]}, r"reference field 'y'\[1\] is not finite"),
        ({"v": [0.0, True, 1.0]}, r"reference field 'v'\[1\] is not a finite number: True"),
        ({"omega": [0.0, "fast", 1.0]}, r"reference field 'omega'\[1\] is not a number: 'fast'"),
        ({"theta": "abc"}, "reference field 'theta' must be an array of numbers"),
        ({"dv": [0.0, None, 1.0]}, r"reference field 'dv'\[1\] is not a finite number: None"),
        ({"meta": [1, 2]}, "reference field 'meta' must be an object"),
        ({"x": [0.0, 1.0, float("inf")]}, r"reference field 'x'\[2\] is not finite: inf$"),
        ({"x": [0, 10**400, 1]}, r"reference field 'x'\[1\] is not a finite number"),  # beyond floats
        ({"x": np.array([0.0, np.nan, 1.0])}, r"reference field 'x'\[1\] is not finite"),
    ],
)
def test_bad_samples(kwargs, message):
    fields = {k: [0.0, 1.0, 2.0] for k in ("t", "x", "y", "theta", "v", "omega")}
    fields.update(kwargs)
    with pytest.raises(ReferenceFileError, match=message):
        ReferenceTable(**fields)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"omegaa": [0, 1]}, "table: unknown field 'omegaa'; did you mean 'omega'"),
        ({"format": "other"}, "field 'format' must be 'dmeda-reference', got 'other'"),
        ({"version": 2}, "unsupported version 2 \\(expected 1\\)"),
        ({"meta": "note"}, "field 'meta' must be an object"),
        ({"t": [0.0, 0.0]}, "table: reference time 't' must be strictly increasing"),
    ],
)
def test_bad_mappings(change, message):
    data = {**_table(2).to_mapping(), **change}
    with pytest.raises(ReferenceFileError, match=message):
        ReferenceTable.from_mapping(data, where="table")


def test_missing_fields_and_non_objects():
    data = _table(2).to_mapping()
    del data["theta"], data["v"]
    with pytest.raises(ReferenceFileError, match="missing field\\(s\\) 'theta', 'v'"):
        ReferenceTable.from_mapping(data)
    with pytest.raises(ReferenceFileError, match="top level must be a JSON object"):
        ReferenceTable.from_mapping([1, 2])


def test_files(tmp_path):
    path = _table().save(tmp_path / "lap.json")
    assert ReferenceTable.load(path).name == "lap"  # named after the file ...
    named = _table(meta={"name": "loop"}).save(tmp_path / "b.json")
    assert ReferenceTable.load(named).name == "loop"  # ... unless its meta names it
    assert sorted(os.listdir(tmp_path)) == ["b.json", "lap.json"]  # no temporary files left
    (tmp_path / "bad.json").write_text('{"t": [0, 1], ')
    with pytest.raises(ReferenceFileError, match="bad.json' is not valid JSON: .* at line 1"):
        ReferenceTable.load(tmp_path / "bad.json")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ReferenceFileError, match="is not valid JSON: nested too deeply"):
        ReferenceTable.load(tmp_path / "deep.json")
    with pytest.raises(ReferenceFileError, match="is a folder"):
        ReferenceTable.load(tmp_path)
    with pytest.raises(ReferenceFileError, match="does not exist"):
        ReferenceTable.load(tmp_path / "none.json")


def test_suggest():
    assert suggest("omegaa", ("omega", "theta")) == "; did you mean 'omega'?"
    assert suggest("zzz", ("omega",)) == ""


def test_samples_of_ints_floats_and_arrays_are_read_alike():
    """The vectorised path (plain ints and floats, numeric arrays) gives the per-entry path's
    numbers: a mix with one numpy scalar takes the per-entry path."""
    plain = ReferenceTable([0, 1, 2.5], [0, 1, 2], [0.0] * 3, [0.0] * 3, [1, 1, 1], [0, 0, 0])
    mixed = ReferenceTable([0, 1, np.float64(2.5)], [0, 1, 2], [0.0] * 3, [0.0] * 3, [1, 1, 1], [0, 0, 0])
    arrays = ReferenceTable(
        np.array([0, 1, 2.5]), np.arange(3), np.zeros(3), np.zeros(3), np.ones(3, dtype=np.int32), np.zeros(3)
    )
    for other in (mixed, arrays):
        for key in SERIES_KEYS:
            np.testing.assert_array_equal(getattr(other, key), getattr(plain, key))
            assert getattr(other, key).dtype == np.float64


def test_a_window_holds_the_samples_a_span_interpolates():
    """Only the samples bracketing [start, end] are kept (the interpolation inside is the whole
    table's, exactly); the accelerations are those of the whole table, not recomputed at the
    window's edges; at least 2 samples; a window covering the table is the table."""
    t = np.linspace(0.0, 100.0, 1001)  # 0.1 s apart
    table = ReferenceTable(
        t, np.sin(t), np.cos(t), 0.3 * t, 1 + np.sin(t) ** 2, np.cos(t), meta={"a": 1}, name="n"
    )
    win = table.window(10.05, 12.0)
    np.testing.assert_array_equal(win.t, t[100:121])  # 10.0 (before 10.05) .. 12.0 (exactly)
    assert win.t[0] <= 10.05 and win.t[-1] >= 12.0 and win.meta == {"a": 1} and win.name == "n"
    for key in SERIES_KEYS:
        np.testing.assert_array_equal(getattr(win, key), getattr(table, key)[100:121], err_msg=key)
    inside = np.linspace(10.05, 12.0, 57)
    for key in SERIES_KEYS[1:]:
        np.testing.assert_array_equal(
            np.interp(inside, win.t, getattr(win, key)), np.interp(inside, t, getattr(table, key))
        )
    assert table.window(-5.0, 200.0) is table and table.window(0.0, 100.0) is table
    np.testing.assert_array_equal(table.window(150.0, 160.0).t, t[-2:])  # past the end: the last two
    np.testing.assert_array_equal(table.window(-9.0, -1.0).t, t[:2])
    np.testing.assert_array_equal(table.window(3.0, 3.0).t, t[30:32])
