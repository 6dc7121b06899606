"""models.batch: the batch's own rules, against single runs and the documented defaults.

Written for the mutation run of ``models/batch.py`` (``.ci/mutation``): every traceable
signal against ``simulate``'s series (also with a decimation that does not divide the chunk),
a divergence the monitor finds in the middle of a run, the parameter and seed rules, the
groups and threads a batch chooses, the result's rows and its metric lookup (the workers'
stop on a failure or an interrupt is in ``test_models_batch.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.errors import LimitError, ModelError
from dmeda_ctrl.models import batch as batch_module
from dmeda_ctrl.models.batch import METRIC_NAMES, parameter_matrix, simulate_batch
from dmeda_ctrl.models.closed_loop import ClosedLoopOptions, closed_loop
from dmeda_ctrl.models.monitor import MonitorOptions
from dmeda_ctrl.models.simulate import simulate
from dmeda_ctrl.rng import make_rng


@pytest.fixture(scope="module")
def line():
    return closed_loop(reference="line")


def test_every_traceable_signal_equals_the_single_run_also_with_an_odd_decimation(line):
    """Every state and output ``simulate`` reports (but the command derivatives, which the
    batch does not record), every 7th sample of a run of two chunks (the native chunk holds
    8100 steps: 7 does not divide it, so the second chunk starts at an offset)."""
    single = simulate(line, 9.0, 1e-3, initial_offset=0.1)
    columns = {k: v for k, v in single.columns().items() if k not in ("t", "dv_c", "domega_c")}
    out = simulate_batch(
        line, [{}], 9.0, 1e-3, initial_offset=0.1, trace_every=7, trace_signals=list(columns)
    )
    assert set(out.traces) == set(columns)
    np.testing.assert_array_equal(out.trace_times, single.t[::7])
    for name, values in columns.items():
        np.testing.assert_allclose(out.traces[name][0], values[::7], rtol=1e-12, atol=1e-15, err_msg=name)


def test_unknown_trace_signals_are_named_with_the_nearest_valid_one(line):
    with pytest.raises(ModelError, match=r"^unknown trace signal 'e_yy'; did you mean 'e_y'\?$"):
        simulate_batch(line, [{}], 0.1, trace_every=1, trace_signals=("e_yy",))
    with pytest.raises(
        ModelError, match=r"^unknown trace signal 'dv_c'; did you mean 'v_c'\?$"
    ):  # not recorded
        simulate_batch(line, [{}], 0.1, trace_every=1, trace_signals=("dv_c",))
    with pytest.raises(
        ModelError, match=r"^unknown trace signal 'position_eror'; did you mean 'position_error'\?$"
    ):
        simulate_batch(line, [{}], 0.1, trace_every=1, trace_signals=("position_eror",))
    with pytest.raises(ModelError, match=r"^unknown trace signal 'qqq'$"):
        simulate_batch(line, [{}], 0.1, trace_every=1, trace_signals=("qqq",))


def test_a_divergence_the_monitor_finds_mid_run_is_marked(line):
    """Huge measurement noise blows the loop up after a few steps although its start passes
    the step-size checks: the monitor's chunk check marks the run (also with explicit
    MonitorOptions); without the monitor the run is not marked and its metrics are NaN."""
    noisy = closed_loop(reference="line", options=ClosedLoopOptions(noise=1e6))
    for monitor in (True, MonitorOptions()):
        out = simulate_batch(noisy, [{}, {}], 1.0, seeds=[1, 2], threads=1, monitor=monitor)
        assert out.diverged.tolist() == [True, True]
        assert all("non-finite state" in r for r in out.reasons)
        assert 0.0 < out.diverged_at[0] < 0.1
        assert all(math.isnan(out.metrics[name][0]) for name in METRIC_NAMES)
    off = simulate_batch(noisy, [{}], 1.0, seeds=[1], threads=1, monitor=False)
    assert off.diverged.tolist() == [False] and off.reasons == (None,)
    assert math.isnan(off.metrics["position_error_max"][0])


def test_estimation_windows_cover_the_disturbance_edges(line):
    """A 60 s run with the square disturbance has its first edge at 50 s: the batch's
    estimation metrics skip the same edge window as the single run's."""
    square = closed_loop(reference="line", disturbance_spec="square")
    out = simulate_batch(square, [{}], 60.0, threads=1)
    ref = simulate(square, 60.0).metrics
    for name in ("disturbance_estimate_error_max", "disturbance_estimate_error_rms"):
        assert out.metrics[name][0] == pytest.approx(getattr(ref, name), rel=1e-12), name


def test_parameter_sets_as_one_mapping_a_vector_or_rows(line):
    p0 = line.p0
    np.testing.assert_array_equal(
        parameter_matrix(line, {"mass": 21.0}), [line.parameter_vector({"mass": 21.0})]
    )
    np.testing.assert_array_equal(parameter_matrix(line, p0), [p0])
    np.testing.assert_array_equal(parameter_matrix(line, [p0, p0]), [p0, p0])
    with pytest.raises(
        ModelError, match=rf"^parameters must be N x {p0.size} numbers .*got \(0, {p0.size}\)$"
    ):
        parameter_matrix(line, np.zeros((0, p0.size)))
    with pytest.raises(ModelError, match=r"got \(1, 3\)$"):
        parameter_matrix(line, [1.0, 2.0, 3.0])
    bad = np.tile(p0, (3, 1))
    bad[2, 0] = math.inf
    with pytest.raises(ModelError, match=r"^parameter set 2 is not finite$"):
        parameter_matrix(line, bad)


