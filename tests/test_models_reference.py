"""Tests of models/reference.py: analytic references, tables, JSON files, codegen."""

from __future__ import annotations

import json
import subprocess

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError, ReferenceFileError
from dmeda_ctrl.models.reference import (
    REFERENCE_NAMES,
    Reference,
    circle_reference,
    line_reference,
    load_reference,
    reference_from_spec,
    save_reference,
    table_reference,
)


def _check_kinematics(ref: Reference, times: np.ndarray, tol: float = 1e-6) -> None:
    """ẋ_r = v_r cos θ_r, ẏ_r = v_r sin θ_r, θ̇_r = ω_r by central differences."""
    h = 1e-5
    for t in times:
        plus, minus, mid = ref.evaluate(t + h), ref.evaluate(t - h), ref.evaluate(t)
        rate = (plus - minus) / (2 * h)
        assert rate[0] == pytest.approx(mid[3] * np.cos(mid[2]), abs=tol)
        assert rate[1] == pytest.approx(mid[3] * np.sin(mid[2]), abs=tol)
        assert rate[2] == pytest.approx(mid[4], abs=tol)
        assert rate[3] == pytest.approx(mid[5], abs=tol)
        assert rate[4] == pytest.approx(mid[6], abs=tol)


def test_line_reference_consistent():
    ref = line_reference(speed=0.7, heading=0.3, start=(1.0, -2.0))
    assert ref.function.name() == "reference"
    assert ref.function.name_in() == ["t"] and ref.function.name_out() == ["ref"]
    assert ref.duration is None and ref.t0 == 0.0
    assert ref.initial_pose() == pytest.approx((1.0, -2.0, 0.3))
    _check_kinematics(ref, np.linspace(0.0, 20.0, 7))
    r = ref.evaluate(10.0)
    assert r[:2] == pytest.approx([1.0 + 7 * np.cos(0.3), -2.0 + 7 * np.sin(0.3)], abs=1e-12)


def test_circle_reference_consistent():
    ref = circle_reference(radius=3.0, speed=0.6, center=(1.0, 2.0))
    assert ref.initial_pose() == pytest.approx((1.0, -1.0, 0.0), abs=1e-15)
    _check_kinematics(ref, np.linspace(0.0, 40.0, 9))
    vals = ref.sample(np.linspace(0.0, 50.0, 101))
    assert vals.shape == (101, len(REFERENCE_NAMES))
    radius = np.hypot(vals[:, 0] - 1.0, vals[:, 1] - 2.0)
    assert np.max(np.abs(radius - 3.0)) < 1e-12
    assert np.allclose(vals[:, 4] / vals[:, 3], 1.0 / 3.0, atol=1e-14)  # curvature 1/R
    # counter-clockwise: the polar angle increases
    ang = np.unwrap(np.arctan2(vals[:, 1] - 2.0, vals[:, 0] - 1.0))
    assert np.all(np.diff(ang) > 0)


def test_circle_rejects_bad_radius():
    with pytest.raises(ReferenceFileError, match="radius"):
        circle_reference(radius=0.0)


def test_table_reference_interpolates_and_holds():
    t = np.linspace(2.0, 12.0, 401)
    circ = circle_reference(radius=2.0, speed=0.5)
    samples = circ.sample(t)
    wrapped = np.mod(samples[:, 2] + np.pi, 2 * np.pi) - np.pi  # force unwrap work
    ref = table_reference(t, samples[:, 0], samples[:, 1], wrapped, samples[:, 3], samples[:, 4])
    assert ref.t0 == 2.0 and ref.duration == pytest.approx(10.0)
    # linear interpolation of a smooth curve with step 0.025 s: error O(h² v²/R)
    mid = np.linspace(2.5, 11.5, 37)
    assert np.max(np.abs(ref.sample(mid)[:, :5] - circ.sample(mid)[:, :5])) < 1e-4
    # finite-difference dv / domega of constant speeds are 0
    assert np.max(np.abs(ref.sample(mid)[:, 5:])) < 1e-12
    end = ref.evaluate(30.0)
    last = circ.evaluate(12.0)
    assert end[:3] == pytest.approx(last[:3], abs=1e-12)
    assert end[3:] == pytest.approx(np.zeros(4), abs=0)
    before = ref.evaluate(0.0)
    assert before[:3] == pytest.approx(circ.evaluate(2.0)[:3], abs=1e-12)
    assert before[3:] == pytest.approx(np.zeros(4), abs=0)


