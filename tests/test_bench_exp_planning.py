"""The optimisation and planning experiments of ``dmeda bench`` (``dmeda_ctrl/bench/exp_planning.py``):
the side-by-side table of ``dmeda bench speed`` from a measurement record.

The measurements (``speed_benchmark``, ``sweep_benchmark``) are replaced by a record given
here, so the table is checked against numbers known by hand, without running them.
"""

from __future__ import annotations

import pytest

from dmeda_ctrl.analysis import robustness
from dmeda_ctrl.bench.exp_planning import speed
from dmeda_ctrl.bench.results import BenchContext
from dmeda_ctrl.models import benchmark


@pytest.fixture
def speed_table(monkeypatch, tmp_path):
    """``record -> rows`` of the side-by-side table ``speed`` builds from *record*."""

    def rows(record):
        sweep = {k: v for k, v in record.items() if k.startswith("sweep_")}
        rest = {k: v for k, v in record.items() if k not in sweep}
        monkeypatch.setattr(benchmark, "speed_benchmark", lambda quick: dict(rest))
        monkeypatch.setattr(robustness, "sweep_benchmark", lambda runs, duration: dict(sweep))
        result = speed(BenchContext(tmp_path, quick=True))
        (table,) = [t for t in result.tables if t.name == "speed_summary_timing"]
        assert result.data == record
        return table.rows

    return rows


#: The keys ``speed_benchmark`` always records (values chosen so every ratio is exact).
_CORE = {
    "duration_s": 20.0,
    "integration_s": 0.5,
    "integration_native": True,
    "integration_mapaccum_s": 0.8,
    "integration_mapaccum_over_native": 1.6,
    "recording_chunk_s": 0.625,
    "outputs_share": 0.25,
    "simulate_no_monitor_s": 0.4,
    "metrics_share": 0.125,
    "simulate_s": 1.0,
    "simulate_over_integration": 1.25,
    "monitor_share": 0.0375,
    "monitor_share_measured_inside": 0.0125,
}
#: The keys of the end-to-end, batch and sweep measurements (present when measured).
_OPTIONAL = {
    "track_duration_s": 60.0,
    "track_wall_s": 2.0,
    "track_inside_s": 1.5,
    "track_startup_wall_s": 0.5,
    "track_bound_realtime_factor": 2400.0,
    "track_goal_attainable": True,
    "batch_1_thread_runs_per_s": 2.0,
    "batch_1_thread_runs_per_s_per_core": 2.0,
    "batch_2_thread_runs_per_s": 3.5,
    "batch_2_thread_runs_per_s_per_core": 1.75,
    "batch_2_threads_over_single": 1.75,
    "sweep_runs": 8,
    "sweep_duration_s": 10.0,
    "sweep_wall_s": 4.0,
    "sweep_runs_per_s": 2.0,
}

_CORE_ROWS = [
    {
        "quantity": "integration alone (20 s, bare RK4 states, native loop)",
        "seconds": 0.5,
        "realtime_factor": 40.0,
        "note": "reference of the ratios",
    },
    {
        "quantity": "integration alone as a compiled CasADi mapaccum chunk",
        "seconds": 0.8,
        "realtime_factor": 25.0,
        "note": "1.60x the native loop (CPU)",
    },
    {
        "quantity": "recording chunk (states + every output per step, as simulate runs it)",
        "seconds": 0.625,
        "realtime_factor": 32.0,
        "note": "outputs 25 % of the integration (CPU)",
    },
    {
        "quantity": "repeated simulate, monitor off",
        "seconds": 0.4,
        "realtime_factor": 50.0,
        "note": "metrics 12 % (CPU)",
    },
    {
        "quantity": "repeated simulate (cached simulator, monitor on)",
        "seconds": 1.0,
        "realtime_factor": 20.0,
        "note": "1.25x the integration (CPU); monitor 3.8 % (CPU), 1.2 % timed inside (set-up and checks)",
    },
]

