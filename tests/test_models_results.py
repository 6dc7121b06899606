"""models/results.py: a run's result assembled from its states alone (CVODES, the master's
path) equals the fixed-step simulator's own record, output by output and metric by metric;
a result's outputs (its arrays, ``to_dict``, ``save_csv``, ``plot``, ``state``)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.results import assemble_result, run_metrics
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop


@pytest.mark.parametrize(("reference", "disturbance"), [("circle", "constant"), ("line", "square")])
def test_assembled_outputs_equal_the_recorded_ones(reference, disturbance):
    """Two paths: the compiled simulator records its outputs while stepping; assemble_result
    evaluates the loop's output Function at the recorded states afterwards (1e-12)."""
    loop = closed_loop(reference=reference, disturbance_spec=disturbance)
    recorded = simulate(loop, 3.0, dt=2e-3, initial_offset=0.2)
    assembled = assemble_result(loop, recorded.t, recorded.states, loop.p0, {"path": "assembled"})
    assert assembled.meta == {"path": "assembled"} and assembled.state_names == recorded.state_names
    for name in ("refs", "commands", "torques", "torque_commands", "z2", "xt", "errors"):
        np.testing.assert_allclose(getattr(assembled, name), getattr(recorded, name), rtol=1e-12, atol=1e-12)
    got, want = dataclasses.asdict(assembled.metrics), dataclasses.asdict(recorded.metrics)
    assert got.keys() == want.keys()
    for key, value in want.items():
        assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12, nan_ok=True), key


def test_given_torques_replace_the_loops_own():
    """A co-simulation master's zero-order-held torques are reported as applied and commanded."""
    loop = closed_loop(reference="line")
    run = simulate(loop, 0.5, dt=5e-3)
    held = np.full((run.t.size, 2), 0.25)
    res = assemble_result(loop, run.t, run.states, loop.p0, {}, torques=held)
    assert res.torques is held and res.torque_commands is held
    np.testing.assert_allclose(res.errors, run.errors, rtol=1e-12, atol=1e-12)


def test_run_metrics_of_a_perfect_track_are_zero():
    """On the reference itself (errors zero) the position errors and the ITAE are 0."""
    loop = closed_loop(reference="line")
    run = simulate(loop, 1.0, dt=5e-3)
    n = run.t.size
    signals = {
        "ref": run.refs,
        "e": np.zeros_like(run.errors),
        "z2": run.z2,
        "xt": run.xt,
        "vc": run.commands,
    }
    m = run_metrics(loop, run.t, run.states, signals)
    assert m.position_error_max == 0.0 and m.itae_position == 0.0 and n == 201


def test_result_outputs_csv_plot_dict(tmp_path):
    loop = closed_loop(reference="circle")
    res = simulate(loop, 3.0, dt=1e-3, initial_offset=0.1)
    assert res.t[0] == 0.0 and res.t[-1] == pytest.approx(3.0) and res.states.shape == (3001, 9)
    assert res.refs.shape == (3001, 7) and res.z2.shape == res.xt.shape == (3001, 2)
    np.testing.assert_allclose(res.position_error, np.hypot(res.errors[:, 0], res.errors[:, 1]), atol=1e-12)
    d = res.to_dict()
    for key in (
        "position_error_max",
        "position_error_rms",
        "steady_position_error_max",
        "disturbance_estimate_error_max",
        "overshoot_percent",
    ):
        assert key in d
    json.dumps(d["meta"])
    csv = res.save_csv(tmp_path / "run.csv", every=10)
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "x", "y"] and "z2_v_est" in header and "xt_v" in header
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (301, len(header))
    res.plot(tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 10_000
    with pytest.raises(ModelError, match="unknown state 'vv'"):
        res.state("vv")