def test_table_reference_finite_differences_of_dv():
    t = np.linspace(0.0, 1.0, 11)
    v = t**2
    ref = table_reference(t, t, 0 * t, 0 * t, v, 0 * t)
    assert ref.table.dv[5] == pytest.approx(2 * t[5], abs=1e-12)  # exact for quadratics


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(t=[0.0, 1.0, 1.0, 2.0]), r"strictly increasing.*index 2"),
        (dict(x=[0.0, float("nan"), 1.0, 2.0]), r"'x'\[1\].*finite"),
        (dict(v=[0.0, 1.0]), r"'v' has 2 samples"),
    ],
)
def test_table_reference_validation(bad, match):
    base = dict(
        t=[0.0, 1.0, 2.0, 3.0], x=[0.0] * 4, y=[0.0] * 4, theta=[0.0] * 4, v=[0.0] * 4, omega=[0.0] * 4
    )
    base.update(bad)
    with pytest.raises(ReferenceFileError, match=match):
        table_reference(**base)


def test_too_few_samples():
    with pytest.raises(ReferenceFileError, match="at least 2"):
        table_reference([0.0], [0.0], [0.0], [0.0], [0.0], [0.0])


def _table(n=5):
    t = np.linspace(0.0, 2.0, n)
    return {
        "format": "dmeda-reference",
        "version": 1,
        "t": t.tolist(),
        "x": (0.5 * t).tolist(),
        "y": [0.0] * n,
        "theta": [0.0] * n,
        "v": [0.5] * n,
        "omega": [0.0] * n,
        "meta": {"source": "test", "note": "x"},
    }


def test_json_round_trip(tmp_path):
    ref = circle_reference()
    times = np.linspace(0.0, 10.0, 51)
    path = save_reference(ref, tmp_path / "circle.json", times=times)
    data = json.loads(path.read_text())
    assert data["format"] == "dmeda-reference" and data["version"] == 1
    assert data["meta"]["source"] == "circle"
    back = load_reference(path)
    assert back.name == "circle"
    assert np.allclose(back.sample(times), ref.sample(times), atol=1e-12)
    again = save_reference(back, tmp_path / "again.json")
    assert json.loads(again.read_text())["t"] == data["t"]
    # mapping input is validated and written verbatim
    table = _table()
    save_reference(table, tmp_path / "t.json")
    loaded = json.loads((tmp_path / "t.json").read_text())
    assert loaded["x"] == table["x"] and loaded["meta"] == table["meta"]
    assert len(loaded["dv"]) == 5


def test_analytic_to_table_needs_times(tmp_path):
    with pytest.raises(ReferenceFileError, match="needs explicit sample times"):
        save_reference(line_reference(), tmp_path / "l.json")


@pytest.mark.parametrize(
    "change, match",
    [
        ({"omgea": [0.0] * 5}, r"unknown field 'omgea'; did you mean 'omega'"),
        ({"t": [0.0, 1.0, 0.5, 1.5, 2.0]}, r"index 2"),
        ({"y": [0.0, None, 0.0, 0.0, 0.0]}, r"'y'\[1\]"),
        ({"format": "other"}, r"'format' must be"),
        ({"version": 2}, r"unsupported version"),
    ],
)
def test_bad_files(tmp_path, change, match):
    table = _table()
    table.update(change)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(table))
    with pytest.raises(ReferenceFileError, match=match):
        load_reference(path)


def test_nan_in_file(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(_table()).replace('"theta": [0.0', '"theta": [NaN'))
    with pytest.raises(ReferenceFileError, match=r"'theta'\[0\].*finite"):
        load_reference(path)


def test_missing_field_and_malformed_json(tmp_path):
    table = _table()
    del table["omega"]
    path = tmp_path / "missing.json"
    path.write_text(json.dumps(table))
    with pytest.raises(ReferenceFileError, match="missing field.*'omega'"):
        load_reference(path)
    broken = tmp_path / "broken.json"
    broken.write_text('{"t": [0, 1')
    with pytest.raises(ReferenceFileError, match="broken.json.*not valid JSON"):
        load_reference(broken)
    with pytest.raises(ReferenceFileError, match="does not exist"):
        load_reference(tmp_path / "absent.json")


def test_reference_from_spec(tmp_path):
    assert reference_from_spec("line").name == "line"
    assert reference_from_spec("circle").name == "circle"
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(_table()))
    assert reference_from_spec(str(path)).duration == pytest.approx(2.0)
    with pytest.raises(ReferenceFileError, match="did you mean 'circle'"):
        reference_from_spec("circel")