_OPTIONAL_ROWS = [
    {
        "quantity": "dmeda track 60 s end to end (fresh process, bytecode cached as installed)",
        "seconds": 2.0,
        "realtime_factor": 30.0,
        "note": "1.5 s inside run()",
    },
    {"quantity": "dmeda track start-up (0.1 s run)", "seconds": 0.5, "realtime_factor": None, "note": ""},
    {
        "quantity": "dmeda track bound: start-up + integration alone",
        "seconds": None,
        "realtime_factor": 2400.0,
        "note": "the fastest end-to-end run this machine allows (goal 2000x attainable)",
    },
    {
        "quantity": "batch throughput, 1 thread(s)",
        "seconds": None,
        "realtime_factor": 40.0,
        "note": "2 runs/s per core",
    },
    {
        "quantity": "batch throughput, 2 thread(s)",
        "seconds": None,
        "realtime_factor": 70.0,
        "note": "1.75 runs/s per core",
    },
    {
        "quantity": "batch (2 threads) / single-run throughput",
        "seconds": None,
        "realtime_factor": None,
        "note": "1.75x (goal 1.6x)",
    },
    {
        "quantity": "sweep (8 runs x 10 s)",
        "seconds": 4.0,
        "realtime_factor": 20.0,
        "note": "2 runs/s",
    },
]


def test_speed_table_of_a_full_record_by_hand(speed_table):
    """Every row of a record with every measurement; the real-time factors are simulated
    time over seconds (T / s), the batch's and the sweep's runs per second times the run's
    duration."""
    rows = speed_table({**_CORE, **_OPTIONAL})
    assert [r["quantity"] for r in rows] == [r["quantity"] for r in _CORE_ROWS + _OPTIONAL_ROWS]
    for got, want in zip(rows, _CORE_ROWS + _OPTIONAL_ROWS):
        assert got.keys() == want.keys()
        assert got["note"] == want["note"]
        for key in ("seconds", "realtime_factor"):
            assert got[key] == (None if want[key] is None else pytest.approx(want[key], rel=1e-12)), got


def test_speed_table_leaves_out_what_was_not_measured(speed_table):
    rows = speed_table(dict(_CORE))
    assert [r["quantity"] for r in rows] == [r["quantity"] for r in _CORE_ROWS]
    no_native = speed_table({**_CORE, "integration_native": False})
    assert no_native[0]["quantity"] == "integration alone (20 s, bare RK4 states, mapaccum: no native loop)"


def test_speed_table_says_when_the_track_goal_is_not_attainable(speed_table):
    record = {**_CORE, "track_bound_realtime_factor": 900.0, "track_goal_attainable": False}
    (bound,) = [r for r in speed_table(record) if r["quantity"].startswith("dmeda track bound")]
    assert bound["note"].endswith("(goal 2000x not attainable here)")
    assert bound["realtime_factor"] == 900.0


@pytest.mark.parametrize("threads", [1, 2])
def test_speed_table_shows_each_batch_measurement_alone(speed_table, threads):
    key = f"batch_{threads}_thread_runs_per_s"
    rows = speed_table({**_CORE, key: 4.0, key + "_per_core": 4.0 / threads})
    assert [r["quantity"] for r in rows[len(_CORE_ROWS) :]] == [f"batch throughput, {threads} thread(s)"]
    assert rows[-1]["realtime_factor"] == pytest.approx(80.0, rel=1e-12)


