"""The HTML report: self-contained, states the verdict, margins, observer speed."""

from __future__ import annotations

import base64
import io
import json
import re

import pytest
from PIL import Image

from dmeda_ctrl.analysis.report import eso_choice
from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError


def test_report_is_self_contained_and_says_what_matters(paper_analysis_stage):
    out, _ = paper_analysis_stage
    html_path = out / "report" / "report.html"
    html = html_path.read_text(encoding="utf-8")
    assert "<html" in html and html.rstrip().endswith("</html>")
    assert not re.search(r'(src|href)="(?!data:)', html)  # no external files or URLs
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(images) >= 6
    img = Image.open(io.BytesIO(base64.b64decode(images[0])))
    assert img.size[0] >= 500
    for needle in (
        "Why the paper's ESO gains estimate the disturbance slowly",
        "phase margin",
        "delay margin",
        "Recommended choice",
        "Nyquist",
        "−0.6905"[1:],
    ):
        assert needle in html, needle
    s = json.loads((out / "report" / "summary.json").read_text())
    assert s["verdict"] == "stable" and s["stable"] is True
    assert s["eso"]["beta1"] == 160.0 and s["eso"]["beta2"] == 110.0
    assert 85 < s["margins"]["v"]["phase_margin_deg"] < 95
    paper = s["observer"]["paper (β1=160, β2=110)"]
    assert paper["slowest_time_constant_s"] == pytest.approx(1.44827, rel=1e-4)
    # nonlinear square-wave error (120 s quick run) matches the exact linear value
    assert paper["square_wave_error_max_simulated"] == pytest.approx(
        paper["square_wave_error_max_linear"], rel=0.01
    )
    assert s["recommendation"]["bandwidth_rad_s"] == 40.0


def test_eso_choice():
    assert eso_choice("paper") == ESOGains.paper()
    assert eso_choice("config", default_config()) == default_config().eso
    with pytest.raises(AnalysisError, match="eso must be"):
        eso_choice("fast")
