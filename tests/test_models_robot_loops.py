"""models.robot_loops: the robot's tracking loop with the common loop protocol.

Cross-checks: the velocity loops against an independent assembly in the test (the pose not
frozen but expressed through integrating error states; bitwise), the cut closed again against
``f``, the disturbance inputs against their meaning (an added acceleration), the parameters
against the plant alone.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.analysis.linearisation import linearise_function
from dmeda_ctrl.config import ROBOT_PARAMETER_LAYOUT, ESOGains, default_config
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.entry import LOOP_PROTOCOL, is_loop, resolve_model, robot_model_loop
from dmeda_ctrl.models.eso import eso_model
from dmeda_ctrl.models.kinematic import kinematic_model
from dmeda_ctrl.models.plant import plant_model
from dmeda_ctrl.models.robot_loops import (
    ROBOT_LOOP_OUTPUTS,
    error_rate_function,
    pose_from_errors,
    reference_vector,
    robot_loop,
    steady_state,
)
from dmeda_ctrl.models.velocity import get_velocity_controller


@pytest.fixture(scope="module")
def velocity_loop():
    return robot_loop()


@pytest.fixture(scope="module")
def full_loop():
    return robot_loop(v_ref=0.8, omega_ref=0.3, outer_loop=True)


def test_the_loop_has_the_protocol_and_named_layouts(velocity_loop, full_loop):
    """Layouts with units; parameters = the robot's with the configuration's defaults."""
    assert is_loop(velocity_loop) and all(hasattr(full_loop, a) for a in LOOP_PROTOCOL)
    assert velocity_loop.states.names == ("v", "omega", "z1_v", "z1_omega", "z2_v", "z2_omega")
    assert full_loop.states.names[:3] == ("e_x", "e_y", "e_theta") and full_loop.states.size == 9
    assert full_loop.states.group("eso").names == ("z1_v", "z1_omega", "z2_v", "z2_omega")
    assert velocity_loop.states.signal("z2_v").unit == "m/s2"
    assert velocity_loop.inputs.names == ("force_x", "force_y", "force_theta", "accel_v", "accel_omega")
    assert velocity_loop.parameters.names == ROBOT_PARAMETER_LAYOUT.names
    np.testing.assert_array_equal(velocity_loop.p0, default_config().robot.as_vector())
    assert velocity_loop.parameters.signal("mass").unit == "kg"
    assert velocity_loop.output_layout == ROBOT_LOOP_OUTPUTS
    assert velocity_loop.control_inputs == ("tau_r", "tau_l")
    assert list(velocity_loop.cut.name_in()) == ["x", "tau_p", "u", "p"]


@pytest.mark.parametrize("outer", [False, True])
def test_the_operating_point_is_the_steady_state_on_the_reference(outer):
    """f(x0, 0, p0) = 0 to rounding (1e-12) on a line and on a circle; V = (v_r, ω_r)."""
    loop = robot_loop(v_ref=0.7, omega_ref=0.2, outer_loop=outer)
    xdot = np.asarray(loop.f(loop.x0, loop.u0, loop.p0), dtype=float).ravel()
    assert np.abs(xdot).max() < 1e-12
    vel = loop.x0[loop.states.slice("velocity")]
    np.testing.assert_array_equal(vel, [0.7, 0.2])


def _integrating_error_loop(config, v_ref):
    """An independent assembly of the velocity loops on the line (parameters bound): 9 states,
    the pose expressed through error states that integrate (not frozen), constant command."""
    kin, ctrl = kinematic_model(config.kinematic), get_velocity_controller("dme-da", config)
    obs, plant = eso_model(config.eso), plant_model(config.robot)
    p, ref = ca.DM(plant.p0), reference_vector(v_ref, 0.0, 0.0)
    x, w, tau_p = ca.SX.sym("x", 9), ca.SX.sym("w", 5), ca.SX.sym("tau_p", 2)
    e, vel, z = x[0:3], x[3:5], x[5:9]
    q = pose_from_errors(e, ref)
    tau_c = ctrl.function(ca.SX(0, 1), vel, ca.vertcat(v_ref, 0.0), ca.DM.zeros(2), z, ca.DM(ctrl.p0))[0]
    xdot_plant = plant.f(ca.vertcat(q, vel), tau_p, p, w)
    edot = error_rate_function(kin.errors)(q, ref, xdot_plant[0:3])
    xdot = ca.vertcat(edot, xdot_plant[3:5], obs.f(z, vel, plant.control_acc(tau_c, p)))
    f = ca.Function("open", [x, tau_p, w], [xdot, tau_c], ["x", "tau_p", "w"], ["xdot", "tau_c"])
    return f, steady_state(plant, p, v_ref, 0.0, 0.0)


def test_the_velocity_loops_are_the_error_loop_with_the_pose_frozen(velocity_loop):
    """Bitwise: the cut's Jacobians equal the velocity/ESO block of an independently assembled
    error loop whose pose follows integrating error states (the pose rows and columns
    dropped), linearised at the operating torque."""
    open_f, (x9, macc) = _integrating_error_loop(default_config(), 0.5)
    lo = linearise_function(
        open_f,
        {"x": x9, "tau_p": np.zeros(2), "w": np.zeros(5)},
        states="x",
        inputs=("tau_p",),
        outputs="tau_c",
    )
    tau_c0 = np.asarray(velocity_loop.outputs(velocity_loop.x0, velocity_loop.u0, velocity_loop.p0))[2:]
    ln = linearise_function(
        velocity_loop.cut,
        {"x": velocity_loop.x0, "tau_p": tau_c0, "u": velocity_loop.u0, "p": velocity_loop.p0},
        states="x",
        inputs=("tau_p",),
        outputs="tau_c",
        derivative="xdot",
    )
    keep = np.arange(3, 9)
    np.testing.assert_array_equal(ln.A, np.asarray(lo.A)[np.ix_(keep, keep)])
    np.testing.assert_array_equal(ln.B, np.asarray(lo.B)[keep])
    np.testing.assert_array_equal(ln.C, np.asarray(lo.C)[:, keep])
    np.testing.assert_array_equal(velocity_loop.x0, x9[keep])
    np.testing.assert_array_equal(velocity_loop.input_matrix, macc)


def test_the_cut_closed_again_is_the_loop(full_loop):
    """cut(x, τ_c(x), u, p) = f(x, u, p) at random points (1e-12 relative)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = full_loop.x0 + 0.1 * rng.standard_normal(9)
        u = 0.1 * rng.standard_normal(5)
        p = full_loop.p0 * (1 + 0.1 * rng.standard_normal(12))
        tau_c = np.asarray(full_loop.outputs(x, u, p), dtype=float).ravel()[2:]
        closed = np.asarray(full_loop.cut(x, tau_c, u, p)[0], dtype=float).ravel()
        xdot = np.asarray(full_loop.f(x, u, p), dtype=float).ravel()
        np.testing.assert_allclose(closed, xdot, rtol=1e-12, atol=1e-12)