def test_seeds_only_with_noise_drawn_over_32_bits_from_one_seed(line):
    assert simulate_batch(line, [{}, {}], 0.1, seeds=5).seeds == (None, None)  # no noise: no seeds
    noisy = closed_loop(reference="line", options=ClosedLoopOptions(noise=0.01))
    seeds = batch_module._seeds(7, 300, True)
    assert seeds == [int(s) for s in make_rng(7).integers(0, 2**32, size=300)]  # documented: [0, 2^32)
    assert min(seeds) >= 0 and max(seeds) < 2**32 and max(seeds) > 2**31
    assert simulate_batch(noisy, [{}, {}], 0.1, seeds=7).seeds == tuple(batch_module._seeds(7, 2, True))
    assert simulate_batch(noisy, [{}, {}], 0.1, seeds=[4, 9]).seeds == (4, 9)
    with pytest.raises(ModelError, match=r"^seeds must give one seed per run \(2\), got 3$"):
        simulate_batch(noisy, [{}, {}], 0.1, seeds=[1, 2, 3])


@pytest.mark.parametrize(
    ("runs", "threads", "size", "workers"),
    [(12, 3, 2, 3), (3, 2, 2, 2), (1, 2, 1, 1), (5, 8, 1, 5), (7, 1, 2, 1)],
)
def test_groups_and_threads_by_default(line, runs, threads, size, workers):
    """runs_per_call defaults to 2 (documented), fewer when every thread needs a group:
    min(2, ceil(runs / threads)); the workers are at most the groups."""
    out = simulate_batch(line, [{}] * runs, 0.05, threads=threads)
    assert (out.meta["runs_per_call"], out.meta["threads"]) == (size, workers)


def test_threads_default_to_the_cpu_count(line, monkeypatch):
    monkeypatch.setattr(batch_module.os, "cpu_count", lambda: 3)
    assert simulate_batch(line, [{}] * 12, 0.05).meta["threads"] == 3
    monkeypatch.setattr(batch_module.os, "cpu_count", lambda: None)
    assert simulate_batch(line, [{}] * 12, 0.05).meta["threads"] == 1


def test_trace_samples_are_checked_against_the_limit_before_the_run(line, monkeypatch):
    """Two runs of 1000 steps traced at every sample: 2 * (1000 + 1) = 2002 samples (each
    run alone needs 1001, within both limits)."""
    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "2002")
    assert simulate_batch(line, [{}, {}], 1.0, trace_every=1).traces["x"].shape == (2, 1001)
    assert simulate_batch(line, [{}, {}], 1.0, trace_every=3).traces["x"].shape == (2, 334)
    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "1336")  # 4 runs * (1000 // 3 + 1): whole samples only
    assert simulate_batch(line, [{}] * 4, 1.0, trace_every=3).traces["x"].shape == (4, 334)
    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "2001")
    with pytest.raises(
        LimitError, match=r"^decimated traces of 2 runs needs 2e\+03 samples, more than the limit of 2e\+03"
    ):
        simulate_batch(line, [{}, {}], 1.0, trace_every=1)


def test_initial_state_given_or_refused(line):
    x0 = line.x0(0.3)
    given = simulate_batch(line, [{}], 0.5, x0=x0)
    offset = simulate_batch(line, [{}], 0.5, initial_offset=0.3)
    assert given.metrics["position_error_max"][0] == offset.metrics["position_error_max"][0]
    with pytest.raises(ModelError, match=rf"^x0 must be {line.n_states} finite numbers$"):
        simulate_batch(line, [{}], 0.5, x0=x0[:-1])
    bad = x0.copy()
    bad[0] = math.nan
    with pytest.raises(ModelError, match=rf"^x0 must be {line.n_states} finite numbers$"):
        simulate_batch(line, [{}], 0.5, x0=bad)


def test_rows_and_metric_lookup(line):
    out = simulate_batch(line, [{"mass": 19.0}, {"mass": 21.0}], 0.5)
    rows = out.rows()
    assert [r["run"] for r in rows] == [0, 1] and [r["mass"] for r in rows] == [19.0, 21.0]
    for i, row in enumerate(rows):
        assert set(row) == {"run", *out.parameter_names, *out.metrics, "diverged", "reason", "seed"}
        for name in METRIC_NAMES:
            assert row[name] == out.metrics[name][i] or (
                math.isnan(row[name]) and math.isnan(out.metrics[name][i])
            )
        assert row["diverged"] is False and row["reason"] is None and row["seed"] is None
    np.testing.assert_array_equal(out.metric("position_error_max"), out.metrics["position_error_max"])
    with pytest.raises(
        ModelError, match=r"^unknown metric 'position_error_mx'; did you mean 'position_error_max'\?"
    ):
        out.metric("position_error_mx")
    with pytest.raises(ModelError, match=r"^unknown metric 'zzz' valid: "):
        out.metric("zzz")


def test_defaults_keep_no_traces_and_the_meta_states_the_run(line):
    out = simulate_batch(line, [{}], 0.25, dt=5e-4)
    assert out.traces == {} and out.trace_times is None
    assert out.meta["duration"] == pytest.approx(0.25, abs=1e-15) and out.meta["dt"] == 5e-4
    assert out.meta["runs"] == 1 and out.meta["controller"] == line.controller.name
