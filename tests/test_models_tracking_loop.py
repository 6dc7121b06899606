"""The closed loop (``models/tracking_loop.py``): assembly, Jacobians, outputs, options (the
torque limit and the ESO switch also in simulated runs), the controller interface."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from test_models_simulation import PAPER

from dmeda_ctrl.config import Config, ESOGains, RobotParameters
from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.models.benchmark import PaperLoopConstants, numpy_closed_loop_rhs
from dmeda_ctrl.models.disturbance import acceleration
from dmeda_ctrl.models.plant import plant_model
from dmeda_ctrl.models.reference import circle_reference, line_reference
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import CLOSED_LOOP_OUTPUTS, ClosedLoopOptions, closed_loop
from dmeda_ctrl.models.velocity import velocity_controller_model

# ---------------------------------------------------------------- plant vs plain NumPy (d = 0 closed form)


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
    from dmeda_ctrl.models.simulation import simulate

    res = simulate(loop, 15.0, dt=2e-3, initial_offset=0.2)
    assert res.metrics.position_error_final < 0.01
    # the integrators absorb the constant disturbance: ∫e → −x_t / ki at steady state
    np.testing.assert_allclose(res.state("pi_int_v")[-1] * 900.0, -res.xt[-1, 0], rtol=0.05)


# -- From the mutation run of models/tracking_loop.py ------------------------------------------------
# Tests written against mutants of ``models/tracking_loop.py`` that survived (docs/testing.rst).
#
# The independent path is a NumPy closed loop written here from the equations of the
# module docstring (DME-DA on the circle, Kanayama law, linear ESO, plant with ε_d and
# smoothed friction), extended by every option: multiplicative measurement noise, the ESO
# switch, torque saturation, a cut-open delay on the torque or on the kinematic command,
# the ESO's commanded/applied input and the Padé closed forms.  All comparisons to 1e-9.


CONFIG = Config(eso=ESOGains.paper())


TOL = dict(rtol=1e-9, atol=1e-9)


def _loop(**options):
    return closed_loop(CONFIG, circle_reference(), "constant", options=ClosedLoopOptions(**options))


def _numpy(t, s, noise=(0.0, 0.0), use_eso=True, lim=None, applied=None, command=None, eso_applied=False):
    """NumPy closed loop on the default circle: ``(ṡ (9), commanded τ (2), (v_c, ω_c, v̇_c, ω̇_c))``."""
    rp, k, dyn, eso = CONFIG.robot, CONFIG.kinematic, CONFIG.dynamic, CONFIG.eso
    m, inertia, r, half = rp.mass, rp.inertia, rp.wheel_radius, rp.half_track
    radius, speed = 2.0, 0.5
    x, y, th, v, w, z1v, z1w, z2v, z2w = s
    yv, yw = v * (1 + noise[0]), w * (1 + noise[1])
    wr = speed / radius
    thr = wr * t
    dx, dy = radius * math.sin(thr) - x, -radius * math.cos(thr) - y
    ct, st = math.cos(th), math.sin(th)
    ex, ey, d = ct * dx + st * dy, -st * dx + ct * dy, thr - th
    cd, sd = math.cos(d), math.sin(d)
    vc = speed * cd + k.kx * ex
    wc = wr + speed * (k.ky * ey + k.ktheta * sd)
    dex, dey, dd = yw * ey - yv + speed * cd, -yw * ex + speed * sd, wr - yw
    dvc = -speed * sd * dd + k.kx * dex
    dwc = speed * (k.ky * dey + k.ktheta * cd * dd)
    cmd = np.array([vc, wc, dvc, dwc])
    cu = cmd if command is None else np.asarray(command, dtype=float)
    zc = (z2v, z2w) if use_eso else (0.0, 0.0)
    uv = cu[2] + dyn.kv * (cu[0] - yv) - zc[0]
    uw = cu[3] + dyn.komega * (cu[1] - yw) - zc[1]
    st_, dt_ = m * uv * r, inertia * uw * r / half
    tau = np.array([0.5 * (st_ + dt_), 0.5 * (st_ - dt_)])
    if lim is not None:
        tau = np.clip(tau, -lim, lim)
    tau_app = tau if applied is None else np.asarray(applied, dtype=float)
    tau_eso = tau_app if eso_applied else tau

    def acc(tq):
        return np.array([(tq[0] + tq[1]) / (r * m), half * (tq[0] - tq[1]) / (r * inertia)])

    qd = np.array([v * ct, v * st, w])
    gen = np.array(rp.friction) * np.tanh(qd / rp.friction_smoothing) + np.array(rp.disturbance)
    xt = np.array([-(ct * gen[0] + st * gen[1]) / m, -gen[2] / inertia])
    a_plant, a_eso = acc(tau_app) + xt, acc(tau_eso)
    e1, e2 = z1v - yv, z1w - yw
    sdot = np.array(
        [
            *qd,
            *a_plant,
            z2v - eso.beta1 * e1 + a_eso[0],
            z2w - eso.beta1 * e2 + a_eso[1],
            -eso.beta2 * e1,
            -eso.beta2 * e2,
        ]
    )
    return sdot, tau, cmd


def _states(loop, n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        t = rng.uniform(0.0, 20.0)
        x = loop.x0()[: loop.n_core] + rng.normal(scale=[0.3, 0.3, 0.4, 0.3, 0.3, 0.2, 0.2, 2.0, 2.0])
        yield t, x, rng


def _out(loop, x, t, noise=(0.0, 0.0), core=False, d_in=None):
    fn = loop.core_outputs if core else loop.outputs
    args = (x, t, loop.p0, list(noise)) + ((d_in,) if core else ())
    return {n: np.asarray(v, dtype=float).ravel() for n, v in zip(fn.name_out(), fn(*args))}


def test_noisy_model_matches_numpy_with_multiplicative_noise():
    """``y = V ⊙ (1 + n)`` enters the command rate, the controller and the ESO, not the
    plant; ``f`` is ``f_noisy`` at n = 0.

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    loop = _loop()
    for t, x, rng in _states(loop, 8, 11):
        n = rng.uniform(-0.2, 0.2, size=2)
        ours = np.asarray(loop.f_noisy(x, t, loop.p0, n), dtype=float).ravel()
        sdot, tau, cmd = _numpy(t, x, noise=n)
        np.testing.assert_allclose(ours, sdot, **TOL)
        np.testing.assert_allclose(loop.rhs(x, t), _numpy(t, x)[0], **TOL)
        out = _out(loop, x, t, n)
        np.testing.assert_allclose(out["tau"], tau, **TOL)
        np.testing.assert_allclose(np.r_[out["vc"], out["dvc"]], cmd, **TOL)
        assert not np.allclose(ours, loop.rhs(x, t), atol=1e-6)  # the noise matters


