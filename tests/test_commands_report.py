"""``dmeda report --out DIR``."""

from __future__ import annotations

import json


def test_report_cli_writes_html_and_pngs(cli, tmp_path):
    out = tmp_path / "rep"
    proc = cli("report", "--out", str(out), "--quick", "--no-simulation", "--png", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["stable"] is True and d["verdict"] == "stable"
    assert d["eso"]["beta1"] == 160.0
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in html and "Why the paper's ESO gains" in html
    assert len(list(out.glob("*.png"))) >= 6
    assert not list(out.glob("*.svg"))  # only with --svg


def test_svg_figures_are_svg_documents():
    """--svg writes each report figure through figure_svg (checked on one small figure:
    rendering all six costs more than the CLI mapping it would test)."""
    import xml.etree.ElementTree as ET

    from dmeda_ctrl.analysis.frequency import figure_svg, pole_map_figure

    svg = figure_svg(pole_map_figure({"a": [complex(-1.0, 2.0), complex(-1.0, -2.0)]}, title="poles"))
    root = ET.fromstring(svg)
    assert root.tag.endswith("svg") and svg.lstrip().startswith(b"<?xml")


def test_report_cli_bad_config(cli, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[eso]\nbeta1 = -3.0\n")
    proc = cli("report", "--out", str(tmp_path / "x"), "--config", str(cfg))
    assert proc.returncode == 2 and "beta1" in proc.stderr
    assert not (tmp_path / "x" / "report.html").exists()