def test_fmu_peer_rows_name_each_engine():
    """The peer table has one row per system; a missing libcosim column is None, not a number."""
    from dmeda_ctrl.bench.exp_planning import _peer_rows

    row = {
        "dmeda": {"us_per_step": 5.0},
        "fmpy_loop": {"us_per_step": 4.0},
        "fmpy_vs_dmeda_max_difference": 0.0,
    }
    with_lc = {**row, "libcosim": {"us_per_step": 10.0}, "ratio_to_libcosim": 0.5}
    rows = _peer_rows({"systems": {"robot": with_lc, "chain": row}})
    assert rows[0] == {
        "system": "robot",
        "dmeda_us_per_step": 5.0,
        "fmpy_loop_us_per_step": 4.0,
        "libcosim_us_per_step": 10.0,
        "dmeda_to_libcosim": 0.5,
        "csv_fraction_of_stepping": None,
        "csv_values_per_second": None,
        "csv_stream_added_wall_fraction": None,
        "csv_stream_added_wall_fraction_free_core": None,
        "csv_stream_fixed_fraction": None,
        "csv_stream_open_close_ms": None,
        "csv_stream_loop_slowdown_fraction": None,
        "sibling_thread_slowdown_fraction": None,
        "csv_stream_added_cpu_fraction": None,
        "fmpy_vs_dmeda_max_difference": 0.0,
    }
    assert rows[1]["libcosim_us_per_step"] is None and rows[1]["dmeda_to_libcosim"] is None
    timed = _peer_rows(
        {"systems": {"robot": {**row, "csv_stream_open_ms": 0.25, "csv_stream_close_ms": 0.5}}}
    )
    assert timed[0]["csv_stream_open_close_ms"] == 0.75


def test_fmu_thread_rows_give_the_speedup_over_one_thread():
    """Rows of the parallel-stepping table: µs per step by thread count, speed-up = ratio to 1 thread."""
    from dmeda_ctrl.bench.exp_planning import _thread_rows

    par = {"us_per_step": {"1": 300.0, "2": 200.0}, "threads_used": 2, "speedup_rounds": 1.4}
    par["control_speedup"] = 1.9
    rows = _thread_rows(par)
    assert rows[0] == {
        "threads": 1,
        "threads_used": 1,
        "us_per_step": 300.0,
        "speedup": 1.0,
        "speedup_median_of_rounds": 1.0,
        "control_two_threads_hashing": None,
    }
    assert rows[1]["speedup"] == pytest.approx(1.5, rel=1e-15) and rows[1]["speedup_median_of_rounds"] == 1.4
    assert rows[1]["control_two_threads_hashing"] == 1.9


def test_fmu_thread_tables_are_those_measured_heavy_and_light():
    """One table per measured case: ``threads`` (heavy FMUs), ``threads_light`` and
    ``threads_gauss_seidel``; none left out."""
    from dmeda_ctrl.bench.exp_planning import _thread_tables

    def par(substeps: int, one: float, two: float) -> dict:
        return {
            "us_per_step": {"1": one, "2": two},
            "threads_used": 2,
            "speedup_rounds": one / two,
            "control_speedup": 1.9,
            "fmus": 4,
            "substeps": substeps,
            "rounds": 5,
            "cpu_count": 2,
        }

    tables = _thread_tables({"threads": par(10_000, 800.0, 410.0), "threads_light": par(100, 8.0, 5.0)})
    assert [t.name for t in tables] == ["fmu_threads", "fmu_threads_light"]
    assert "4 CS FMUs x 100 internal steps, wall" in tables[1].title
    assert tables[1].rows[1]["speedup"] == pytest.approx(1.6, rel=1e-15)
    assert [t.name for t in _thread_tables({"threads": None, "threads_light": None})] == []
    # Gauss-Seidel: its own table, the waves in the title
    gs = {**par(100, 14.0, 10.5), "order": "gauss-seidel", "waves": [["o0", "o1", "o2"], ["o3"]]}
    tables = _thread_tables({"threads_gauss_seidel": gs})
    assert [t.name for t in tables] == ["fmu_threads_gauss_seidel"]
    assert "100 internal steps, Gauss-Seidel waves {o0, o1, o2} {o3}, wall" in tables[0].title
    assert tables[0].rows[1]["speedup"] == pytest.approx(14.0 / 10.5, rel=1e-15)
