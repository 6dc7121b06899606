"""dmeda_ctrl.fmu.robot: the robot's model specs (plant, closed loop, controller) against the
symbolic closed loop they are cut from — the controller spec closed on the plant spec is
the closed loop's right-hand side again (1e-12)."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.robot import closed_loop_spec, controller_spec, plant_spec
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop


def _point(loop, seed: int):
    rng = np.random.default_rng(seed)
    x = loop.x0(0.3) + rng.uniform(-0.2, 0.2, loop.n_states)
    return x, 1.7, loop.p0 * rng.uniform(0.9, 1.1, loop.p0.size)


def _call(spec, t, x, u, p):
    xdot, y = spec.function(t, x, u, p)
    return np.asarray(xdot).ravel(), np.asarray(y).ravel()


@pytest.mark.parametrize("seed", [0, 1])
def test_the_closed_loop_spec_is_the_loops_right_hand_side_and_outputs(seed):
    loop = closed_loop(reference="circle", disturbance_spec="square")
    spec = closed_loop_spec(loop)
    assert [v.name for v in spec.states] == list(loop.states.names) and spec.inputs == ()
    x, t, p = _point(loop, seed)
    xdot, y = _call(spec, t, x, [], p)
    np.testing.assert_allclose(xdot, np.asarray(loop.f(x, t, p)).ravel(), rtol=1e-12, atol=1e-12)
    out = dict(zip([v.name for v in spec.outputs], y))
    assert out["position_error"] == pytest.approx(np.hypot(out["x_r"] - x[0], out["y_r"] - x[1]), rel=1e-12)
    assert out["disturbance_estimate_error_v"] == pytest.approx(out["z2_v_est"] - out["xt_v"], abs=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_controller_closed_on_the_plant_is_the_closed_loop(seed):
    """Plant spec driven by the controller spec's commanded torques (no disturbance) and the
    controller's own state rate, stacked, equal loop.f on the same state (1e-12)."""
    loop = closed_loop(reference="circle")
    plant, ctrl = plant_spec(), controller_spec(loop)
    assert [v.name for v in ctrl.inputs] == [v.name for v in plant.states]
    x, t, p = _point(loop, seed)
    n = len(plant.states)
    groups = loop.parameters.groups
    gains = np.concatenate([p[slice(*groups[g])] for g in ("kinematic", "eso", "controller")])
    xc_dot, y = _call(ctrl, t, x[n:], x[:n], gains)
    tau = y[:2]
    xp_dot, _ = _call(plant, t, x[:n], np.concatenate([tau, np.zeros(5)]), p[slice(*groups["plant"])])
    np.testing.assert_allclose(
        np.concatenate([xp_dot, xc_dot]), np.asarray(loop.f(x, t, p)).ravel(), rtol=1e-12, atol=1e-12
    )


def test_a_delayed_loop_has_no_controller_fmu():
    delayed = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.01))
    with pytest.raises(FMUInputError, match="the controller FMU has no actuation-delay model"):
        controller_spec(delayed)
    assert [v.start for v in plant_spec(initial_state=(1.0, 2.0, 0.5, 0.0, 0.0)).states][:3] == [
        1.0,
        2.0,
        0.5,
    ]
