"""``dmeda bench``: the quick suite's outputs, determinism, the dask executor, seeds and stats."""

from __future__ import annotations

import filecmp
import json
import math
import time

import numpy as np
import pytest

from dmeda_ctrl.bench.experiments import ALL, run_bench
from dmeda_ctrl.bench.results import mean_std, wilcoxon_p
from dmeda_ctrl.bench.runner import Executor, Task, task_seeds
from dmeda_ctrl.errors import ConfigError

FIGURES = (
    "fig7_convergence.png",
    "fig8_paths.png",
    "fig8_convergence.png",
    "fig9_tracking.png",
    "fig10_disturbance.png",
    "fig11_velocity.png",
)
TABLES = (
    "table1",
    "fig7",
    "fig8",
    "fig9",
    "fig10",
    "fig11",
    "table2_control",
    "table2_planning",
    "table2_timing",
    "speed_timing",
    "planning",
    "planning_timing",
)


@pytest.fixture(scope="module")
def quick_all(tmp_path_factory):
    """One ``dmeda bench all --quick`` run (CLI, 2 local processes), shared by the tests."""
    from conftest import run_cli

    out = tmp_path_factory.mktemp("bench") / "quick"
    proc = run_cli("bench", "all", "--quick", "--seed", "7", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_quick_all_writes_every_table_figure_and_the_html(quick_all):
    out, payload = quick_all
    assert list(payload["experiments"]) == list(ALL)
    for f in FIGURES:
        assert (out / f).stat().st_size > 5000, f
    for t in TABLES:
        text = (out / "tables" / f"{t}.csv").read_text()
        assert text.count("\n") >= 2, t  # header + at least one row
    html = (out / "index.html").read_text()
    assert html.count("data:image/png;base64,") == len(FIGURES)
    summary = (out / "summary.md").read_text()
    for word in ("Table 1", "Fig. 7", "Fig. 8", "Fig. 9", "Fig. 10", "Fig. 11", "Table 2", "NOT reproduced"):
        assert word in summary
    assert (out / "raw" / "table2_runs.csv").is_file()
    # the paper's numbers are beside ours
    t2 = (out / "tables" / "table2_control.csv").read_text()
    assert "0.5 ± 0.012" in t2 and "25.3 ± 0.61*" in t2
    assert "3.15e-54" in (out / "tables" / "table1.csv").read_text()


def test_quick_table2_content(quick_all):
    import csv

    out, _ = quick_all
    rows = list(csv.DictReader((out / "tables" / "table2_control.csv").open()))
    by = {(r["row"], r["column"]): r for r in rows}
    # the paper's gains with a 100 ms delay diverge (K_f·T = 10 > π/2) and are reported as such
    paper_gains = by[("delay_overshoot", "DME-DA")]
    assert int(paper_gains["n"]) == 0 and int(paper_gains["diverged"]) == 2
    aware = float(by[("delay_overshoot_delay_aware", "DME-DA")]["mean"])
    assert 0.0 < aware < 100.0
    # the paper's ESO gains estimate the square wave far worse than the recommended ones
    paper = float(by[("square_wave_error", "DME-DA (paper ESO β=160/110)")]["mean"])
    rec = float(by[("square_wave_error", "DME-DA")]["mean"])
    assert paper > 10 * rec


def test_same_seed_identical_csvs_serial_vs_process_pool(quick_all, tmp_path):
    out, _ = quick_all
    again = tmp_path / "again"
    run_bench(["fig8", "fig10", "fig11"], again, quick=True, seed=7, executor=Executor("serial"))
    for name in ("fig8", "fig10", "fig11"):
        assert filecmp.cmp(out / "tables" / f"{name}.csv", again / "tables" / f"{name}.csv", shallow=False)
        assert filecmp.cmp(
            out / "raw" / f"{name}_runs.csv", again / "raw" / f"{name}_runs.csv", shallow=False
        )


def test_different_seed_changes_the_runs(tmp_path):
    a = run_bench(["fig8"], tmp_path / "a", quick=True, seed=1)
    b = run_bench(["fig8"], tmp_path / "b", quick=True, seed=2)
    assert (tmp_path / "a" / "raw" / "fig8_runs.csv").read_text() != (
        tmp_path / "b" / "raw" / "fig8_runs.csv"
    ).read_text()
    assert a.settings["seed"] == 1 and b.settings["seed"] == 2


def test_dask_local_cluster_equals_process_pool(quick_all, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, _ = quick_all
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
        Executor("dask", 1, client) as ex,
    ):
        run_bench(["fig11"], tmp_path / "dask", quick=True, seed=7, executor=ex)
    for f in ("tables/fig11.csv", "raw/fig11_runs.csv"):
        assert filecmp.cmp(out / f, tmp_path / "dask" / f, shallow=False)


def test_task_seeds_spawned_and_stable():
    s = task_seeds(0, "table2/noise", 20)
    assert s == task_seeds(0, "table2/noise", 20)
    assert task_seeds(0, "table2/noise", 5) == s[:5]  # prefix-stable: independent of the count
    assert len(set(s)) == 20
    assert s != task_seeds(1, "table2/noise", 20) and s != task_seeds(0, "table2/square", 20)
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        task_seeds(-1, "x", 2)


def test_statistics_helpers():
    m, s, n = mean_std([1.0, 2.0, None, float("nan"), 3.0])
    assert (m, n) == (2.0, 3) and s == pytest.approx(1.0)
    assert math.isnan(mean_std([None])[0])
    rng = np.random.default_rng(0)
    x = rng.normal(size=20)
    assert wilcoxon_p(x + 1.0, x) < 1e-4  # a clear shift
    assert wilcoxon_p(x, x) == 1.0
    assert wilcoxon_p([1.0], [2.0]) is None
    from scipy.stats import wilcoxon

    y = x + rng.normal(scale=0.5, size=20)
    assert wilcoxon_p(y, x) == pytest.approx(wilcoxon(y, x).pvalue)


def test_bad_input(cli, tmp_path):
    proc = cli("bench", "fig99", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "invalid choice" in proc.stderr
    proc = cli("bench", "fig8", "--executor", "dask", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "--scheduler" in proc.stderr
    proc = cli("bench", "fig8", "--runs", "1", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and "--runs must be >= 2" in proc.stderr
    assert not (tmp_path / "x").exists()
    with pytest.raises(ConfigError, match="unknown experiment 'fig12'"):
        run_bench(["fig12"], tmp_path / "y")
    with pytest.raises(ConfigError, match="executor must be one of"):
        Executor("threads")


def test_bench_rejects_config_instead_of_ignoring_it(cli, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[robot]\nmass = 25.0\n")
    proc = cli("bench", "fig9", "--quick", "--config", str(cfg), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "--config is not supported" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def _hold(seconds: float) -> float:
    """A task that takes *seconds* (module level: pool workers run it)."""
    time.sleep(seconds)
    return seconds


def test_a_failed_or_interrupted_map_ends_the_pool_at_once():
    """A failing task (here a TypeError at once) ends the pool's other busy workers and
    queued tasks instead of waiting 30 s for them (a Ctrl-C takes the same path); the
    executor's next map gets a new pool."""
    tasks = [Task("math:sqrt", {"x": -1.0})] + [Task(f"{__name__}:_hold", {"seconds": 30.0})] * 5
    start = time.monotonic()
    with Executor("process", 2) as ex:
        with pytest.raises(TypeError, match="keyword"):
            ex.map(tasks)
        assert ex.map([Task(f"{__name__}:_hold", {"seconds": 0.0})]) == [0.0]
    took = time.monotonic() - start
    assert took < 5.0, f"{took:.1f} s to fail, map again and close"
