"""Known-answer tests of models/metrics.py on synthetic series, and its streaming accumulator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import line_run

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.io import dumps_json
from dmeda_ctrl.models import metrics
from dmeda_ctrl.models.metrics import (
    MetricsAccumulator,
    estimation_mask,
    frame_errors,
    overshoot_percent,
    position_error,
    tracking_metrics,
    wrap_angle,
)


def test_frame_errors_known_values():
    ex, ey, eth = frame_errors(0.0, 0.0, np.pi / 2, 1.0, 2.0, -np.pi + 0.1)
    # robot faces +y: the reference (1, 2) is 2 ahead and 1 to the right (e_y = −1)
    assert ex == pytest.approx(2.0) and ey == pytest.approx(-1.0)
    assert eth == pytest.approx(wrap_angle(-np.pi + 0.1 - np.pi / 2))
    assert eth == pytest.approx(np.pi / 2 + 0.1)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi) and wrap_angle(3 * np.pi) == pytest.approx(np.pi)


def test_position_error():
    e = position_error([0, 1], [0, 1], [0, 1], [3, 1], [4, 1])
    assert np.allclose(e, [5.0, 0.0])
    with pytest.raises(AnalysisError, match="x_r has 1 samples, expected 2"):
        position_error([0, 1], [0, 1], [0, 1], [3], [4, 1])


def test_constant_offset_metrics():
    t, st, rf = line_run(offset=lambda t: 0.3 + 0 * t)  # robot 0.3 m left of the path
    m = tracking_metrics(t, st, rf)
    assert m.position_error_max == pytest.approx(0.3) and m.position_error_rms == pytest.approx(0.3)
    assert m.lateral_error_max == pytest.approx(0.3) and m.longitudinal_error_max == pytest.approx(0.0)
    assert m.steady_position_error_max == pytest.approx(0.3)
    assert m.heading_error_max == 0.0 and m.velocity_error_rms == 0.0
    assert m.overshoot_percent == 0.0  # never crosses zero
    assert m.itae_position == pytest.approx(0.3 * 10.0**2 / 2, rel=1e-9)  # ∫ t·0.3 dt
    assert m.disturbance_estimate_error_max is None and m.command_velocity_error_rms is None


def test_steady_state_window():
    # error 1 m before t = 5 s, 0.1 m afterwards
    t, st, rf = line_run(offset=lambda t: np.where(t < 5.0, 1.0, 0.1))
    m = tracking_metrics(t, st, rf)
    assert m.position_error_max == pytest.approx(1.0)
    assert m.steady_position_error_max == pytest.approx(0.1)
    assert tracking_metrics(t, st, rf, settle_time=8.0).steady_position_error_rms == pytest.approx(0.1)
    assert tracking_metrics(t, st, rf, settle_time=2.0).steady_position_error_max == pytest.approx(1.0)
    # RMS with half the samples at 1 and half at 0.1 (500 of 1001 samples are < 5 s)
    assert m.position_error_rms == pytest.approx(math.sqrt((500 * 1.0 + 501 * 0.01) / 1001))


def test_overshoot_of_damped_lateral_error():
    # e_y(t) = −y (robot heading 0): y(t) = 0.5 e^{−t} cos(2t) swings past zero
    y = lambda t: 0.5 * np.exp(-t) * np.cos(2 * t)  # noqa: E731
    t, st, rf = line_run(n=20001, offset=y)
    m = tracking_metrics(t, st, rf)
    # first minimum of e^{−t} cos 2t: tan(2t) = −1/2 → t* = (π − atan(1/2))/2
    ts = (np.pi - np.arctan(0.5)) / 2
    expected = 100 * np.exp(-ts) * abs(np.cos(2 * ts))
    assert m.overshoot_percent == pytest.approx(expected, rel=1e-6)
    assert overshoot_percent([0.0, 0.1, -0.2]) == 0.0  # no initial lateral error
    assert overshoot_percent([-0.5, 0.1, 0.05]) == pytest.approx(20.0)


def test_disturbance_estimation_windows():
    t = np.linspace(0.0, 300.0, 30001)
    xt = np.where((t % 100.0) < 50.0, 10.0, -10.0)
    # estimate: wrong by 5 inside [edge, edge + 1 s), by 0.2 elsewhere, huge at start-up
    z2 = xt + 0.2
    edges = (0.0, 50.0, 100.0, 150.0, 200.0, 250.0)
    for e in edges:
        z2[(t >= e) & (t < e + 1.0)] = xt[(t >= e) & (t < e + 1.0)] + 5.0
    z2[t < 1.5] = 100.0
    t_, st, rf = line_run(n=t.size, duration=300.0)
    m = tracking_metrics(t, st, rf, z2=z2, xt=xt, edges=edges)
    assert m.disturbance_estimate_error_max == pytest.approx(0.2)
    assert m.disturbance_estimate_error_rms == pytest.approx(0.2)
    wide = tracking_metrics(t, st, rf, z2=z2, xt=xt, edges=edges, edge_window=0.5)
    assert wide.disturbance_estimate_error_max == pytest.approx(5.0)
    two = tracking_metrics(
        t, st, rf, z2=np.column_stack([z2, 0 * t + 1]), xt=np.column_stack([xt, 0 * t]), edges=edges
    )
    assert two.disturbance_estimate_error_omega_max == pytest.approx(1.0)
    keep = estimation_mask([0.0, 1.0, 2.0, 3.0, 4.0], edges=[3.0], edge_window=1.0)
    assert keep.tolist() == [False, False, True, False, True]


def test_commands_and_velocity_errors():
    t, st, rf = line_run()
    st[:, 3] = 1.2
    cmd = np.column_stack([1.0 + 0 * t, 0.5 + 0 * t])
    m = tracking_metrics(t, st, rf, commands=cmd)
    assert m.velocity_error_rms == pytest.approx(0.2)
    assert m.command_velocity_error_rms == pytest.approx(0.2)
    assert m.command_angular_velocity_error_rms == pytest.approx(0.5)


def test_to_dict_and_json_with_nonfinite():
    t, st, rf = line_run(n=11, duration=1.0)  # shorter than the settle time
    st[3, 0] = np.nan
    d = tracking_metrics(t, st, rf).to_dict()
    assert math.isnan(d["steady_position_error_max"])
    assert {
        "position_error_max",
        "position_error_rms",
        "steady_position_error_max",
        "disturbance_estimate_error_max",
        "overshoot_percent",
    } <= set(d)
    assert json.loads(dumps_json(d))["steady_position_error_max"] is None


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(states=np.zeros((5, 5))), r"states must have shape \(11, >= 5\)"),
        (dict(z2=np.zeros(11)), "give both z2 and xt"),
        (dict(settle_time=-1.0), "settle_time"),
        (dict(t=np.linspace(1, 0, 11)), "non-decreasing"),
    ],
)
def test_bad_inputs(kwargs, match):
    t, st, rf = line_run(n=11, duration=1.0)
    args = dict(t=t, states=st, refs=rf)
    args.update(kwargs)
    with pytest.raises(AnalysisError, match=match):
        tracking_metrics(**args)


# --- models/plots.py (figures are built from the same arrays as the metrics) ---------


# --- The streaming accumulator (MetricsAccumulator) --------------------------------------
# Its own rules, against direct definitions (moved here from test_models_run_metrics.py,
# written for the mutation run of models/run_metrics.py): the merging of running statistics
# (NaN and empty merges), the steady-state start at the rounding boundary (the exact boolean
# test, not searchsorted's), the estimation windows against a boolean mask, the argument
# checks, and which optional metrics a result carries.


def test_a_merge_of_no_samples_changes_nothing_and_a_nan_peak_sticks():
    """Written against a mutation-run survivor of models/run_metrics.py."""
    stat = metrics._Stat()
    stat.merge(math.nan, math.nan, 0)  # zero samples: whatever they report is not added
    assert stat.count == 0 and stat.squares == 0.0 and stat.peak == -math.inf
    assert math.isnan(stat.max()) and math.isnan(stat.rms())
    stat.merge(2.0, 8.0, 2)
    assert (stat.max(), stat.rms()) == (2.0, 2.0)
    stat.merge(math.nan, 1.0, 1)  # a NaN peak after finite ones
    assert math.isnan(stat.max())
    stat.merge(5.0, 1.0, 1)  # ... and it stays
    assert math.isnan(stat.max()) and stat.count == 4


def test_the_steady_state_starts_at_the_first_sample_the_boolean_test_accepts():
    """``t − origin >= offset`` and ``t >= origin + offset`` disagree for about a third of
    (origin, offset) pairs at the rounding boundary, in both directions: the start must be
    the boolean test's, sample for sample (5 samples 1 ulp apart around origin + offset, the
    first 2 or 1 ulp below it).

    Written against a mutation-run survivor of models/run_metrics.py.
    """
    rng = np.random.default_rng(0)
    disagreements = 0
    for _ in range(3000):
        origin, offset = float(rng.uniform(-10, 10)), float(rng.uniform(0, 10))
        c = origin + offset
        for first in (-2, -1):  # also a chunk whose first sample is 1 ulp below c
            t = c + np.arange(first, first + 5) * abs(np.spacing(c))  # increasing also for c < 0
            mask = (t - origin) >= offset
            exact = int(np.argmax(mask)) if mask.any() else t.size
            disagreements += exact != int(np.searchsorted(t, c))
            assert metrics._steady_start(t, origin, offset) == exact
    assert disagreements > 600
    t = np.array([0.0, 1.0, 2.0])
    assert metrics._steady_start(t, 0.0, 5.0) == 3  # never: no steady samples
    assert metrics._steady_start(t, 0.0, 0.0) == 0


@pytest.mark.parametrize("name", ["settle_time", "edge_window", "startup_window"])
def test_negative_windows_are_refused_and_zero_ones_accepted(name):
    """Written against a mutation-run survivor of models/run_metrics.py."""
    with pytest.raises(AnalysisError, match="settle_time, edge_window and startup_window must be >= 0"):
        MetricsAccumulator(0.0, **{name: -0.1})
    assert getattr(MetricsAccumulator(0.0, **{name: 0.0}), name) == 0.0
    assert getattr(MetricsAccumulator(0.0, **{name: 0.5}), name) == 0.5


def _signals(n: int, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "t": 0.25 + 0.01 * np.arange(n),
        "states": rng.normal(size=(n, 5)),
        "refs": rng.normal(size=(n, 5)),
        "errors": rng.normal(size=(n, 3)),
        "z2": rng.normal(size=(n, 2)),
        "xt": rng.normal(size=(n, 2)),
        "commands": rng.normal(size=(n, 2)),
    }


def test_optional_metrics_appear_only_with_their_signals():
    """Written against a mutation-run survivor of models/run_metrics.py."""
    s = _signals(50)
    bare = MetricsAccumulator(0.25)
    bare.add(s["t"], s["states"], s["refs"], s["errors"])
    r = bare.result()
    assert r.disturbance_estimate_error_max is None and r.command_velocity_error_rms is None
    full = MetricsAccumulator(0.25)
    full.add(s["t"], s["states"], s["refs"], s["errors"], s["z2"], s["xt"], s["commands"])
    r = full.result()
    assert r.disturbance_estimate_error_max is not None and r.command_velocity_error_rms is not None


@pytest.mark.parametrize("native", [False, None])
@pytest.mark.parametrize("edges", [(), (0.4,), (0.3, 0.35, 0.9), (0.31, 0.2)])
def test_estimation_windows_equal_the_boolean_mask(native, edges):
    """The estimation samples, chunk by chunk, are those outside [t0, t0 + startup) and every
    [e, e + edge_window): |z2 − x_t| max and rms against the mask built sample by sample.

    Written against a mutation-run survivor of models/run_metrics.py.
    """
    s = _signals(120, seed=2)
    acc = MetricsAccumulator(0.25, edges, edge_window=0.07, startup_window=0.1, native=native)
    for lo in range(0, 120, 17):
        part = slice(lo, lo + 17)
        acc.add(*(s[k][part] for k in ("t", "states", "refs", "errors", "z2", "xt", "commands")))
    t = s["t"]
    keep = ~((t >= 0.25) & (t < 0.35))
    for e in edges:
        keep &= ~((t >= e) & (t < e + 0.07))
    err = s["z2"][keep] - s["xt"][keep]
    r = acc.result()
    assert r.disturbance_estimate_error_max == pytest.approx(np.abs(err[:, 0]).max(), rel=1e-15)
    assert r.disturbance_estimate_error_rms == pytest.approx(math.sqrt(np.mean(err[:, 0] ** 2)), rel=1e-12)
    assert r.disturbance_estimate_error_omega_max == pytest.approx(np.abs(err[:, 1]).max(), rel=1e-15)


@pytest.mark.parametrize("native", [False, None])
def test_chunked_accumulation_equals_the_whole_series_metrics(native):
    """ITAE across chunk joins, the final error, the overshoot's swing and the steady-state
    window: the accumulator over chunks of 7 equals ``tracking_metrics`` on the whole.

    Written against a mutation-run survivor of models/run_metrics.py.
    """
    s = _signals(90, seed=3)
    x, r = s["states"], s["refs"]
    r[0, :2] = x[0, :2] + 0.4 * np.array([math.sin(x[0, 2]), -math.cos(x[0, 2])])  # e_y(t0) = −0.4
    dx, dy, th = r[:, 0] - x[:, 0], r[:, 1] - x[:, 1], x[:, 2]
    s["errors"] = np.column_stack(  # the robot-frame errors the closed loop records
        [
            np.cos(th) * dx + np.sin(th) * dy,
            -np.sin(th) * dx + np.cos(th) * dy,
            np.angle(np.exp(1j * (r[:, 2] - th))),
        ]
    )
    assert s["errors"][0, 1] == pytest.approx(-0.4)
    acc = MetricsAccumulator(0.25, settle_time=0.3, native=native)
    for lo in range(0, 90, 7):
        part = slice(lo, lo + 7)
        acc.add(*(s[k][part] for k in ("t", "states", "refs", "errors")), commands=s["commands"][part])
    got = acc.result()
    ref = tracking_metrics(s["t"], s["states"], s["refs"], settle_time=0.3, commands=s["commands"])
    for field in ("itae_position", "position_error_final", "overshoot_percent", "steady_position_error_max",
                  "steady_position_error_rms", "steady_lateral_error_max", "position_error_rms",
                  "command_velocity_error_rms", "command_angular_velocity_error_rms"):  # fmt: skip
        assert getattr(got, field) == pytest.approx(getattr(ref, field), rel=1e-12), field


def _frame_errors(s: dict) -> np.ndarray:
    x, r = s["states"], s["refs"]
    dx, dy, th = r[:, 0] - x[:, 0], r[:, 1] - x[:, 1], x[:, 2]
    return np.column_stack(
        [
            np.cos(th) * dx + np.sin(th) * dy,
            -np.sin(th) * dx + np.cos(th) * dy,
            np.angle(np.exp(1j * (r[:, 2] - th))),
        ]
    )


@pytest.mark.parametrize("native", [False, None])
def test_empty_and_one_sample_chunks_are_samples_like_any_other(native):
    """Chunks of 0 and 1 samples among longer ones change nothing (an empty chunk used to be
    skipped, and a one-sample chunk must not be).

    Written against a mutation-run survivor of models/run_metrics.py.
    """
    s = _signals(40, seed=5)
    s["errors"] = _frame_errors(s)
    whole = MetricsAccumulator(0.25, settle_time=0.1, native=native)
    whole.add(s["t"], s["states"], s["refs"], s["errors"], commands=s["commands"])
    parts = MetricsAccumulator(0.25, settle_time=0.1, native=native)
    for lo, hi in ((0, 0), (0, 1), (1, 1), (1, 2), (2, 20), (20, 21), (21, 40), (40, 40)):
        part = slice(lo, hi)
        parts.add(*(s[k][part] for k in ("t", "states", "refs", "errors")), commands=s["commands"][part])
    a, b = whole.result(), parts.result()
    for field, value in vars(a).items():
        if value is None:
            assert getattr(b, field) is None, field
        else:
            assert getattr(b, field) == pytest.approx(value, rel=1e-12, nan_ok=True), field


def test_an_estimate_without_its_true_value_gives_no_estimation_metrics():
    """Written against a mutation-run survivor of models/run_metrics.py."""
    s = _signals(30)
    acc = MetricsAccumulator(0.25)
    acc.add(s["t"], s["states"], s["refs"], s["errors"], s["z2"], None)
    assert acc.result().disturbance_estimate_error_max is None


def test_no_steady_samples_give_nan_steady_metrics_as_the_whole_series_does():
    """Written against a mutation-run survivor of models/run_metrics.py."""
    s = _signals(20, seed=6)
    s["errors"] = _frame_errors(s)
    acc = MetricsAccumulator(0.25, settle_time=5.0)
    acc.add(s["t"], s["states"], s["refs"], s["errors"])
    got, ref = acc.result(), tracking_metrics(s["t"], s["states"], s["refs"], settle_time=5.0)
    for field in ("steady_lateral_error_max", "steady_position_error_max", "steady_position_error_rms"):
        assert math.isnan(getattr(got, field)) and math.isnan(getattr(ref, field)), field


@pytest.mark.parametrize("e0", [-0.25, 0.25])
def test_an_initial_error_equal_to_the_tolerance_defines_no_overshoot(e0):
    """The overshoot needs |e_y(t0)| strictly above ``lateral_tolerance``, as in
    ``tracking_metrics``: at exactly the tolerance it is 0.

    Written against a mutation-run survivor of models/run_metrics.py.
    """
    s = _signals(10, seed=7)
    x, r = s["states"], s["refs"]
    x[:, 2] = 0.0  # heading 0: e_y is the y difference
    r[:, 1] = x[:, 1] + np.linspace(e0, -3 * e0, 10)  # crosses zero: a large swing
    s["errors"] = _frame_errors(s)
    assert s["errors"][0, 1] == e0
    acc = MetricsAccumulator(0.25, lateral_tolerance=0.25)
    acc.add(s["t"], s["states"], s["refs"], s["errors"])
    ref = tracking_metrics(s["t"], s["states"], s["refs"], lateral_tolerance=0.25)
    assert acc.result().overshoot_percent == ref.overshoot_percent == 0.0
    acc = MetricsAccumulator(0.25, lateral_tolerance=0.2)
    acc.add(s["t"], s["states"], s["refs"], s["errors"])
    assert acc.result().overshoot_percent == pytest.approx(300.0)  # swing 3·|e0| past zero


def test_a_zero_tolerance_and_a_zero_initial_error_define_no_overshoot():
    """``lateral_tolerance = 0`` is allowed; e_y(t0) = 0 is then not above it (no 0/0).

    Written against a mutation-run survivor of models/run_metrics.py.
    """
    s = _signals(10, seed=8)
    x, r = s["states"], s["refs"]
    x[:, 2] = 0.0
    r[:, 1] = x[:, 1] + np.linspace(0.0, 0.3, 10)
    s["errors"] = _frame_errors(s)
    assert s["errors"][0, 1] == 0.0
    acc = MetricsAccumulator(0.25, lateral_tolerance=0.0)
    acc.add(s["t"], s["states"], s["refs"], s["errors"])
    ref = tracking_metrics(s["t"], s["states"], s["refs"], lateral_tolerance=0.0)
    assert acc.result().overshoot_percent == ref.overshoot_percent == 0.0


@pytest.mark.parametrize("tolerance", [-1e-6, math.nan])
def test_a_negative_or_nan_tolerance_is_refused_by_both_paths(tolerance):
    """Written against a mutation-run survivor of models/run_metrics.py."""
    s = _signals(5)
    with pytest.raises(AnalysisError, match="lateral_tolerance must be >= 0, got"):
        MetricsAccumulator(0.25, lateral_tolerance=tolerance)
    with pytest.raises(AnalysisError, match="lateral_tolerance must be >= 0, got"):
        tracking_metrics(s["t"], s["states"], s["refs"], lateral_tolerance=tolerance)


@pytest.mark.parametrize("name", ["settle_time", "edge_window", "startup_window"])
def test_a_nan_window_is_refused_by_both_paths(name):
    """Written against a mutation-run survivor of models/run_metrics.py."""
    s = _signals(5)
    with pytest.raises(AnalysisError, match="must be >= 0"):
        MetricsAccumulator(0.25, **{name: math.nan})
    with pytest.raises(AnalysisError, match="must be >= 0"):
        tracking_metrics(s["t"], s["states"], s["refs"], s["z2"], s["xt"], **{name: math.nan})


def test_a_result_needs_a_sample():
    """Written against a mutation-run survivor of models/run_metrics.py."""
    with pytest.raises(AnalysisError, match="tracking metrics need at least one sample"):
        MetricsAccumulator(0.0).result()
    s = _signals(1)
    acc = MetricsAccumulator(0.25)
    acc.add(s["t"], s["states"], s["refs"], s["errors"])
    assert acc.result().position_error_max == pytest.approx(math.hypot(*s["errors"][0, :2]))


@pytest.mark.parametrize(("native", "used"), [(True, True), (None, True), (False, False)])
def test_the_native_option_decides_who_reduces_the_chunks(monkeypatch, native, used):
    """Written against a mutation-run survivor of models/run_metrics.py."""
    if metrics.sums_kernel() is None:
        pytest.skip("no C compiler")
    calls = []
    real = metrics.native_sums
    monkeypatch.setattr(metrics, "native_sums", lambda *a: calls.append(1) or real(*a))
    s = _signals(12)
    acc = MetricsAccumulator(0.25, native=native)
    acc.add(s["t"], s["states"], s["refs"], s["errors"])
    assert bool(calls) is used


@pytest.mark.parametrize(
    ("old", "name", "new"),
    [
        ("run_metrics", "MetricsAccumulator", "metrics"),
        ("chunk_sums", "SUMS", "_chunk_sums"),
        ("chunk_sums", "numpy_sums", "_chunk_sums"),
        ("chunk_sums", "native_sums", "_chunk_sums"),
        ("chunk_sums", "sums_kernel", "_chunk_sums"),
    ],
)
def test_moved_names_keep_their_old_import_path_for_a_release(old, name, new):
    import importlib

    old_module = importlib.import_module(f"dmeda_ctrl.models.{old}")
    new_module = importlib.import_module(f"dmeda_ctrl.models.{new}")
    with pytest.warns(
        DeprecationWarning, match=rf"models\.{old}\.{name} moved to dmeda_ctrl\.models\.{new}\.{name}"
    ):
        assert getattr(old_module, name) is getattr(new_module, name)
    assert name not in old_module.__all__ and name in new_module.__all__
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        old_module.nothing  # noqa: B018
