"""Where the benchmark data is found (``dmeda_ctrl/datasets.py``)."""

from __future__ import annotations

import os

from dmeda_ctrl import datasets


# --------------------------------------------------------------------------- data discovery
def test_data_dir_env_and_loud_skip(monkeypatch, tmp_path):
    monkeypatch.setenv(datasets.DATA_ENV, str(tmp_path))
    assert datasets.data_dir() == tmp_path and datasets.movingai_dir() == tmp_path / "movingai"
    path, why = datasets.movingai_map("arena")
    assert path is None and "DMEDA_DATA" in why and str(tmp_path) in why
    from dmeda_ctrl.bench.planning import movingai_run

    out = movingai_run("arena", 2, 0, walks=10)
    assert "skipped" in out and "not found" in out["skipped"]
    monkeypatch.delenv(datasets.DATA_ENV)
    default = datasets.data_dir()
    if os.environ.get("DMEDA_TEST_INSTALLED"):  # an installed copy has no checkout default
        assert default is None
        assert "set DMEDA_DATA" in datasets.movingai_map("arena")[1]
    else:
        assert default is not None and default.parts[-2:] == ("shared", "benchmarks")
