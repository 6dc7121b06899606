"""Cached simulator, streaming metrics and batched runs.

Cross-checks: the batch against a loop of single ``simulate`` calls (metrics to 1e-12,
states bitwise), the streaming metrics against :func:`tracking_metrics` on whole series
(1e-12, any chunking), the cached simulator against a rebuild.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from dmeda_ctrl.errors import LimitError, ModelError, RunStopped
from dmeda_ctrl.models import batch as batch_module
from dmeda_ctrl.models import chunk_build, fixed_step
from dmeda_ctrl.models.batch import METRIC_NAMES, parameter_matrix, simulate_batch
from dmeda_ctrl.models.metrics import MetricsAccumulator, tracking_metrics
from dmeda_ctrl.models.monitor import MonitorOptions
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop
from dmeda_ctrl.rng import make_rng

#: Length of the closed loop's parameter vector (plant, kinematic, ESO parameters).
N_P = closed_loop().parameters.size


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"reference": "line", "disturbance_spec": "square", "options": ClosedLoopOptions(noise=0.1)},
        {"reference": "line", "options": ClosedLoopOptions(delay=0.01)},  # shift register (K_f·T = 1 < π/2)
    ],
)
def test_batch_equals_a_loop_of_single_runs(kwargs):
    loop = closed_loop(**kwargs)
    sets = [
        {"mass": 18.0},
        {"mass": 22.0, "kv": 30.0},
        {"eso_beta1": 4.0, "eso_beta2": 4.0},
        {"friction_theta": 2.5},
    ]
    seeds = [3, 1, 4, 1]
    batch = simulate_batch(
        loop, sets, 11.0, 1e-3, seeds=seeds, initial_offset=0.2, trace_every=50, threads=2, runs_per_call=3
    )
    assert not batch.diverged.any() and len(batch) == 4
    np.testing.assert_array_equal(batch.parameters, parameter_matrix(loop, sets))
    for i, named in enumerate(sets):
        single = simulate(loop, 11.0, 1e-3, p=loop.parameter_vector(named), seed=seeds[i], initial_offset=0.2)
        ref = single.metrics.to_dict()
        for name in METRIC_NAMES:
            if ref[name] is not None:
                assert _rel(batch.metrics[name][i], ref[name]) < 1e-12, name
        np.testing.assert_array_equal(batch.traces["x"][i], single.states[::50, 0])  # same compiled code
        np.testing.assert_allclose(batch.traces["position_error"][i], single.position_error[::50], rtol=1e-12)
    assert batch.trace_times is not None and batch.trace_times[1] == pytest.approx(0.05)


def test_a_diverged_run_is_marked_and_the_others_go_on():
    loop = closed_loop(reference="line")
    p = parameter_matrix(loop, [{}, {"kv": 3000.0, "komega": 3000.0}, {"mass": 25.0}])
    batch = simulate_batch(loop, p, 3.0, 1e-3, threads=1)
    assert batch.diverged.tolist() == [False, True, False]
    assert "fixed-step RK4 is unstable" in batch.reasons[1] and batch.diverged_at[1] == 0.0
    assert np.isnan(batch.metrics["position_error_max"][1])
    assert np.isfinite(batch.metrics["position_error_max"][[0, 2]]).all()
    rows = batch.rows()
    assert rows[1]["diverged"] and rows[2]["mass"] == 25.0


def test_results_do_not_depend_on_threads_or_groups():
    """Worker threads take groups from a queue: each run's numbers are bitwise the same for
    any thread count and group size, a diverged run included (it ends its group early)."""
    loop = closed_loop(reference="line", options=ClosedLoopOptions(noise=0.05))
    sets = [{}, {"kv": 3000.0, "komega": 3000.0}, {"mass": 25.0}, {"kv": 30.0}, {"mass": 18.0}]
    runs = {
        (threads, size): simulate_batch(
            loop, sets, 2.0, 1e-3, seeds=7, trace_every=100, threads=threads, runs_per_call=size
        )
        for threads, size in ((1, 5), (1, 1), (2, 1), (2, 2), (3, 2))
    }
    first = runs[(1, 5)]
    assert first.diverged.tolist() == [False, True, False, False, False]
    for (threads, size), batch in runs.items():
        assert batch.meta["threads"] == min(threads, -(-5 // size)), (threads, size)
        np.testing.assert_array_equal(batch.diverged, first.diverged)
        assert batch.reasons == first.reasons
        for name in METRIC_NAMES:
            np.testing.assert_array_equal(batch.metrics[name], first.metrics[name], err_msg=name)
        for name, trace in first.traces.items():
            np.testing.assert_array_equal(batch.traces[name], trace, err_msg=name)


@pytest.mark.parametrize(
    "parameters, kwargs, error, match",
    [
        (np.zeros((2, 3)), {}, ModelError, f"parameters must be N x {N_P}"),
        ([{"mas": 20.0}], {}, ModelError, "did you mean 'mass'"),
        (np.full((1, N_P), np.nan), {}, ModelError, "not finite"),
        (
            [{}],
            {"trace_every": 10, "trace_signals": ("xx",)},
            ModelError,
            "unknown trace signal 'xx'; did you mean 'x'",
        ),
        ([{}], {"dt": 2.0}, ModelError, "must be smaller than the duration"),
    ],
)
def test_bad_batch_input(parameters, kwargs, error, match):
    loop = closed_loop(reference="line")
    with pytest.raises(error, match=match):
        simulate_batch(loop, parameters, kwargs.pop("duration", 1.0), **kwargs)


def _slow_groups(monkeypatch, fail_at):
    """Replace the group runner: 0.2 s per group, *fail_at* raises; returns the started groups."""
    from dmeda_ctrl.models import batch as batch_module

    started: list[list[int]] = []

    def fake_group(loop, sim, group, index, params, n_steps, settings):
        started.append(index)
        if index == fail_at:
            raise MemoryError("worker failed")
        time.sleep(0.2)
        return []

    monkeypatch.setattr(batch_module, "_run_group", fake_group)
    return started


@pytest.mark.parametrize(("fail_at", "most"), [([0], 3), ([1], 4)])
def test_a_failing_worker_stops_the_others(monkeypatch, fail_at, most):
    """An exception in one worker reaches the caller, and the other workers take no new
    group: 10 groups, the first (or the second, run by the second worker: the caller sets the
    stop before it collects the workers in order, so the busy first one stops too) fails."""
    started = _slow_groups(monkeypatch, fail_at)
    loop = closed_loop(reference="line")
    with pytest.raises(MemoryError, match="worker failed"):
        simulate_batch(loop, np.tile(loop.p0, (10, 1)), 1.0, threads=2, runs_per_call=1)
    assert fail_at in started and len(started) <= most, started


def test_an_interrupt_while_waiting_stops_the_workers(monkeypatch):
    """Ctrl-C (here raised by the wait itself) stops both workers after their current group."""
    from dmeda_ctrl.models import batch as batch_module

    started = _slow_groups(monkeypatch, fail_at=None)

    def interrupted(futures, return_when):
        raise KeyboardInterrupt

    monkeypatch.setattr(batch_module, "wait", interrupted)
    loop = closed_loop(reference="line")
    with pytest.raises(KeyboardInterrupt):
        simulate_batch(loop, np.tile(loop.p0, (10, 1)), 1.0, threads=2, runs_per_call=1)
    assert len(started) <= 4, started


#: A run of this long takes seconds (2e7 steps): a worker that did not stop mid-run shows.
_LONG_RUN = 20000.0


@pytest.mark.parametrize("threads", [1, 2])
def test_a_stop_event_ends_the_batch_within_a_chunk(threads):
    """The caller's stop event (set 0.2 s in) ends runs of seconds at once: RunStopped, no
    partial result."""
    loop = closed_loop(reference="line")
    stop = threading.Event()
    timer = threading.Timer(0.2, stop.set)
    start = time.monotonic()
    timer.start()
    try:
        with pytest.raises(RunStopped, match="stopped before its runs finished"):
            simulate_batch(loop, np.tile(loop.p0, (2, 1)), _LONG_RUN, threads=threads, stop=stop)
    finally:
        timer.cancel()
    assert time.monotonic() - start < 2.0


def test_a_failing_worker_halts_a_busy_one_mid_run_and_its_error_is_raised(monkeypatch):
    """The second worker fails 0.2 s in while the first is inside a run of seconds: the first
    stops within a chunk, and the caller gets the failure, not the first worker's RunStopped."""
    from dmeda_ctrl.models import batch as batch_module

    real = batch_module._start_runs

    def start_runs(loop, sim, group, index, params, settings):
        if index == [1]:
            time.sleep(0.2)
            raise MemoryError("worker failed")
        return real(loop, sim, group, index, params, settings)

    monkeypatch.setattr(batch_module, "_start_runs", start_runs)
    loop = closed_loop(reference="line")
    start = time.monotonic()
    with pytest.raises(MemoryError, match="worker failed"):
        simulate_batch(loop, np.tile(loop.p0, (2, 1)), _LONG_RUN, threads=2, runs_per_call=1)
    assert time.monotonic() - start < 2.0


