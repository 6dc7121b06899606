"""bench/model_report.py: the ``dmeda bench report`` table and verdicts from the measured
timings (canned here: the timing itself is the bench's, never a unit test's)."""

from __future__ import annotations

from dmeda_ctrl.bench import model_report
from dmeda_ctrl.bench.results import BenchContext


def _timing(quick_s: float, full_s: float | None) -> dict:
    runs = {
        "quick": {
            "seconds": quick_s,
            "plant_states": 4,
            "loop_states": 7,
            "verdict": "stable",
            "target_s": 10.0,
        }
    }
    if full_s is not None:
        runs["full"] = {
            "seconds": full_s,
            "plant_states": 4,
            "loop_states": 7,
            "verdict": "stable",
            "target_s": 60.0,
        }
    return {"runs": runs}


def test_rows_and_verdicts_follow_the_targets(tmp_path, monkeypatch):
    calls = []

    def fake(executor, target, label, **kw):
        calls.append((target, label, kw))
        return _timing(3.456, 75.0)

    monkeypatch.setattr(model_report, "call_task", fake)
    res = model_report.report(BenchContext(out=tmp_path))
    assert calls == [("dmeda_ctrl.bench.model_report:report_timing", "report", {"quick": False})]
    (table,) = res.tables
    assert table.timing and [r["report"] for r in table.rows] == [
        "report --model cartpole --quick",
        "report --model cartpole",
    ]
    assert table.rows[0]["seconds"] == 3.46 and table.rows[0]["target"] == "met"
    assert table.rows[1]["target"] == "NOT met" and table.rows[1]["target [s]"] == 60.0
    assert res.notes == ["report --model speed targets: NOT met for report --model cartpole."]


def test_quick_bench_times_the_quick_report_only(tmp_path, monkeypatch):
    monkeypatch.setattr(model_report, "call_task", lambda executor, target, label, **kw: _timing(2.0, None))
    res = model_report.report(BenchContext(out=tmp_path, quick=True))
    assert len(res.tables[0].rows) == 1 and res.notes == ["report --model speed targets: all met."]
    assert (model_report.QUICK_TARGET_S, model_report.FULL_TARGET_S) == (10.0, 60.0)
