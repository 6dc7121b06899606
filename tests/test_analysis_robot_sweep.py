"""The robot's sweep recipe (analysis/robot_sweep.py, LoopSpec): a reference file's window, the
sampled robot at --period."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dmeda_ctrl.analysis.robustness import (
    LoopSpec,
    robustness_study,
)
from dmeda_ctrl.errors import ConfigError


def test_a_sweep_on_a_long_reference_file_builds_only_its_window(tmp_path):
    """The sweep's spec carries the runs' span: a 1 s study on a 100 s file interpolates the
    window of 1 s plus the margin (2.1 s: 211 samples at 10 ms), and refuses longer runs."""
    from dmeda_ctrl.reference_table import ReferenceTable

    t = np.arange(10_001) * 1e-2
    ReferenceTable(t, 0.5 * t, 0 * t, 0 * t, 0.5 + 0 * t, 0 * t).save(tmp_path / "line.json")
    spec = LoopSpec(reference=str(tmp_path / "line.json"), reference_span=1.0)
    assert spec.build().reference.table.t.size == 211
    assert LoopSpec(reference=str(tmp_path / "line.json")).build().reference.table.t.size == 10_001
    res = robustness_study(spec, ["mass=uniform(18,22)"], runs=2, duration=1.0)
    assert not res.batch.diverged.any()
    with pytest.raises(ConfigError, match="runs of 2 s exceed the loop's reference_span of 1 s"):
        robustness_study(spec, ["mass=uniform(18,22)"], runs=2, duration=2.0)


# --------------------------------------------------------------------------- the robot at --period
def test_a_sampled_robot_run_at_the_nominal_parameters_is_track_period_bitwise(cli):
    """``LoopSpec(period=…)``: run 0 (the nominal parameter vector) equals ``dmeda track
    --period`` (its own loop, controller and run, built by the command) in every metric, bit for
    bit; run 1 (another mass) differs, and equals the sampled run of the loop with that vector
    (:func:`simulate_sampled_robot` with ``p``) bitwise."""
    from dmeda_ctrl.models.batch import METRIC_NAMES
    from dmeda_ctrl.models.sampled_robot import sampled_robot_result, simulate_sampled_robot

    spec = LoopSpec(reference="line", period=4e-3, method="tustin", form="current", delay_samples=1)
    loop = spec.build()
    p = np.tile(loop.p0, (2, 1))
    p[1, loop.parameters.index("mass")] = 17.5
    settings = {"duration": 1.0, "dt": 1e-3, "initial_offset": 0.0, "threads": 1}
    b = spec.run_batch(p, settings)
    assert not b.diverged.any() and b.meta["period"] == 4e-3
    sampled = ["--period", "0.004", "--method", "tustin", "--form", "current", "--delay-samples", "1"]
    proc = cli("track", "--reference", "line", "--duration", "1", "--dt", "0.001", *sampled, "--json")
    assert proc.returncode == 0, proc.stderr
    track = json.loads(proc.stdout)
    for name in METRIC_NAMES:
        if track.get(name) is None:
            assert math.isnan(b.metrics[name][0]), name
        else:
            assert b.metrics[name][0] == track[name], name
    ctrl = spec.discrete_controller()
    run = simulate_sampled_robot(loop, ctrl, 1.0, substeps=4, x0=loop.x0(), p=p[1])
    alone = sampled_robot_result(loop, ctrl, run, {}, p=p[1]).metrics.to_dict()
    assert b.metrics["position_error_rms"][1] == alone["position_error_rms"]
    assert b.metrics["position_error_rms"][1] != b.metrics["position_error_rms"][0]


def test_a_sampled_robot_study_refuses_what_the_discrete_controller_does_not_model():
    from dmeda_ctrl.errors import ModelError
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions

    spec = LoopSpec(reference="line", period=4e-3)
    with pytest.raises(ModelError, match="kv: the discrete controller keeps the design"):
        spec.check_runs(1.0, 1e-3, ["mass", "kv"])
    with pytest.raises(ModelError, match="must divide --period"):
        spec.check_runs(1.0, 3e-3)
    loop = spec.build()
    p = np.tile(loop.p0, (1, 1))
    p[0, loop.parameters.index("kv")] *= 2
    with pytest.raises(ModelError, match="only the plant's parameters can vary"):
        spec.run_batch(p, {"duration": 0.1, "dt": 1e-3, "initial_offset": 0.0, "threads": 1})
    noisy = LoopSpec(reference="line", period=4e-3, options=ClosedLoopOptions(noise=0.1))
    with pytest.raises(ModelError, match="--noise is not an option of --period"):
        noisy.check_runs(1.0, 1e-3)
    with pytest.raises(ModelError, match="--controller aco-nn is not an option of --period"):
        LoopSpec(reference="line", controller="aco-nn", period=4e-3).check_runs(1.0, 1e-3)