def test_worker_threads_are_capped_at_the_groups_and_the_limit(monkeypatch):
    loop = closed_loop(reference="line")
    monkeypatch.setenv("DMEDA_MAX_WORKERS", "2")  # threads beyond the groups are not started
    assert (
        simulate_batch(loop, np.tile(loop.p0, (2, 1)), 0.1, threads=100, runs_per_call=1).meta["threads"] == 2
    )
    with pytest.raises(LimitError, match="3 worker threads needs 3 workers.*DMEDA_MAX_WORKERS"):
        simulate_batch(loop, np.tile(loop.p0, (3, 1)), 0.1, threads=3, runs_per_call=1)
    monkeypatch.setattr("os.cpu_count", lambda: 256)  # the default on a many-core machine: the limit
    assert simulate_batch(loop, np.tile(loop.p0, (4, 1)), 0.1, runs_per_call=1).meta["threads"] == 2


def test_batch_limits(monkeypatch):
    loop = closed_loop(reference="line")
    monkeypatch.setenv("DMEDA_MAX_BATCH", "2")
    with pytest.raises(LimitError, match="a batch of 3 runs needs 3 runs.*DMEDA_MAX_BATCH"):
        simulate_batch(loop, np.tile(loop.p0, (3, 1)), 1.0)

    with pytest.raises(ModelError, match="one seed per run"):
        simulate_batch(
            closed_loop(reference="line", options=ClosedLoopOptions(noise=0.1)),
            [{}, {}],
            1.0,
            seeds=[1, 2, 3],
        )


