"""A robustness study's result (analysis/robustness_result.py): its summary."""

from __future__ import annotations

import pytest

from dmeda_ctrl.analysis.robustness import (
    LoopSpec,
    robustness_study,
)


def test_summary_lists_diverged_runs_with_their_parameters():
    res = robustness_study(
        LoopSpec(reference="line"), ["kv=loguniform(10,10000)"], runs=16, duration=1.0, seed=2
    )
    s = res.summary()
    kv = res.batch.parameters[:, res.batch.parameter_names.index("kv")]
    # the velocity-loop pole −kv leaves the RK4 region (−2.785/dt) near kv = 2785 at dt = 1 ms
    assert res.batch.diverged[kv > 3000].all() and not res.batch.diverged[kv < 2500].any()
    assert s["diverged"] == int(res.batch.diverged.sum()) > 0
    for d in s["diverged_runs"]:
        assert d["parameters"]["kv"] > 2500 and "diverged at t =" in d["reason"]
    m = s["metrics"]["position_error_max"]
    assert m["n"] == 16 - s["diverged"] and m["p50"] <= m["p95"] <= m["max"]
    assert s["diverged_share"] == pytest.approx(s["diverged"] / 16)
