"""``dmeda demo`` (``dmeda_ctrl/commands/demo.py``): stages, atomic output, unknown stages."""

from __future__ import annotations

import json


def test_demo_config_stage_atomic(cli, tmp_path):
    out = tmp_path / "demo"
    proc = cli("demo", "--out", str(out), "--stages", "config", "--json")
    assert proc.returncode == 0, proc.stderr
    payload = json.loads(proc.stdout)
    assert payload["stages"]["config"]["files"] == ["config.toml"]
    assert (out / "config.toml").is_file() and (out / "summary.json").is_file()
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_demo_unknown_stage(cli, tmp_path):
    proc = cli("demo", "--out", str(tmp_path / "o"), "--stages", "confg")
    assert proc.returncode == 2
    assert "unknown demo stage 'confg'" in proc.stderr
    assert not (tmp_path / "o").exists()