@pytest.mark.parametrize("offset, spec", [(0.3, "square"), (-0.2, "constant"), (0.0, "none")])
def test_streaming_metrics_equal_tracking_metrics(offset, spec):
    loop = closed_loop(reference="line", disturbance_spec=spec)
    res = simulate(loop, 120.0, 2e-3, initial_offset=offset)
    edges = loop.disturbance.profile.edges_until(res.t[-1])
    ref = tracking_metrics(
        res.t, res.states[:, :5], res.refs, z2=res.z2, xt=res.xt, edges=edges, commands=res.commands
    ).to_dict()
    for parts in (1, 3, 97, 4000):
        acc = MetricsAccumulator(res.t[0], edges)
        for idx in np.array_split(np.arange(res.t.size), parts):
            acc.add(
                res.t[idx],
                res.states[idx],
                res.refs[idx],
                res.errors[idx],
                res.z2[idx],
                res.xt[idx],
                res.commands[idx],
            )
        got = acc.result().to_dict()
        for name, value in ref.items():
            assert (got[name] is None) == (value is None), name
            if value is not None:
                assert _rel(got[name], value) < 1e-12 or abs(got[name] - value) < 1e-300, (parts, name)
    reported = res.metrics.to_dict()  # what simulate reports
    for name, value in ref.items():
        assert (reported[name] is None) == (value is None), name
        if value is not None:
            assert _rel(reported[name], value) < 1e-12 or abs(reported[name] - value) < 1e-300, name


