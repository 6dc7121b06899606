"""``dmeda bench`` (``dmeda_ctrl/commands/bench.py``): refused options."""

from __future__ import annotations


def test_bench_rejects_config_instead_of_ignoring_it(cli, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[robot]\nmass = 25.0\n")
    proc = cli("bench", "fig9", "--quick", "--config", str(cfg), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "--config is not supported" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