def test_eso_switched_off_feeds_zeros_but_the_observer_still_runs():
    """Written against a mutation-run survivor of models/tracking_loop.py."""
    loop = _loop(use_eso=False)
    for t, x, _ in _states(loop, 5, 12):
        np.testing.assert_allclose(loop.rhs(x, t), _numpy(t, x, use_eso=False)[0], **TOL)
        assert not np.allclose(loop.rhs(x, t), _numpy(t, x)[0], atol=1e-6)


def test_torque_limit_saturates_both_signs_before_plant_and_eso():
    """Written against a mutation-run survivor of models/tracking_loop.py."""
    lim = 600.0
    loop = _loop(torque_limit=lim)
    raw = []
    for t, x, _ in _states(loop, 40, 13):
        sdot, tau, _ = _numpy(t, x, lim=lim)
        np.testing.assert_allclose(loop.rhs(x, t), sdot, **TOL)
        out = _out(loop, x, t)
        np.testing.assert_allclose(out["tau"], tau, **TOL)
        np.testing.assert_allclose(out["tau_applied"], tau, **TOL)
        raw.extend(_numpy(t, x)[1])
    raw = np.array(raw)
    assert (raw > lim).any() and (raw < -lim).any() and (np.abs(raw) < lim).any()  # all three cases seen


def test_torque_limit_and_eso_switch():
    loop = closed_loop(reference="line", options=ClosedLoopOptions(torque_limit=1.0))
    res = simulate(loop, 5.0, dt=1e-3, initial_offset=0.3)
    assert np.max(np.abs(res.torques)) <= 1.0 + 1e-12
    assert np.isclose(np.max(np.abs(res.torques)), 1.0)
    on = simulate(closed_loop(PAPER, "line", "constant"), 10.0, dt=1e-3, initial_offset=0.3)
    off = simulate(
        closed_loop(PAPER, "line", "constant", options=ClosedLoopOptions(use_eso=False)),
        10.0,
        dt=1e-3,
        initial_offset=0.3,
    )
    assert off.metrics.steady_position_error_max > 3 * on.metrics.steady_position_error_max
    # the observer still runs passively when its compensation is off
    assert off.metrics.disturbance_estimate_error_max < 1.0


