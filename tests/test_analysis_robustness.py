"""Robustness study (analysis/robustness.py): bounded memory over a 1000-run sweep, the
worst-case search, the split modules' names re-exported.  The designs, tasks, result, report
and the robot's recipe are tested in test_analysis_robustness_design.py, _tasks, _result,
_report and test_analysis_robot_sweep.py."""

from __future__ import annotations

import json
import math
import tracemalloc

import pytest
from conftest import ROBUSTNESS_SPECS as SPECS

from dmeda_ctrl.analysis.robustness import (
    LoopSpec,
    parse_distributions,
    robustness_study,
    worst_case_search,
)
from dmeda_ctrl.errors import ConfigError


def test_a_1000_run_sweep_keeps_memory_bounded():
    spec = LoopSpec(reference="line")
    spec.build()
    robustness_study(spec, SPECS[:1], runs=2, duration=0.5, seed=0)  # compile outside the measurement
    tracemalloc.start()
    res = robustness_study(spec, SPECS[:1], runs=1000, duration=0.5, seed=0, task_runs=100)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    every_sample = 1000 * 501 * (9 + 7 + 2 + 2 + 2 + 3) * 8  # all samples of all runs: 100 MB
    assert len(res.batch) == 1000 and not res.batch.diverged.any()
    assert peak < 30e6 < every_sample  # buffers of one group of runs, metrics per run
    assert res.batch.traces == {}  # no traces unless asked
    summary = res.summary()
    json.dumps(summary)
    assert summary["runs"] == 1000 and summary["metrics"]["position_error_max"]["n"] == 1000


def test_worst_case_search_finds_the_largest_disturbance():
    """The position error grows with the disturbance: the worst case sits at the box's top."""
    spec = LoopSpec(reference="line")
    dists = parse_distributions(["disturbance_x=scale(0.2,3.0)"])
    worst = worst_case_search(spec, dists, "position_error_max", evaluations=24, duration=2.0, seed=1)
    nominal = spec.build().p0[spec.build().parameters.index("disturbance_x")]
    sweep = robustness_study(spec, ["disturbance_x=scale(0.2,3.0)"], runs=8, duration=2.0, seed=3)
    assert not worst.diverged and math.isfinite(worst.value)
    assert worst.value >= sweep.batch.metric("position_error_max").max() * 0.98
    assert worst.parameters["disturbance_x"] > 0.8 * 3.0 * nominal
    with pytest.raises(ConfigError, match="unknown metric 'position_eror_max'; did you mean"):
        worst_case_search(spec, dists, "position_eror_max", evaluations=2, duration=1.0)


def test_the_split_modules_names_are_re_exported_by_robustness():
    """analysis/robustness.py was split (design, result, the robot's recipe): every old import
    name is the same object."""
    from dmeda_ctrl.analysis import robot_sweep, robustness, robustness_design, robustness_result

    for module, names in (
        (
            robustness_design,
            ("SAMPLINGS", "check_metric", "parameter_bounds", "parse_distributions", "sample_parameters"),
        ),
        (robustness_result, ("RobustnessResult", "WorstCase")),
        (robot_sweep, ("LoopSpec",)),
    ):
        for name in names:
            assert getattr(robustness, name) is getattr(module, name), name
            assert name in robustness.__all__, name
