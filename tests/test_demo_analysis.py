"""demo/analysis.py: the analysis stage writes the report of the run's configuration and
summarises it with the report's own numbers (quick mode, about 3 s)."""

from __future__ import annotations

import json

import numpy as np

from dmeda_ctrl.config import default_config
from dmeda_ctrl.demo.analysis import analysis_stage
from dmeda_ctrl.demo.context import DemoContext


def test_the_stage_summary_is_the_reports_summary(tmp_path):
    ctx = DemoContext(out=tmp_path, config=default_config(), seed=0, rng=np.random.default_rng(0), quick=True)
    summary = analysis_stage(ctx)
    assert summary["files"] == ["report/report.html", "report/summary.json"]
    assert all((tmp_path / f).is_file() for f in summary["files"])
    report = json.loads((tmp_path / "report" / "summary.json").read_text())
    margins = report["margins"]
    assert summary["stable"] is report["stable"] is True and summary["verdict"] == report["verdict"]
    assert summary["phase_margin_v_deg"] == margins["v"]["phase_margin_deg"]
    assert summary["phase_margin_omega_deg"] == margins["omega"]["phase_margin_deg"]
    assert summary["delay_margin_v_s"] == margins["v"]["delay_margin_s"]
    assert summary["phase_margin_v_deg"] != summary["phase_margin_omega_deg"]  # the two loops differ
    assert summary["recommended_eso_bandwidth_rad_s"] == report["recommendation"]["bandwidth_rad_s"]
    assert summary["seconds"] > 0
