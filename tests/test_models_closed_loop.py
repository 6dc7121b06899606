"""Plant vs an independent solve_ivp model, closed-loop assembly, Jacobians, controller interface."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.config import Config, ESOGains, RobotParameters
from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.models.benchmark import PaperLoopConstants, numpy_closed_loop_rhs
from dmeda_ctrl.models.closed_loop import ClosedLoopOptions, closed_loop, pade_delay
from dmeda_ctrl.models.plant import plant_model
from dmeda_ctrl.models.reference import circle_reference
from dmeda_ctrl.models.velocity import (
    VelocityControllerModel,
    available_velocity_controllers,
    get_velocity_controller,
    velocity_controller_model,
)

# ---------------------------------------------------------------- plant vs plain NumPy (d = 0 closed form)


def _tau(t):
    return np.array([0.4 * math.sin(1.3 * t) + 0.3, 0.25 * math.cos(0.7 * t) + 0.2 * math.sin(3.1 * t)])


def _w(t):
    return np.array([0.5 * math.sin(0.4 * t), -0.3, 0.2 * math.cos(t), 0.1 * math.sin(2 * t), 0.0])


def _numpy_plant(t, s, prm: RobotParameters):
    """The d = 0 closed form (docs/model.rst, "Robot model") in NumPy, independently of models/plant.py."""
    x, y, th, v, w = s
    tr, tl = _tau(t)
    fx, fy, fth, av, aw = _w(t)
    m, inertia, r, half = prm.mass, prm.inertia, prm.wheel_radius, prm.track_width / 2
    qd = np.array([v * math.cos(th), v * math.sin(th), w])
    fric = np.array(prm.friction) * np.tanh(qd / prm.friction_smoothing)
    ex, ey, eth = np.array(prm.disturbance) + np.array([fx, fy, fth])
    vdot = ((tr + tl) / r - math.cos(th) * (fric[0] + ex) - math.sin(th) * (fric[1] + ey)) / m + av
    wdot = (half * (tr - tl) / r - (fric[2] + eth)) / inertia + aw
    return [qd[0], qd[1], w, vdot, wdot]


def test_plant_matches_independent_solve_ivp_over_10_s():
    prm = RobotParameters()
    plant = plant_model(prm)
    s, t = ca.SX.sym("s", 5), ca.SX.sym("t")
    tau = ca.vertcat(0.4 * ca.sin(1.3 * t) + 0.3, 0.25 * ca.cos(0.7 * t) + 0.2 * ca.sin(3.1 * t))
    w = ca.vertcat(0.5 * ca.sin(0.4 * t), -0.3, 0.2 * ca.cos(t), 0.1 * ca.sin(2 * t), 0.0)
    ode = plant.f(s, tau, plant.p0, w)
    grid = list(np.linspace(0.5, 10.0, 20))
    integ = ca.integrator(
        "plant_check",
        "cvodes",
        {"x": s, "t": t, "ode": ode},
        0.0,
        grid,
        {"reltol": 1e-12, "abstol": 1e-12, "max_num_steps": 10**6},
    )
    x0 = [0.1, -0.2, 0.3, 0.05, -0.02]
    cas = np.asarray(integ(x0=x0)["xf"]).T
    ref = solve_ivp(
        _numpy_plant, (0.0, 10.0), x0, method="DOP853", t_eval=grid, rtol=1e-12, atol=1e-12, args=(prm,)
    ).y.T
    assert np.ptp(ref[:, 3]) > 0.1 and np.ptp(ref[:, 2]) > 0.1  # non-trivial motion
    np.testing.assert_allclose(cas, ref, rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- closed loop assembly


@pytest.fixture(scope="module")
def paper_loop():
    return closed_loop(Config(eso=ESOGains.paper()), circle_reference(), "constant")


def test_closed_loop_layout(paper_loop):
    loop = paper_loop
    assert loop.state_names[:9] == ("x", "y", "theta", "v", "omega", "z1_v", "z1_omega", "z2_v", "z2_omega")
    assert loop.n_states == loop.n_core == 9
    assert loop.parameter_names[-7:] == ("kx", "ky", "ktheta", "eso_beta1", "eso_beta2", "kv", "komega")
    assert loop.f.name() == "closed_loop" and loop.f.name_in() == ["x", "t", "p"]
    p = loop.parameter_vector(kv=80.0, eso_beta1=40.0)
    assert p[loop.parameter_names.index("kv")] == 80.0 and p[loop.parameter_names.index("komega")] == 100.0
    with pytest.raises(ModelError, match="unknown closed-loop parameter 'kvv'"):
        loop.parameter_vector(kvv=1.0)
    x0 = loop.x0(initial_offset=0.5)  # circle starts at (0, -2) heading +x: left is +y
    np.testing.assert_allclose(x0[:5], [0.0, -1.5, 0.0, 0.5, 0.25], atol=1e-12)
    none = closed_loop(reference=circle_reference(), disturbance_spec="none")
    assert np.all(none.p0[7:10] == 0.0) and np.all(loop.p0[7:10] == [5.0, 3.3, 4.5])


def test_closed_loop_rhs_matches_independent_numpy_model(paper_loop):
    consts = PaperLoopConstants(paper_loop.config)
    rng = np.random.default_rng(3)
    for _ in range(20):
        t = rng.uniform(0, 30)
        x = paper_loop.x0() + rng.normal(scale=[0.2, 0.2, 0.3, 0.2, 0.2, 0.2, 0.2, 1.0, 1.0])
        ours = paper_loop.rhs(x, t)
        theirs = numpy_closed_loop_rhs(t, x, consts)
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9)


def test_closed_loop_jacobian_matches_finite_differences(paper_loop):
    loop = paper_loop
    x, t, p = ca.SX.sym("x", loop.n_states), ca.SX.sym("t"), ca.SX.sym("p", loop.p0.size)
    jac_x = ca.Function("jx", [x, t, p], [ca.jacobian(loop.f(x, t, p), x)])
    jac_p = ca.Function("jp", [x, t, p], [ca.jacobian(loop.f(x, t, p), p)])
    rng = np.random.default_rng(4)
    x0 = loop.x0() + rng.normal(scale=0.1, size=loop.n_states)
    x0[3] = 0.4  # keep away from the friction switch (tanh(v/0.01))
    t0, h = 3.7, 1e-6
    num_x = np.column_stack(
        [(loop.rhs(x0 + h * e, t0) - loop.rhs(x0 - h * e, t0)) / (2 * h) for e in np.eye(loop.n_states)]
    )
    np.testing.assert_allclose(np.asarray(jac_x(x0, t0, loop.p0)), num_x, rtol=1e-5, atol=1e-4)
    num_p = np.column_stack(
        [
            (loop.rhs(x0, t0, loop.p0 + h * e) - loop.rhs(x0, t0, loop.p0 - h * e)) / (2 * h)
            for e in np.eye(loop.p0.size)
        ]
    )
    np.testing.assert_allclose(np.asarray(jac_p(x0, t0, loop.p0)), num_p, rtol=1e-5, atol=1e-4)


def test_outputs_give_true_disturbance_and_commands(paper_loop):
    loop = paper_loop
    x0 = loop.x0(0.2)
    out = dict(zip(loop.outputs.name_out(), loop.outputs(x0, 0.0, loop.p0, [0, 0])))
    plant = plant_model()
    xt = np.asarray(plant.disturbance(x0[:5], plant.p0, np.zeros(5))).ravel()
    np.testing.assert_allclose(np.asarray(out["xt"]).ravel(), xt, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(out["tau"]).ravel(), np.asarray(out["tau_applied"]).ravel())
    assert float(out["e"][1]) == pytest.approx(-0.2)


def test_pade_delay_frequency_response():
    T = 0.1
    for order in (1, 2):
        tau, xd = ca.SX.sym("tau", 2), ca.SX.sym("xd", 2 * order)
        y, xdot = pade_delay(tau, xd, T, order)
        A, B = (np.asarray(ca.evalf(ca.jacobian(xdot, v))) for v in (xd, tau))
        C, D = (np.asarray(ca.evalf(ca.jacobian(y, v))) for v in (xd, tau))
        for w in (0.0, 3.0, 20.0):
            G = C @ np.linalg.solve(1j * w * np.eye(2 * order) - A, B) + D
            s = 1j * w * T
            exact = (
                (1 - s / 2) / (1 + s / 2)
                if order == 1
                else (1 - s / 2 + s * s / 12) / (1 + s / 2 + s * s / 12)
            )
            np.testing.assert_allclose(np.diag(G), [exact, exact], rtol=1e-10, atol=1e-12)
            assert abs(G[0, 1]) < 1e-12
    loop = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.1))
    assert loop.n_states == loop.n_core + 4 and loop.state_names[-1] == "delay_tau_l_2"


def test_options_validation():
    with pytest.raises(ConfigError, match="delay must be >= 0"):
        ClosedLoopOptions(delay=-0.1)
    with pytest.raises(ConfigError, match="noise must be finite"):
        ClosedLoopOptions(noise=float("nan"))
    with pytest.raises(ConfigError, match="torque_limit must be > 0"):
        ClosedLoopOptions(torque_limit=0.0)
    with pytest.raises(ModelError, match="pade_order"):
        ClosedLoopOptions(pade_order=3)
    with pytest.raises(ModelError, match="eso_input"):
        ClosedLoopOptions(eso_input="future")
    with pytest.raises(ModelError, match="disturbance must be"):
        closed_loop(disturbance_spec=3.0)
    with pytest.raises(ConfigError, match="unknown disturbance 'sqare'; did you mean 'square'"):
        closed_loop(disturbance_spec="sqare")
    with pytest.raises(ConfigError, match="mass must be > 0"):
        RobotParameters(mass=-1.0)


def test_registry_and_unknown_controller():
    assert available_velocity_controllers()[0] == "dme-da"
    ctrl = get_velocity_controller("dme-da")
    assert ctrl.param_names == ("kv", "komega") and ctrl.n_states == 0 and ctrl.uses_eso
    with pytest.raises(ModelError, match=r"unknown controller 'foo'; valid controllers: dme-da"):
        get_velocity_controller("foo")


def test_velocity_controller_model_validates_sizes():
    xc, y, vc, dvc, z, k = (
        ca.SX.sym(n, s) for n, s in (("xc", 1), ("y", 2), ("vc", 2), ("dvc", 2), ("z", 4), ("k", 0))
    )
    bad = ca.Function("velocity_controller", [xc, y, vc, dvc, z, k], [y, ca.vertcat(xc, xc)])
    with pytest.raises(ModelError, match="output 'xc_dot' has 2 entries, expected 1"):
        VelocityControllerModel(name="bad", function=bad, state_names=("s",), x0=(0.0,))
    with pytest.raises(ModelError, match="x0 has 2 entries for 1 states"):
        velocity_controller_model("bad2", lambda *a: (a[1], a[0]), state_names=("s",), x0=(0.0, 1.0))


def test_custom_stateful_controller_plugs_in():
    """A PI velocity controller with integrator states through the pluggable interface."""
    cfg = Config()
    r, m, inertia, half = cfg.robot.wheel_radius, cfg.robot.mass, cfg.robot.inertia, cfg.robot.half_track

    def build(xc, y, vc, dvc, z, k):
        e = vc - y
        acc = ca.vertcat(k[0] * e[0] + k[1] * xc[0], k[0] * e[1] + k[1] * xc[1])
        fsum, fdiff = m * acc[0] * r, inertia * acc[1] * r / half
        return ca.vertcat(0.5 * (fsum + fdiff), 0.5 * (fsum - fdiff)), e

    pi = velocity_controller_model(
        "test-pi",
        build,
        state_names=("pi_int_v", "pi_int_omega"),
        param_names=("pi_kp", "pi_ki"),
        p0=(60.0, 900.0),
    )
    loop = closed_loop(cfg, "line", "constant", pi)
    assert loop.state_names[9:] == ("pi_int_v", "pi_int_omega")
    assert loop.parameter_names[-2:] == ("pi_kp", "pi_ki")
    from dmeda_ctrl.models.simulate import simulate

    res = simulate(loop, 15.0, dt=2e-3, initial_offset=0.2)
    assert res.metrics.position_error_final < 0.01
    # the integrators absorb the constant disturbance: ∫e → −x_t / ki at steady state
    np.testing.assert_allclose(res.state("pi_int_v")[-1] * 900.0, -res.xt[-1, 0], rtol=0.05)
