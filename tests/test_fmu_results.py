"""dmeda_ctrl.fmu.results: the result of a system run, its CSV, and the run-time checks."""

from __future__ import annotations

import csv
import time

import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError, SimulationError
from dmeda_ctrl.fmu.results import SystemResult, check_finite, wall_check


def test_check_finite_names_the_first_non_finite_row_and_its_array():
    times = np.linspace(0.0, 0.5, 6)
    good = np.ones((6, 2))
    bad = np.ones((6, 3))
    bad[3, 1] = np.nan
    bad[5, 0] = np.inf
    check_finite(times, {"a:y": good, "b:x": bad}, 2)  # rows 0..2 are finite
    with pytest.raises(DivergenceError, match=r"diverged at t = 0\.3 s: non-finite value of b:x") as err:
        check_finite(times, {"a:y": good, "b:x": bad}, 5)
    assert err.value.t == pytest.approx(0.3, abs=1e-15)
    check_finite(times, {"flags": np.zeros((6, 1), dtype=np.int32)}, 5)  # not float: not checked


def test_wall_check_raises_only_beyond_its_limit():
    wall_check(time.perf_counter(), None, 1.0)
    wall_check(time.perf_counter(), 60.0, 1.0)
    with pytest.raises(SimulationError, match=r"wall-time limit of 1 s at t = 2\.5 s \(--timeout\)"):
        wall_check(time.perf_counter() - 2.0, 1.0, 2.5)


def _result(stopped=None) -> SystemResult:
    t = np.array([0.0, 0.5, 1.0])
    outputs = {
        "plant.x": np.array([0.1, 0.2, 1 / 3]),
        "plant.v": np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]),  # an FMI 3 array of two
        "plant.on": np.array([True, False, True]),
    }
    return SystemResult(t, outputs, {"ctrl": np.zeros((3, 1))}, stopped, {"steps": 2})


def test_columns_csv_final_and_summary(tmp_path):
    res = _result()
    assert list(res.columns()) == ["time", "plant.x", "plant.v[1]", "plant.v[2]", "plant.on"]
    path = tmp_path / "run.csv"
    res.to_csv(path)
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0] == ["time", "plant.x", "plant.v[1]", "plant.v[2]", "plant.on"]
    assert rows[3] == ["1", "0.333333333333", "5", "6", "1"] and rows[2][-1] == "0"
    assert res.final() == {"plant.x": pytest.approx(1 / 3, abs=0), "plant.v": [5.0, 6.0], "plant.on": True}
    summary = res.to_dict()
    assert summary["t_end"] == 1.0 and summary["samples"] == 3 and summary["complete"] is True
    assert summary["meta"] == {"steps": 2} and "outputs" not in summary


def test_a_stopped_run_is_not_complete():
    stop = {"kind": "terminate", "instance": "plant", "t": 0.5, "message": "done"}
    res = _result(stop)
    assert not res.complete and res.to_dict()["stopped"] == stop


def test_csv_text_matches_cell_by_cell_formatting_and_npz_round_trips(tmp_path):
    """The bulk writer equals the per-cell formatting (exact text); .npz keeps every bit."""
    from dmeda_ctrl.fmu.results import _cell, csv_text, write_columns

    rng = np.random.default_rng(3)
    cols = {
        "time": np.linspace(0.0, 1.0, 7),
        "a.x": rng.standard_normal(7) * 1e-7,
        "a.n": np.arange(7, dtype=np.int32) - 3,
        "a.u": np.arange(7, dtype=np.uint64) + 2**63,
        "a.b": np.arange(7) % 2 == 0,
        "a.s": np.array(['x"y', "", "z", "a,b", "q", "r", "s"], dtype=object),
        "a.f": np.array([np.nan, np.inf, -0.0, 3e38, 2.5, 1 / 3, 7.0], dtype=np.float32),
    }
    text = csv_text(cols)
    values = list(cols.values())
    by_cell = [",".join(cols)] + [",".join(_cell(v[i]) for v in values) for i in range(7)]
    assert text == "\n".join(by_cell) + "\n"
    assert text.splitlines()[1].split(",")[3:5] == ["9223372036854775808", "1"]
    assert csv_text({"time": np.zeros(0)}) == "time\n"
    write_columns(tmp_path / "r.npz", cols)
    with np.load(tmp_path / "r.npz", allow_pickle=True) as z:
        assert list(z.files) == list(cols)
        assert np.array_equal(z["a.x"], cols["a.x"]) and z["a.n"].dtype == np.int32
    write_columns(tmp_path / "r.csv", cols)
    assert (tmp_path / "r.csv").read_text() == text