def test_the_inputs_are_the_plant_disturbances_and_p_changes_the_plant_only(velocity_loop):
    """accel_v adds exactly 1 m/s² to v̇; 5 N more disturbance along x changes v̇ by
    −5 N / m (heading 0) but not the commanded torque (the controller keeps its nominal model)."""
    loop = velocity_loop
    f0 = np.asarray(loop.f(loop.x0, loop.u0, loop.p0), dtype=float).ravel()
    u = loop.inputs.vector({"accel_v": 1.0})
    f1 = np.asarray(loop.f(loop.x0, u, loop.p0), dtype=float).ravel()
    assert f1[loop.states.index("v")] - f0[loop.states.index("v")] == pytest.approx(1.0, abs=1e-12)
    heavy = loop.parameters.vector({"disturbance_x": 10.0}, base=loop.p0)
    y0 = np.asarray(loop.outputs(loop.x0, loop.u0, loop.p0), dtype=float).ravel()
    y1 = np.asarray(loop.outputs(loop.x0, loop.u0, heavy), dtype=float).ravel()
    np.testing.assert_array_equal(y0, y1)
    f2 = np.asarray(loop.f(loop.x0, loop.u0, heavy), dtype=float).ravel()
    assert f2[loop.states.index("v")] == pytest.approx(-5.0 / 20.0, abs=1e-12)


def test_the_linearisation_equals_central_differences(full_loop):
    """CasADi's exact Jacobians of f against central finite differences (1e-7 relative to max |A|)."""
    from dmeda_ctrl.analysis.linearisation import finite_difference_jacobians

    point = {"x": full_loop.x0, "u": full_loop.u0, "p": full_loop.p0}
    lin = linearise_function(full_loop.f, point, states="x", inputs=("u",))
    A_fd, B_fd = finite_difference_jacobians(full_loop.f, point, states="x", inputs=("u",))
    scale = np.abs(lin.A).max()
    assert np.abs(lin.A - A_fd).max() <= 1e-7 * scale
    assert np.abs(lin.B - B_fd).max() <= 1e-7 * max(np.abs(lin.B).max(), 1.0)


def test_resolve_model_robot_sets_the_loop_and_its_point():
    """--model robot: the loop, x0/u0/p0, the cut channels and the config (with --set)."""
    ml = resolve_model("robot", parameters={"mass": 25.0})
    assert ml.is_robot and ml.loop is not None and ml.config is not None
    assert ml.control_inputs == ("tau_r", "tau_l")
    assert ml.config.robot.mass == 25.0
    assert ml.p0[ml.loop.parameters.index("mass")] == 25.0
    np.testing.assert_array_equal(ml.point()["x"], ml.loop.x0)
    assert ml.residual < 1e-12
    other = robot_model_loop(ml.config, v_ref=1.0, eso=ESOGains.paper(), outer_loop=True)
    assert other.loop.states.size == 9 and other.loop.v_ref == 1.0 and other.loop.eso == ESOGains.paper()


def test_bad_references_and_controllers_are_refused():
    with pytest.raises(ModelError, match="v_ref must be finite"):
        robot_loop(v_ref=float("nan"))
    with pytest.raises(ModelError, match="heading must be finite"):
        robot_loop(heading=float("inf"))
    with pytest.raises(ModelError, match="unknown|did you mean|valid"):
        robot_loop(controller="no-such-controller")
    assert isinstance(robot_loop().f, ca.Function)