@pytest.mark.parametrize("eso_input", ["commanded", "applied"])
def test_core_with_the_torque_cut_open(eso_input):
    """``core(x, t, p, n, τ_applied) -> (ẋ, τ_commanded)``: the plant gets the given torque,
    the ESO the commanded or the applied one.

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    loop = _loop(delay=0.05, eso_input=eso_input)
    assert loop.delay_width == 2 and loop.n_core == 9 and loop.n_states == 13
    for t, x, rng in _states(loop, 5, 14):
        d_in, n = rng.normal(scale=3.0, size=2), rng.uniform(-0.1, 0.1, size=2)
        xdot, d_out = (np.asarray(v, dtype=float).ravel() for v in loop.core(x, t, loop.p0, n, d_in))
        sdot, tau, _ = _numpy(t, x, noise=n, applied=d_in, eso_applied=eso_input == "applied")
        np.testing.assert_allclose(xdot, sdot, **TOL)
        np.testing.assert_allclose(d_out, tau, **TOL)
        np.testing.assert_allclose(loop.delayed_output(x, t), _numpy(t, x)[1], **TOL)
        out = _out(loop, x, t, n, core=True, d_in=d_in)
        np.testing.assert_allclose(out["tau"], tau, **TOL)
        np.testing.assert_allclose(out["tau_applied"], d_in, **TOL)


def test_core_with_the_kinematic_command_cut_open():
    """``delay_signal="command"``: the velocity controller gets ``(V_c, V̇_c)`` from
    ``delayed_in``; ``delayed_out`` is the kinematic law's command.

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    loop = _loop(delay=0.05, delay_signal="command")
    assert loop.delay_width == 4 and loop.n_states == 9 + 8
    for t, x, rng in _states(loop, 5, 15):
        d_in = rng.normal(size=4)
        xdot, d_out = (np.asarray(v, dtype=float).ravel() for v in loop.core(x, t, loop.p0, [0, 0], d_in))
        sdot, _, cmd = _numpy(t, x, command=d_in)
        np.testing.assert_allclose(xdot, sdot, **TOL)
        np.testing.assert_allclose(d_out, cmd, **TOL)
        np.testing.assert_allclose(loop.delayed_output(x, t), cmd, **TOL)


@pytest.mark.parametrize("signal", ["torque", "command"])
@pytest.mark.parametrize("order", [1, 2])
def test_pade_model_closed_forms(order, signal):
    """``f`` with the Padé states: order 1 ``y = 2ξ − u``, ``ξ̇ = 2(u − ξ)/T``; order 2
    ``y = u − T ξ̇``, ``ξ̈ = 12 (u − ξ − T ξ̇/2)/T²`` per channel (channels in order).

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    T = 0.08
    loop = _loop(delay=T, pade_order=order, delay_signal=signal)
    width = 2 if signal == "torque" else 4
    assert loop.n_states == 9 + width * order
    for t, x, rng in _states(loop, 4, 16):
        xd = rng.normal(size=(width, order))
        u = _numpy(t, x)[2] if signal == "command" else _numpy(t, x)[1]
        if order == 1:
            y, rates = 2 * xd[:, 0] - u, 2 * (u - xd[:, 0]) / T
        else:
            y = u - T * xd[:, 1]
            rates = np.column_stack([xd[:, 1], 12 * (u - xd[:, 0] - 0.5 * T * xd[:, 1]) / T**2]).ravel()
        kw = dict(applied=y) if signal == "torque" else dict(command=y)
        full = loop.rhs(np.r_[x, xd.ravel()], t)
        np.testing.assert_allclose(full, np.r_[_numpy(t, x, **kw)[0], rates], **TOL)


@pytest.mark.parametrize("signal", ["torque", "command"])
@pytest.mark.parametrize("order", [1, 2])
def test_x0_pose_and_a_constant_delay_history(order, signal):
    """x0: pose offset to the left of the reference heading, heading offset, V or rest;
    ESO at ``z1 = V``, ``z2 = 0``; the Padé states at the steady state of the delayed
    signal (ẋ_delay = 0 and applied = commanded).

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    ref = line_reference(speed=0.7, heading=0.6, start=(1.0, 2.0))
    loop = closed_loop(
        CONFIG, ref, "constant", options=ClosedLoopOptions(delay=0.1, pade_order=order, delay_signal=signal)
    )
    x0 = loop.x0(initial_offset=0.3, heading_offset=-0.2)
    pose = [1.0 - 0.3 * math.sin(0.6), 2.0 + 0.3 * math.cos(0.6), 0.6 - 0.2]
    np.testing.assert_allclose(x0[:9], [*pose, 0.7, 0.0, 0.7, 0.0, 0.0, 0.0], atol=1e-12)
    rest = loop.x0(at_rest=True)
    np.testing.assert_allclose(rest[:9], [1.0, 2.0, 0.6, 0, 0, 0, 0, 0, 0], atol=1e-12)
    for x in (x0, rest):
        np.testing.assert_allclose(loop.rhs(x, 0.0)[9:], 0.0, atol=1e-9)
        d0 = loop.delayed_output(x)
        xd = x[9:].reshape(d0.size, order)
        np.testing.assert_allclose(xd[:, 0], d0, atol=1e-12)
        out = _out(loop, x, 0.0)
        np.testing.assert_allclose(out["tau_applied"], out["tau"], atol=1e-9)
    with pytest.raises(ConfigError, match="initial_offset must be finite"):
        loop.x0(initial_offset=float("nan"))
    with pytest.raises(ConfigError, match="heading_offset must be finite"):
        loop.x0(heading_offset=float("inf"))


