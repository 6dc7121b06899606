"""models/loop_run.py: any loop's set-point step and input disturbance, against scipy solve_ivp."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.layouts import layout
from dmeda_ctrl.models.adrc import adrc_controller
from dmeda_ctrl.models.entry import ModelLoop
from dmeda_ctrl.models.loop_run import InputDisturbance, simulate_loop

M, C, K = 2.0, 0.8, 3.0
W_C, W_O = 3.0, 15.0
B0 = 0.8 / M  # a 20 % error in the nominal input gain: the ESO makes up for it


def _msd(b0: float = B0) -> ModelLoop:
    """A mass-spring-damper (force F, a second input 'load') closed by ADRC on pos."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 3)
    m, c, k = p[0], p[1], p[2]
    ode = ca.Function(
        "msd",
        [x, u, p],
        [ca.vertcat(x[1], (u[0] + u[1] - c * x[1] - k * x[0]) / m)],
        ["x", "u", "p"],
        ["xdot"],
    )
    loop = adrc_controller(
        ode,
        "pos",
        b0,
        W_C,
        W_O,
        control_input="F",
        states=layout("x", [("pos", "m"), ("vel", "m/s")]),
        inputs=layout("u", [("F", "N"), ("load", "N")]),
        parameters=layout("p", [("m", "kg", "", M), ("c", "N.s/m", "", C), ("k", "N/m", "", K)]),
    )
    p0 = loop.parameters.defaults
    x0 = loop.x0(np.zeros(2), p0)
    return ModelLoop(name="msd", loop=loop, x0=x0, u0=np.zeros(2), p0=p0)


def _by_hand(t_end: float, r: float, d_force, d_load, b0: float = B0):
    """The same closed loop written out in NumPy (plant + 3rd-order linear ESO + ADRC law)."""
    beta = (3 * W_O, 3 * W_O**2, W_O**3)
    k1, k2 = W_C**2, 2 * W_C

    def command(s):
        return (k1 * (r - s[2]) - k2 * s[3] - s[4]) / b0

    def rate(t, s):
        pos, vel, z1, z2, z3 = s
        u_c = command(s)
        e = z1 - pos
        force = u_c + d_force(t)  # the disturbance enters the plant; the ESO sees u_c
        acc = (force + d_load(t) - C * vel - K * pos) / M
        return [vel, acc, z2 - beta[0] * e, z3 - beta[1] * e + b0 * u_c, -beta[2] * e]

    times = np.linspace(0.0, t_end, int(round(t_end / 1e-3)) + 1)
    sol = solve_ivp(rate, (0.0, t_end), np.zeros(5), method="DOP853", t_eval=times, rtol=1e-11, atol=1e-12)
    assert sol.success
    states = sol.y.T
    u_c = np.array([command(s) for s in states])
    f_true = (u_c + d_force(times) + d_load(times) - C * states[:, 1] - K * states[:, 0]) / M - b0 * u_c
    return times, states, u_c, states[:, 4] - f_true


@pytest.mark.parametrize(
    "spec, d_force, d_load",
    [
        ("F:sine:0.5:2", lambda t: 0.5 * np.sin(np.pi * np.asarray(t)), lambda t: 0.0 * np.asarray(t)),
        ("load:step:0.3", lambda t: 0.0 * np.asarray(t), lambda t: 0.3 + 0.0 * np.asarray(t)),
    ],
)
def test_simulation_matches_solve_ivp_on_the_hand_written_loop(spec, d_force, d_load):
    """RK4 at dt = 1 ms against DOP853 (rtol 1e-11): states to 1e-7 (measured 1.5e-9), signals to 1e-6.

    The control-input disturbance enters the plant only (the ESO is fed the command): the
    hand-written loop does so (an ESO fed u_c + d instead differs by 0.18 in the states).
    """
    res = simulate_loop(_msd(), 3.0, 1e-3, setpoint=1.0, disturbance=InputDisturbance.parse(spec))
    t, states, u_c, est = _by_hand(3.0, 1.0, d_force, d_load)
    np.testing.assert_allclose(res.t, t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.states, states, rtol=0, atol=1e-7)
    np.testing.assert_allclose(res.command, u_c, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res.estimation[:, 0], est, rtol=0, atol=1e-6)
    assert res.metrics.estimation_error_max == pytest.approx(np.abs(est).max(), abs=1e-6)
    assert res.metrics.control_peak == pytest.approx(np.abs(u_c).max(), abs=1e-6)
    assert res.metrics.iae == pytest.approx(np.trapezoid(np.abs(1.0 - states[:, 0]), t), abs=1e-6)
    cols = res.columns()
    assert list(cols)[:6] == ["time", "pos", "vel", "eso_z1", "eso_z2", "eso_z3"]
    assert {"pos_output", "F", "disturbance_estimate", "pos_ref", "load"} <= set(cols)
    name = spec.split(":")[0] + "_disturbance"
    np.testing.assert_allclose(cols[name], (d_force if name == "F_disturbance" else d_load)(t), atol=1e-12)
    np.testing.assert_allclose(cols["pos_ref"], 1.0)


