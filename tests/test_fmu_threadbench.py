"""dmeda_ctrl.fmu.threadbench: the parallel-stepping benchmark runs, checks its runs agree bitwise."""

from __future__ import annotations

import pytest

from dmeda_ctrl.errors import BenchmarkError
from dmeda_ctrl.fmu.threadbench import thread_benchmark


def test_thread_benchmark_reports_both_thread_counts(tmp_path):
    """A tiny ring (3 FMUs, 20 internal steps, 5 steps): medians per thread count, one ratio."""
    res = thread_benchmark(tmp_path, duration=0.05, step=0.01, rounds=2, threads=2, fmus=3, substeps=20)
    assert set(res["us_per_step"]) == {"1", "2"} and res["threads_used"] == 2 and res["identical"]
    us = res["us_per_step"]
    assert res["speedup"] == pytest.approx(us["1"] / us["2"], rel=1e-12) and res["speedup_rounds"] > 0
    assert res["control_speedup"] > 0
    with pytest.raises(BenchmarkError, match="bad thread benchmark set-up"):
        thread_benchmark(tmp_path, threads=1)


def test_thread_benchmark_under_gauss_seidel_reports_the_waves_and_the_loop(tmp_path):
    """The ring of 4 in Gauss-Seidel order: waves {o0, o1, o2}, {o3}, on the compiled threads."""
    res = thread_benchmark(
        tmp_path, duration=0.05, step=0.01, rounds=1, threads=2, fmus=4, substeps=20, order="gauss-seidel"
    )
    assert res["order"] == "gauss-seidel" and res["waves"] == [["o0", "o1", "o2"], ["o3"]]
    assert res["loop"] == "compiled" and res["threads_used"] == 2 and res["identical"]
    jacobi = thread_benchmark(tmp_path, duration=0.05, step=0.01, rounds=1, threads=2, fmus=4, substeps=20)
    assert jacobi["order"] == "jacobi" and jacobi["waves"] == [["o0", "o1", "o2", "o3"]]
    with pytest.raises(BenchmarkError, match="order 'sideways'"):
        thread_benchmark(tmp_path, order="sideways")
