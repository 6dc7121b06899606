"""dmeda_ctrl.fmu.peers: the peer benchmark (dmeda beside the outside engines) and the CSV stream's cost."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py

from dmeda_ctrl.fmu import peers


def _chain(monkeypatch):
    folder = cache.reference_fmu("VanDerPol", 2).parent
    monkeypatch.setenv("DMEDA_BENCH_REFERENCE_FMUS", str(folder))
    spec = peers.chain_system()
    assert isinstance(spec, peers.PeerSystem)
    return spec


def test_peer_benchmark_states_why_libcosim_is_missing(monkeypatch, tmp_path):
    spec = _chain(monkeypatch)
    monkeypatch.setattr(peers, "robot_system", lambda folder, step: spec)
    monkeypatch.setattr(peers, "libcosim_missing", lambda: "libcosimpy is not importable (test)")
    out = peers.peer_benchmark(tmp_path, 0.02, 1e-3, repeats=1, stream_pairs=3)
    assert out["skipped"] == {"libcosim": "libcosimpy is not importable (test)"}
    row = out["systems"]["chain"]
    assert set(row) == {
        "dmeda",
        "fmpy_loop",
        "fmpy_vs_dmeda_max_difference",
        "csv_columns",
        "csv_fraction_of_stepping",
        "csv_values_per_second",
        "csv_stream_pairs",
        "csv_stream_added_wall_fraction",
        "csv_stream_added_wall_fraction_range",
        "csv_stream_added_cpu_fraction",
        "csv_stream_writer_cpu_fraction",
        "csv_stream_loop_slowdown_fraction",
        "csv_stream_open_ms",
        "csv_stream_close_ms",
        "csv_stream_tail_rows",
        "csv_stream_added_run_wall_fraction",
        "csv_stream_control_speedup",
        "csv_stream_sibling_slowdown_fraction",
        "csv_stream_pairs_with_a_free_core",
        "csv_stream_added_wall_fraction_free_core",
        "csv_stream_fixed_fraction",
        "csv_stream_control_fraction",
        "csv_stream_control_fraction_range",
        "csv_stream_result_added_ms",
    }
    lo, hi = row["csv_stream_added_wall_fraction_range"]
    assert row["csv_stream_pairs"] == 3 and lo <= row["csv_stream_added_wall_fraction"] <= hi
    lo, hi = row["csv_stream_control_fraction_range"]
    assert -1.0 < lo <= row["csv_stream_control_fraction"] <= hi
    assert row["csv_stream_writer_cpu_fraction"] >= 0 and row["csv_stream_close_ms"] > 0
    assert row["csv_stream_open_ms"] > 0 and out["csv_stream_duration"] == 0.02
    assert row["csv_stream_sibling_slowdown_fraction"] > -1.0  # a ratio of wall times, minus 1
    fixed = 1e-3 * (row["csv_stream_open_ms"] + row["csv_stream_close_ms"])  # medians: not exact sums
    assert row["csv_stream_added_wall_fraction"] > row["csv_stream_loop_slowdown_fraction"] or fixed == 0
    assert row["csv_stream_fixed_fraction"] > 0  # opening and closing over the plain loop
    assert (tmp_path / "peer_streamed.csv").read_text().count("\n") == 1 + 21  # header, 20 steps
    assert len(out["load_average_before"]) == 3 and out["cpu_count"] >= 1
    assert row["csv_stream_control_speedup"] > 0 and 0 <= row["csv_stream_pairs_with_a_free_core"] <= 3
    assert row["csv_columns"] == 1 + 2 + 2 + 2 and row["csv_fraction_of_stepping"] > 0  # time + Real outputs
    assert row["csv_values_per_second"] > 0 and out["csv_formatter"] == "compiled"
    assert row["fmpy_vs_dmeda_max_difference"] == 0.0 and row["dmeda"]["us_per_step"] > 0


def test_stream_cost_splits_the_added_time_into_the_fixed_part_and_the_loops(monkeypatch, tmp_path):
    """Per pair: the added wall fraction is the loop's slowdown plus the opening and closing
    over the plain loop (fixed_fraction), to rounding; the CSV is the whole table."""
    spec = _chain(monkeypatch)
    rows = peers.stream_cost(spec, 0.05, 1e-3, tmp_path / "s.csv", pairs=2)
    assert len(rows) == 2
    for r in rows:
        assert r["fixed_fraction"] > 0 and r["open_ms"] > 0 and r["close_ms"] > 0
        assert abs(r["added_wall_fraction"] - (r["loop_slowdown_fraction"] + r["fixed_fraction"])) < 1e-9
    assert (tmp_path / "s.csv").read_text().count("\n") == 1 + 51  # header, 50 steps and the start


def test_stream_cost_rotates_the_plain_streamed_and_control_runs(monkeypatch, tmp_path):
    """Each kind of run takes each place of a pair once in three pairs (the layout of memory
    changes from run to run: a fixed order would favour one kind); the control is a plain run,
    and the run after the streamed one is a plain run that is not measured."""
    spec = _chain(monkeypatch)
    calls, real = [], peers.run_dmeda

    def run(spec, duration, step, csv=None, stream=None):
        calls.append(stream)
        return real(spec, duration, step, csv=csv, stream=stream)

    monkeypatch.setattr(peers, "run_dmeda", run)
    rows = peers.stream_cost(spec, 0.01, 1e-3, tmp_path / "s.csv", pairs=3)
    assert len(calls) == 12 and all(r["control_fraction"] > -1.0 for r in rows)
    places = [[c is not None for c in calls[4 * i : 4 * i + 4]].index(True) for i in range(3)]
    assert sorted(places) == [0, 1, 2]  # the streamed run first, second and third once each
    assert all(calls[4 * i + p + 1] is None for i, p in enumerate(places))  # a plain run after it
