"""bench/exp_control.py: the Table 2 control rows from the repeats' outcomes (canned here, the
simulations are the bench's): means, diverged runs left out of them and counted, paired
p-values against DME-DA, and the paper's value beside each."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.bench import exp_control
from dmeda_ctrl.bench.control import CONTROLLER_COLUMNS
from dmeda_ctrl.bench.results import BenchContext


def _canned(n: int):
    """Per task: DME-DA's metric 1, 2, …, n; every other column 10× that; ga-smc diverges in
    the first repeat."""

    def fake(executor, tasks, label):
        assert label == "table2 control" and len(tasks) == len(exp_control.CONTROL_ROWS) * len(
            CONTROLLER_COLUMNS
        )
        out = []
        for task in tasks:
            row, column = task.label.split("/")
            metric = exp_control.CONTROL_ROWS[row][1]
            scale = 1.0 if column == "dme-da" else 10.0
            runs = [{"diverged": False, metric: scale * (r + 1)} for r in range(n)]
            if column == "ga-smc":
                runs[0] = {"diverged": True, metric: math.nan}
            assert task.kwargs["seeds"] and len(task.kwargs["disturbance_scales"]) == n
            out.append(runs)
        return out

    return fake


def test_table2_control_rows(tmp_path, monkeypatch):
    ctx = BenchContext(out=tmp_path, runs=6)
    n = ctx.repeats()
    monkeypatch.setattr(exp_control, "map_tasks", _canned(n))
    rows, raw, notes = exp_control.table2_control(ctx)
    assert len(rows) == len(exp_control.CONTROL_ROWS) * len(CONTROLLER_COLUMNS) and len(raw) == len(rows) * n
    by = {(r["row"], r["column"]): r for r in rows}
    ours = by[("square_wave_error", "DME-DA")]
    values = np.arange(1.0, n + 1)
    assert ours["mean"] == pytest.approx(values.mean()) and ours["std"] == pytest.approx(values.std(ddof=1))
    assert ours["n"] == n and ours["diverged"] == 0 and ours["p_vs_dmeda"] is None
    smc = by[("square_wave_error", "GA-SMC")]
    assert smc["diverged"] == 1 and smc["n"] == n - 1  # the diverged repeat is not in the mean
    assert smc["mean"] == pytest.approx(10 * values[1:].mean())
    pid = by[("noise_error", "PSO-GA-PID")]
    assert pid["p_vs_dmeda"] == pytest.approx(2 / 2**n)  # n pairs of one sign: the exact two-sided p
    assert ours["paper"].count("±") == 1 and ours["unit"] == "m/s²"
    assert any(note.startswith(f"Control rows: {n} repeats") for note in notes)