def test_defaults_of_rhs_and_delayed_output_are_t0_and_p0():
    """Written against a mutation-run survivor of models/tracking_loop.py."""
    loop = _loop(delay=0.05)
    x = loop.x0(0.2)
    x[3] += 0.3  # V ≠ V_c, so that kv matters
    p = loop.parameter_vector(kv=30.0)
    np.testing.assert_allclose(loop.rhs(x, 1.5), loop.rhs(x, 1.5, loop.p0), atol=0)
    np.testing.assert_allclose(loop.delayed_output(x), loop.delayed_output(x[:9], loop.t0, loop.p0), atol=0)
    assert not np.allclose(loop.delayed_output(x, 0.0, p), loop.delayed_output(x))
    assert not np.allclose(loop.delayed_output(x, 3.0), loop.delayed_output(x))
    assert loop.t0 == 0.0 and loop.output_layout is CLOSED_LOOP_OUTPUTS
    assert loop.state_index("delay_tau_l_2") == 12 and loop.state_index("z2_v") == 7


def test_disturbance_and_reference_arguments():
    """A bare profile acts on top of ε_d; a name is looked up; a string reference works.

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    base = closed_loop(CONFIG, circle_reference(), "constant")
    prof = closed_loop(CONFIG, circle_reference(), acceleration(0.7, "accel_v"))
    assert prof.disturbance.constant and prof.disturbance.profile.name == acceleration(0.7).name
    np.testing.assert_allclose(prof.p0, base.p0, atol=0)
    x = base.x0(0.1)
    diff = prof.rhs(x, 1.0) - base.rhs(x, 1.0)
    np.testing.assert_allclose(diff, [0, 0, 0, 0.7, 0, 0, 0, 0, 0], atol=1e-12)
    sq = closed_loop(CONFIG, circle_reference(), "square")
    assert sq.disturbance.name == "square" and sq.disturbance.profile.edges_until(200.0)
    line = closed_loop(CONFIG, "line")
    np.testing.assert_allclose(line.x0()[:5], [0.0, 0.0, 0.0, 0.5, 0.0], atol=1e-12)
    with pytest.raises(
        ModelError, match="reference must be a Reference or 'line'/'circle'/PATH.json, got int"
    ):
        closed_loop(CONFIG, 3)


def test_controller_names_clashing_with_the_loop_are_refused():
    """Written against a mutation-run survivor of models/tracking_loop.py."""
    clash = velocity_controller_model("clash", lambda xc, y, vc, dvc, z, k: (y, xc), state_names=("x", "y2"))
    with pytest.raises(ModelError, match="controller 'clash': its state or parameter names clash"):
        closed_loop(CONFIG, "line", "constant", clash)


def test_repr_is_short():
    """The repr names the Functions, the state layout and the options, not the parameter
    layout, reference, disturbance, controller or config (``field(repr=False)``).

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    text = repr(_loop())
    assert text.startswith("ClosedLoop(f=Function(closed_loop:") and "options=ClosedLoopOptions(" in text
    for hidden in ("parameters=", "reference=", "disturbance=", "controller=", "config="):
        assert hidden not in text


def test_defaults_are_the_circle_and_dme_da_by_name():
    """No reference: the default circle (starts at (0, −R) heading +x with (v_r, ω_r) =
    (0.5, 0.25)); a controller given by its registry name is the default one.

    Written against a mutation-run survivor of models/tracking_loop.py.
    """
    loop = closed_loop(CONFIG)
    np.testing.assert_allclose(loop.x0(), [0.0, -2.0, 0.0, 0.5, 0.25, 0.5, 0.25, 0.0, 0.0], atol=1e-12)
    named = closed_loop(CONFIG, None, "constant", "dme-da")
    assert named.controller.name == "dme-da" and named.parameter_names == loop.parameter_names
    for t, x, _ in _states(loop, 3, 17):
        np.testing.assert_allclose(named.rhs(x, t), _numpy(t, x)[0], **TOL)