def test_simulator_is_cached_by_identity_and_content(monkeypatch):
    a = closed_loop(reference="circle")
    b = closed_loop(reference="circle")  # a second object with the same content
    sim = fixed_step.fixed_step_simulator(a, 1e-3)
    assert fixed_step.fixed_step_simulator(a, 1e-3) is sim
    assert fixed_step.fixed_step_simulator(b, 1e-3) is sim
    assert fixed_step.fixed_step_simulator(a, 2e-3) is not sim
    assert fixed_step.fixed_step_simulator(a, 1e-3, delay_method="pade") is not sim

    def no_rebuild(*args, **kwargs):
        raise AssertionError("the chunk was rebuilt")

    monkeypatch.setattr(chunk_build, "build_chunk", no_rebuild)  # the mapaccum chunk
    monkeypatch.setattr(chunk_build, "record_step", no_rebuild)  # the native driver's step
    first = simulate(a, 2.0, 1e-3)
    again = simulate(b, 2.0, 1e-3)
    np.testing.assert_array_equal(first.states, again.states)
    fixed_step.clear_cache()  # a new process: found on disk by recipe, still no rebuild
    loaded = simulate(a, 2.0, 1e-3)
    np.testing.assert_array_equal(first.states, loaded.states)
    assert loaded.meta["compiled"] is True


# -- From the mutation run of models/batch.py ------------------------------------------------------
# models.batch: the batch's own rules, against single runs and the documented defaults.
#
# Written for the mutation run of ``models/batch.py`` (``.ci/mutation``): every traceable
# signal against ``simulate``'s series (also with a decimation that does not divide the chunk),
# a divergence the monitor finds in the middle of a run, the parameter and seed rules, the
# groups and threads a batch chooses, the result's rows and its metric lookup (the workers'
# stop on a failure or an interrupt is above).


@pytest.fixture(scope="module")
def line():
    return closed_loop(reference="line")


def test_every_traceable_signal_equals_the_single_run_also_with_an_odd_decimation(line):
    """Every state and output ``simulate`` reports (but the command derivatives, which the
    batch does not record), every 7th sample of a run of two chunks (the native chunk holds
    8100 steps: 7 does not divide it, so the second chunk starts at an offset).

    Written against a mutation-run survivor of models/batch.py.
    """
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
    """Written against a mutation-run survivor of models/batch.py."""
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
    MonitorOptions); without the monitor the run is not marked and its metrics are NaN.

    Written against a mutation-run survivor of models/batch.py.
    """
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
    estimation metrics skip the same edge window as the single run's.

    Written against a mutation-run survivor of models/batch.py.
    """
    square = closed_loop(reference="line", disturbance_spec="square")
    out = simulate_batch(square, [{}], 60.0, threads=1)
    ref = simulate(square, 60.0).metrics
    for name in ("disturbance_estimate_error_max", "disturbance_estimate_error_rms"):
        assert out.metrics[name][0] == pytest.approx(getattr(ref, name), rel=1e-12), name


def test_parameter_sets_as_one_mapping_a_vector_or_rows(line):
    """Written against a mutation-run survivor of models/batch.py."""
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
    """Written against a mutation-run survivor of models/batch.py."""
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
    min(2, ceil(runs / threads)); the workers are at most the groups.

    Written against a mutation-run survivor of models/batch.py.
    """
    out = simulate_batch(line, [{}] * runs, 0.05, threads=threads)
    assert (out.meta["runs_per_call"], out.meta["threads"]) == (size, workers)


def test_threads_default_to_the_cpu_count(line, monkeypatch):
    """Written against a mutation-run survivor of models/batch.py."""
    monkeypatch.setattr(batch_module.os, "cpu_count", lambda: 3)
    assert simulate_batch(line, [{}] * 12, 0.05).meta["threads"] == 3
    monkeypatch.setattr(batch_module.os, "cpu_count", lambda: None)
    assert simulate_batch(line, [{}] * 12, 0.05).meta["threads"] == 1


def test_trace_samples_are_checked_against_the_limit_before_the_run(line, monkeypatch):
    """Two runs of 1000 steps traced at every sample: 2 * (1000 + 1) = 2002 samples (each
    run alone needs 1001, within both limits).

    Written against a mutation-run survivor of models/batch.py.
    """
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
    """Written against a mutation-run survivor of models/batch.py."""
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
    """Written against a mutation-run survivor of models/batch.py."""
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
    """Written against a mutation-run survivor of models/batch.py."""
    out = simulate_batch(line, [{}], 0.25, dt=5e-4)
    assert out.traces == {} and out.trace_times is None
    assert out.meta["duration"] == pytest.approx(0.25, abs=1e-15) and out.meta["dt"] == 5e-4
    assert out.meta["runs"] == 1 and out.meta["controller"] == line.controller.name
