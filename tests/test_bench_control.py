"""Table 2 repeats as one batch equal a loop of single control runs (metrics to 1e-12)."""

from __future__ import annotations

import math

import pytest

from dmeda_ctrl.bench.control import control_repeats, control_run


@pytest.mark.parametrize(
    "scenario, column", [("noise", "dme-da"), ("delay_aware", "pso-ga-pid"), ("fig10_square", "dme-da")]
)
def test_batched_repeats_equal_single_runs(scenario, column):
    seeds, scales = [11, 12, 13], [0.85, 1.0, 1.15]
    batched = control_repeats(scenario, column, seeds, scales, quick=True)
    singles = [control_run(scenario, column, s, True, d) for s, d in zip(seeds, scales)]
    assert len(batched) == 3
    for b, s in zip(batched, singles):
        assert b["diverged"] == s["diverged"] is False
        assert b["seed"] == s["seed"] and b["disturbance_scale"] == s["disturbance_scale"]
        for key, value in b.items():
            if isinstance(value, float) and not math.isnan(value):
                assert abs(value - s[key]) <= 1e-12 * max(abs(s[key]), 1e-300), key
    if scenario == "noise":  # the scales (and noise seeds) matter
        assert len({r["steady_position_error_max"] for r in batched}) == 3


def test_diverging_repeats_are_marked_like_single_runs():
    batched = control_repeats("delay", "dme-da", [1, 2], [0.9, 1.1], quick=True)
    single = control_run("delay", "dme-da", 1, True, 0.9)
    assert single["diverged"] and all(r["diverged"] for r in batched)
    assert "diverged at t =" in batched[0]["error"] and batched[0]["error"] == single["error"]
