"""``dmeda bench``: the quick suite's outputs, determinism, the dask executor, seeds and stats."""

from __future__ import annotations

import filecmp
import json

import pytest

from dmeda_ctrl.bench.experiments import ALL, run_bench
from dmeda_ctrl.bench.runner import Executor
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
    "report_timing",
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
    # a quick budget reproduces nothing and refutes nothing of Table 1
    schwefel = next(line for line in summary.splitlines() if line.startswith("- Schwefel 1.2: DE-MMACO best"))
    assert schwefel.endswith("vs the paper's 3.15e-54 — quick budget, not comparable.")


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


def test_report_speed_rows(quick_all):
    """``dmeda bench report`` (in ``all``): the quick cart-pole report, timed, with its target
    (the timing itself is not asserted: speed targets are measured, not unit-tested)."""
    import csv

    out, payload = quick_all
    rows = list(csv.DictReader((out / "tables" / "report_timing.csv").open()))
    assert [r["report"] for r in rows] == ["report --model cartpole --quick"]  # --quick: no full report
    assert rows[0]["plant states"] == "4" and rows[0]["loop states"] == "7"
    assert float(rows[0]["seconds"]) > 0 and float(rows[0]["target [s]"]) == 10.0
    assert rows[0]["target"] in ("met", "NOT met")
