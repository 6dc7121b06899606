"""The planner benchmarks (``planners/benchmark.py``)."""

from __future__ import annotations

import pytest


def test_benchmarks_return_consistent_dicts(tmp_path):
    from dmeda_ctrl.planners.benchmark import grid3d_benchmark, movingai_benchmark, random_grid_benchmark

    out = random_grid_benchmark(size=12, density=0.2, maps=3, algorithms=("astar", "de-mmaco"), seed=1)
    assert out["results"]["astar"]["mean_length_ratio"] == pytest.approx(1.0)
    assert out["results"]["astar"]["success_rate"] == 1.0
    assert out["results"]["de-mmaco"]["mean_length_ratio"] >= 1.0 - 1e-12
    assert out["results"]["de-mmaco"]["peak_memory_mb"] > 0
    out3 = grid3d_benchmark(8, 8, 4, 0.2, maps=2, algorithms=("astar",))
    assert out3["results"]["astar"]["max_length_ratio"] == pytest.approx(1.0)
    from conftest import FIXTURES

    mai = movingai_benchmark(FIXTURES / "maps" / "lak105d.map", limit=10, algorithm="astar")
    assert mai["success_rate"] == 1.0 and mai["max_length_ratio"] == pytest.approx(1.0, abs=1e-5)
