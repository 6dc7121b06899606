"""``simulate_loop_batch``: one ``simulate_loop`` run per parameter set of a ``--model`` loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.loop_batch import LOOP_METRIC_NAMES, simulate_loop_batch
from dmeda_ctrl.models.loop_run import InputDisturbance, simulate_loop
from dmeda_ctrl.models.user_model import ControllerSpec

PLANTS = str(Path(__file__).parent / "fixtures" / "models" / "plants.py")
MSD = ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0)


def test_each_run_equals_the_loop_resolved_with_its_parameters():
    """Run i of the batch (the nominal loop with row i as its parameter vector) equals the
    loop resolved with those values by ``--set`` (an independent path through resolve_model;
    the operating point, the origin at rest, does not depend on them): 1e-12 relative."""
    ml = resolve_model(f"{PLANTS}:msd", controller=MSD)
    dist = InputDisturbance.parse("F:step:0.3")
    rows = np.array([[1.0, 0.4, 2.0], [1.3, 0.2, 3.5], [0.8, 0.9, 1.0]])
    b = simulate_loop_batch(ml, rows, 1.5, 0.01, setpoint=0.5, disturbance=dist)
    assert len(b) == 3 and b.parameter_names == ("m", "c", "k") and not b.diverged.any()
    assert tuple(b.metrics) == LOOP_METRIC_NAMES
    for i, (m, c, k) in enumerate(rows):
        alone = resolve_model(f"{PLANTS}:msd", controller=MSD, parameters={"m": m, "c": c, "k": k})
        ref = simulate_loop(alone, 1.5, 0.01, setpoint=0.5, disturbance=dist).metrics.to_dict()
        for name in LOOP_METRIC_NAMES:
            if ref[name] is None:
                assert np.isnan(b.metrics[name][i]), name
            else:
                assert b.metrics[name][i] == pytest.approx(ref[name], rel=1e-12, abs=1e-15), name
    assert b.metrics["iae"][0] != b.metrics["iae"][1]  # the parameters reach the simulated plant


def test_the_mapped_batch_is_bitwise_single_runs_whatever_the_grouping(monkeypatch):
    """9 runs (groups of 8 and 1, then of 2) give bitwise the metrics of simulate_loop on the
    loop with each row as its parameter vector."""
    import dataclasses

    from dmeda_ctrl.models import loop_batch

    ml = resolve_model(f"{PLANTS}:msd", controller=MSD)
    rows = np.column_stack([np.linspace(0.7, 1.5, 9), np.full(9, 0.4), np.linspace(1.0, 3.0, 9)])
    dist = InputDisturbance.parse("F:sine:0.2:0.5")
    b8 = simulate_loop_batch(ml, rows, 1.0, 0.01, setpoint=0.3, disturbance=dist)
    monkeypatch.setattr(loop_batch, "RUNS_PER_CALL", 2)
    b2 = simulate_loop_batch(ml, rows, 1.0, 0.01, setpoint=0.3, disturbance=dist)
    for i, row in enumerate(rows):
        one = simulate_loop(dataclasses.replace(ml, p0=row), 1.0, 0.01, setpoint=0.3, disturbance=dist)
        for name, value in one.metrics.to_dict().items():
            if name in LOOP_METRIC_NAMES:
                want = np.nan if value is None else value
                assert np.array_equal(
                    [b8.metrics[name][i], b2.metrics[name][i]], [want, want], equal_nan=True
                )


def test_a_diverged_run_is_marked_and_the_others_go_on():
    """m = 1e-4 makes the damping pole c/m = 4000 rad/s: far outside RK4's stability region
    at dt = 0.01 s — that run is diverged (its reason and time, metrics NaN), the next is not."""
    ml = resolve_model(f"{PLANTS}:msd", controller=MSD)
    b = simulate_loop_batch(ml, [[1e-4, 0.4, 2.0], [1.0, 0.4, 2.0]], 1.0, 0.01, setpoint=0.5)
    assert b.diverged.tolist() == [True, False]
    assert b.reasons[0] and b.reasons[1] is None and np.isfinite(b.diverged_at[0])
    assert all(np.isnan(b.metrics[k][0]) for k in LOOP_METRIC_NAMES)
    assert np.isfinite(b.metrics["iae"][1])


def test_bad_input_is_refused():
    ml = resolve_model(f"{PLANTS}:msd", controller=MSD)
    with pytest.raises(ModelError, match=r"N x 3 \(m, c, k\)"):
        simulate_loop_batch(ml, [[1.0, 2.0]], 1.0, 0.01)
    with pytest.raises(ModelError, match="the robot has simulate_batch"):
        simulate_loop_batch(resolve_model("robot"), [[1.0]], 1.0, 0.01)


def test_a_sampled_batch_run_is_simulate_sampled_loop_with_its_parameters_bitwise():
    """With ``period`` run i is :func:`simulate_sampled_loop` of the loop resolved with row i
    (the discrete controller's nominal design does not depend on m, c, k here: b0, w_c given):
    every metric bitwise equal (tolerance 0); a divergent row is marked, the others go on."""
    from dmeda_ctrl.models.sampled_loop import simulate_sampled_loop

    ml = resolve_model(f"{PLANTS}:msd", controller=MSD)
    dist = InputDisturbance.parse("F:step:0.3")
    rows = np.array([[1.0, 0.4, 2.0], [1.3, 0.2, 3.5], [1e-4, 0.9, 1.0]])  # m = 1e-4: c/m beyond RK4
    kw = {"method": "zoh", "form": "current", "delay_samples": 1}
    b = simulate_loop_batch(ml, rows, 1.0, 0.01, setpoint=0.5, disturbance=dist, period=0.02, **kw)
    assert b.diverged.tolist() == [False, False, True] and "RK4 is unstable" in str(b.reasons[2])
    assert b.meta["period"] == 0.02 and b.meta["form"] == "current"
    for i, (m, c, k) in enumerate(rows[:2]):
        alone = resolve_model(f"{PLANTS}:msd", controller=MSD, parameters={"m": m, "c": c, "k": k})
        run = simulate_sampled_loop(alone, 1.0, 0.01, 0.02, setpoint=0.5, disturbance=dist, **kw)
        ref = run.metrics.to_dict()
        for name in LOOP_METRIC_NAMES:
            if ref[name] is None:
                assert np.isnan(b.metrics[name][i]), name
            else:
                assert b.metrics[name][i] == ref[name], name
    with pytest.raises(ModelError, match="must divide --period"):
        simulate_loop_batch(ml, rows, 1.0, 0.01, period=0.015)
