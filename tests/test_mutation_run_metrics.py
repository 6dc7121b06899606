"""models.run_metrics: the streaming accumulator's own rules, against direct definitions.

Written for the mutation run of ``models/run_metrics.py`` (``.ci/mutation``): the merging of
running statistics (NaN and empty merges), the steady-state start at the rounding boundary
(the exact boolean test, not ``searchsorted``'s), the estimation windows against a boolean
mask, the argument checks, and which optional metrics a result carries.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models import run_metrics
from dmeda_ctrl.models.metrics import tracking_metrics
from dmeda_ctrl.models.run_metrics import MetricsAccumulator


def test_a_merge_of_no_samples_changes_nothing_and_a_nan_peak_sticks():
    stat = run_metrics._Stat()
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
    """``t − origin >= offset`` and ``t >= origin + offset`` disagree for about a quarter of
    (origin, offset) pairs at the rounding boundary, in both directions: the start must be
    the boolean test's, sample for sample (5 samples 1 ulp apart around origin + offset)."""
    rng = np.random.default_rng(0)
    disagreements = 0
    for _ in range(3000):
        origin, offset = float(rng.uniform(-10, 10)), float(rng.uniform(0, 10))
        c = origin + offset
        t = c + np.arange(-2, 3) * np.spacing(c)
        mask = (t - origin) >= offset
        exact = int(np.argmax(mask)) if mask.any() else t.size
        disagreements += exact != int(np.searchsorted(t, c))
        assert run_metrics._steady_start(t, origin, offset) == exact
    assert disagreements > 300
    t = np.array([0.0, 1.0, 2.0])
    assert run_metrics._steady_start(t, 0.0, 5.0) == 3  # never: no steady samples
    assert run_metrics._steady_start(t, 0.0, 0.0) == 0


@pytest.mark.parametrize("name", ["settle_time", "edge_window", "startup_window"])
def test_negative_windows_are_refused_and_zero_ones_accepted(name):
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
    [e, e + edge_window): |z2 − x_t| max and rms against the mask built sample by sample."""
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
    window: the accumulator over chunks of 7 equals ``tracking_metrics`` on the whole."""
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
