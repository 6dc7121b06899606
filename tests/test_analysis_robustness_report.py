"""A robustness study's output folder (analysis/robustness_report.py)."""

from __future__ import annotations

import json

from conftest import ROBUSTNESS_SPECS as SPECS

from dmeda_ctrl.analysis.robustness import (
    LoopSpec,
    robustness_study,
)


def test_study_output_folder(tmp_path):
    from dmeda_ctrl.analysis.robustness_report import write_study

    spec = LoopSpec()
    res = robustness_study(spec, SPECS, runs=5, duration=2.0, seed=4)
    files = write_study(tmp_path, spec, res, worst=2)
    assert set(files) == {
        "runs.csv",
        "summary.json",
        "histograms.png",
        "scatter.png",
        "worst.png",
        "index.html",
    }
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(rows) == 6 and rows[0].startswith("run,mass,friction_theta,disturbance_x,position_error_max")
    html = (tmp_path / "index.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html.split("<body>")[1]
    assert json.loads((tmp_path / "summary.json").read_text())["runs"] == 5
