"""``dmeda report --out DIR``."""

from __future__ import annotations

import json


def test_report_cli_writes_html_and_pngs(cli, tmp_path):
    out = tmp_path / "rep"
    proc = cli("report", "--out", str(out), "--quick", "--no-simulation", "--png", "--svg", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["stable"] is True and d["verdict"] == "stable"
    assert d["eso"]["beta1"] == 160.0
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in html and "Why the paper's ESO gains" in html
    assert len(list(out.glob("*.png"))) >= 6
    svgs = list(out.glob("*.svg"))
    assert len(svgs) >= 6 and svgs[0].read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_report_cli_bad_config(cli, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[eso]\nbeta1 = -3.0\n")
    proc = cli("report", "--out", str(tmp_path / "x"), "--config", str(cfg))
    assert proc.returncode == 2 and "beta1" in proc.stderr
    assert not (tmp_path / "x" / "report.html").exists()
