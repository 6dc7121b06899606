"""What the HTML reports share (analysis/report_html.py): formatting and the atomic writer."""

from __future__ import annotations

import json
import math

import pytest
from matplotlib.figure import Figure

from dmeda_ctrl.analysis.report_html import fmt, pole_text, small, write_html_report
from dmeda_ctrl.errors import OutputPathError


def test_formatting():
    assert fmt(None) == fmt(math.nan) == "—" and fmt(math.inf) == "∞"
    assert fmt(True) == "yes" and fmt(1.23456789, 3) == "1.23" and fmt(complex(-1, -2)) == "-1 − 2j"
    assert small(1e-30) == "< 1e-09" and small(0.5) == "0.5"
    assert pole_text([complex(-1, 2), -3.0, complex(-1, -2)]) == "-1 − 2j, -1 + 2j, -3"


def _build(calls):
    def build():
        calls.append(1)
        fig = Figure()
        fig.subplots().plot([0, 1], [0, 1])
        return {"first_line": "x"}, {"f": fig}, {"n": 1.5, "inf": math.inf}

    return build


def test_writes_html_and_summary_atomically(tmp_path, monkeypatch):
    import dmeda_ctrl.analysis.report_html as rh

    monkeypatch.setattr(rh, "render", lambda template, ctx: f"<html>{sorted(ctx)}</html>")
    calls = []
    res = write_html_report(tmp_path / "out", _build(calls), "loop_report.html.j2", png=True)
    assert calls == [1] and [f.name for f in res.files] == ["report.html", "summary.json", "f.png"]
    assert "images" in res.html.read_text() and json.loads(res.files[1].read_text())["n"] == 1.5


def test_a_foreign_folder_is_refused_before_any_work(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("not dmeda's")
    calls = []
    with pytest.raises(OutputPathError):
        write_html_report(out, _build(calls), "loop_report.html.j2")
    assert calls == [] and sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_a_failing_study_leaves_nothing(tmp_path):
    def build():
        raise ValueError("study failed")

    with pytest.raises(ValueError, match="study failed"):
        write_html_report(tmp_path / "out", build, "loop_report.html.j2")
    assert not (tmp_path / "out").exists()