def test_step_response_reaches_the_setpoint_with_the_adrc_poles():
    """With the disturbance estimated the output follows (s + w_c)^2: ITAE and the final error small."""
    res = simulate_loop(_msd(), 6.0, 2e-3, setpoint=0.5)
    m = res.metrics
    assert m.step == 0.5 and abs(m.final_error) < 1e-4

    # (s + w_c)^2 from rest: y = 1 - (1 + a) e^-a, a = w_c t; the ESO's start-up transient
    # (it learns the 20 % b0 error) changes rise and settling time by less than 15 %
    def when(level):
        return brentq(lambda a: 1.0 - (1.0 + a) * math.exp(-a) - level, 1e-9, 50.0) / W_C

    assert m.rise_time_s == pytest.approx(when(0.9) - when(0.1), rel=0.15)
    assert m.settling_time_s == pytest.approx(when(0.98), rel=0.15)
    assert m.overshoot_percent < 5.0
    assert res.meta["checks"] >= 2 and res.meta["max_step_error"] < 1e-6
    assert res.disturbance is None and "pos_ref" in res.columns_names


def test_wrong_sign_b0_diverges_as_an_unstable_loop():
    with pytest.raises(DivergenceError, match=r"beyond the bound .*the loop itself looks unstable") as info:
        simulate_loop(_msd(b0=-B0), 40.0, 1e-3, setpoint=1.0)
    assert info.value.t > 0 and "beyond the bound" in info.value.reason


def test_too_large_step_is_a_numerical_divergence_with_advice():
    with pytest.raises(
        DivergenceError, match=r"^diverged at t = 0 s: fixed-step RK4 is unstable .*; try --dt "
    ):
        simulate_loop(_msd(), 4.0, 0.25, setpoint=1.0)


def test_unknown_disturbance_input_says_did_you_mean():
    with pytest.raises(ModelError, match=r"no input 'lod'; did you mean 'load'\? valid: pos_ref, load, F"):
        simulate_loop(_msd(), 1.0, 1e-2, disturbance=InputDisturbance.parse("lod:step:1"))


def test_square_disturbance_and_describe():
    d = InputDisturbance.parse(" load : square : 0.25 : 0.5 ")
    assert d.describe() == "load:square:0.25:0.5"
    res = simulate_loop(_msd(), 1.0, 1e-3, disturbance=d)
    sig = res.columns()["load_disturbance"]
    # +A on [0, 0.25), -A on [0.25, 0.5), ... (the square_wave convention)
    assert sig[0] == 0.25 and sig[249] == 0.25 and sig[250] == -0.25 and sig[500] == 0.25
    np.testing.assert_array_equal(res.columns()["load"], sig)
    assert res.metrics.rise_time_s is None and res.metrics.overshoot_percent is None  # no set-point step


def test_robot_and_bad_times_are_refused():
    with pytest.raises(ModelError, match="the robot has its own simulate"):
        simulate_loop(ModelLoop(name="robot"), 1.0, 1e-3)
    with pytest.raises(ModelError, match="--dt 2 s must be smaller"):
        simulate_loop(_msd(), 1.0, 2.0)
    with pytest.raises(ModelError, match="--setpoint must be finite"):
        simulate_loop(_msd(), 1.0, 1e-2, setpoint=math.inf)


def test_a_loop_that_is_not_adrc_runs_by_the_protocol():
    """The P-controlled MSD of the fixtures (f, cut, outputs, layouts only): its step settles at
    kp/(k + kp) r (the P loop's static error), to 1e-6 after 80 s (decay rate c/2m = 0.2/s: e^-16)."""
    import sys

    from conftest import FIXTURES

    sys.path.insert(0, str(FIXTURES / "models"))
    try:
        from plants import p_controlled_msd
    finally:
        sys.path.remove(str(FIXTURES / "models"))
    loop = p_controlled_msd(kp=5.0)
    ml = ModelLoop(name="p_msd", loop=loop, x0=np.zeros(2), u0=np.zeros(1), p0=loop.parameters.defaults)
    res = simulate_loop(ml, 80.0, 2e-3, setpoint=1.0, disturbance=InputDisturbance.parse("pos_ref:step:0.0"))
    assert res.states[-1, 0] == pytest.approx(5.0 / 7.0, abs=1e-6)
    assert res.estimation is None and res.metrics.estimation_error_max is None
    assert res.columns_names == ("pos", "vel", "y0", "y1", "pos_ref", "pos_ref_disturbance")
    np.testing.assert_allclose(res.command, 5.0 * (1.0 - res.states[:, 0]), rtol=0, atol=1e-12)
    with pytest.raises(ModelError, match="needs the loop's states to have a 'plant' group"):
        simulate_loop(ml, 1.0, 1e-2, disturbance=InputDisturbance.parse("F:step:1"))


def test_prepared_run_simulates_any_parameter_vector_as_simulate_loop_does():
    """PreparedRun.simulate(p) is simulate_loop of the loop with p as its parameters (bitwise:
    the same compiled integrator and checks), and the parameters do reach the plant."""
    import dataclasses

    from dmeda_ctrl.models.loop_run import prepare_loop_run

    ml, dist = _msd(), InputDisturbance.parse("load:step:0.1")
    prep = prepare_loop_run(ml, 2.0, 2e-3, setpoint=1.0, disturbance=dist)
    heavy = np.array([2.0 * M, C, K])
    a = prep.simulate(heavy)
    b = simulate_loop(dataclasses.replace(ml, p0=heavy), 2.0, 2e-3, setpoint=1.0, disturbance=dist)
    np.testing.assert_array_equal(a.states, b.states)
    assert a.to_dict() == b.to_dict()
    nominal = prep.simulate(ml.p0)
    np.testing.assert_array_equal(
        nominal.states, simulate_loop(ml, 2.0, 2e-3, setpoint=1.0, disturbance=dist).states
    )
    assert np.abs(a.states[:, 0] - nominal.states[:, 0]).max() > 1e-2  # a twice heavier cart