def test_table_reference_embeds_in_sx_mapaccum_and_codegen(tmp_path, monkeypatch):
    """The interpolant-based reference works inside SX, mapaccum and generated C."""
    t = np.linspace(0.0, 4.0, 9)
    ref = table_reference(t, t, t**2, 0 * t, 1 + 0 * t, 0 * t)
    x = ca.SX.sym("x")
    ts = ca.SX.sym("t")
    step = ca.Function("step", [x, ts], [x + ref.function(ts)[1]])  # SX graph with call node
    acc = step.mapaccum("acc", 5)
    times = np.array([[0.5, 1.0, 1.5, 2.0, 5.0]])
    expected = np.cumsum(ref.sample(times.ravel())[:, 1])
    assert np.allclose(np.asarray(acc(0.0, times)).ravel(), expected, atol=1e-12)
    monkeypatch.chdir(tmp_path)  # Function.generate writes into the working folder
    cwd = tmp_path
    acc.generate("ref_acc.c")
    so = cwd / "ref_acc.so"
    proc = subprocess.run(
        ["gcc", "-fPIC", "-shared", "-O1", str(cwd / "ref_acc.c"), "-o", str(so)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.fail(f"generated C does not compile: {proc.stderr[:500]}")
    compiled = ca.external("acc", str(so))
    assert np.allclose(np.asarray(compiled(0.0, times)).ravel(), expected, atol=1e-12)


def test_pw_lin_method_matches_interpolant_without_call_nodes():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 10.0, 40))
    cols = [np.cumsum(rng.normal(size=40)) for _ in range(5)]
    a = table_reference(t, *cols)
    b = table_reference(t, *cols, method="pw_lin")
    probe = np.concatenate([rng.uniform(-2.0, 12.0, 200), t])
    assert np.allclose(a.sample(probe), b.sample(probe), atol=1e-12)

    def calls(fun):
        return sum(fun.instruction_id(k) == ca.OP_CALL for k in range(fun.n_instructions()))

    assert calls(a.function) >= 1 and calls(b.function) == 0
    with pytest.raises(ReferenceFileError, match="did you mean 'pw_lin'"):
        table_reference(t, *cols, method="pwlin")


def test_reference_rejects_wrong_function():
    t = ca.SX.sym("t")
    with pytest.raises(ReferenceFileError, match=r"t\[1\] -> ref\[7\]"):
        Reference(function=ca.Function("r", [t], [ca.vertcat(t, t)]), name="bad")
    with pytest.raises(ReferenceFileError, match="duration must be > 0"):
        Reference(function=line_reference().function, name="x", duration=0.0)


def test_a_file_reference_for_a_short_run_interpolates_only_its_window(tmp_path):
    """A 2 s run on a 200 s file of 200 001 samples builds a table of the run's window (2 s
    plus the 10 % + 1 s margin: 3 201 samples), whose values on the run's span are the whole
    file's bitwise; the cost follows the simulated span, not the file."""
    from dmeda_ctrl.models.reference import SPAN_MARGIN, needed_window

    t = np.arange(200_001) * 1e-3
    path = tmp_path / "long.json"
    path.write_text(
        json.dumps(
            {"t": t.tolist(), "x": (0.5 * t).tolist(), "y": np.sin(t).tolist(), "theta": (0.1 * t).tolist(),
             "v": (0.5 + 0.1 * np.cos(t)).tolist(), "omega": np.full(t.size, 0.1).tolist()}
        )
    )  # fmt: skip
    full = load_reference(path)
    short = load_reference(path, span=2.0)
    assert needed_window(0.0, 2.0) == (0.0, 2.0 * (1 + SPAN_MARGIN[0]) + SPAN_MARGIN[1])
    assert short.table.t.size == 3201 and short.table.t[-1] == pytest.approx(3.2)
    assert full.table.t.size == 200_001 and short.duration == pytest.approx(3.2)
    times = np.linspace(0.0, 3.2, 777)
    np.testing.assert_array_equal(short.sample(times), full.sample(times))
    assert reference_from_spec(str(path), span=2.0).table.t.size == 3201
    assert load_reference(path, span=1e6).table is not None  # a span past the file: all of it
    assert load_reference(path, span=1e6).table.t.size == 200_001
    with pytest.raises(ConfigError, match="span must be > 0"):
        load_reference(path, span=0.0)
