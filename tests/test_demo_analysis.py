"""demo/analysis.py: the analysis stage writes the report of the run's configuration and
summarises it with the report's own numbers (one quick stage on the paper's configuration,
conftest's ``paper_analysis_stage``)."""

from __future__ import annotations

import json


def test_the_stage_summary_is_the_reports_summary(paper_analysis_stage):
    out, summary = paper_analysis_stage
    assert summary["files"] == ["report/report.html", "report/summary.json"]
    assert all((out / f).is_file() for f in summary["files"])
    report = json.loads((out / "report" / "summary.json").read_text())
    margins = report["margins"]
    assert summary["stable"] is report["stable"] is True and summary["verdict"] == report["verdict"]
    assert summary["phase_margin_v_deg"] == margins["v"]["phase_margin_deg"]
    assert summary["phase_margin_omega_deg"] == margins["omega"]["phase_margin_deg"]
    assert summary["delay_margin_v_s"] == margins["v"]["delay_margin_s"]
    assert summary["phase_margin_v_deg"] != summary["phase_margin_omega_deg"]  # the two loops differ
    assert summary["recommended_eso_bandwidth_rad_s"] == report["recommendation"]["bandwidth_rad_s"]
    assert summary["seconds"] > 0


def test_analysis_stage_returns_files_and_key_numbers(paper_analysis_stage):
    out, res = paper_analysis_stage
    assert "report/report.html" in res["files"] and "report/summary.json" in res["files"]
    for f in res["files"]:
        assert (out / f).is_file()
    assert res["stable"] is True and res["recommended_eso_bandwidth_rad_s"] == 40.0
    assert 0.01 < res["delay_margin_v_s"] < 0.02
