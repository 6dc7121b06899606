"""Tests of models/lagrange.py: derived equations vs textbook closed forms (pendulum,
cart-pole, two-link arm, a constrained unicycle), the power balance, the KKT path vs the
reduced one, and one-line errors for bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import layout
from dmeda_ctrl.models.lagrange import LagrangianSystem

RNG = 20240601


def _np(x):
    return np.asarray(x, dtype=float)


def _syms(*names):
    return [ca.SX.sym(n) for n in names]


# --------------------------------------------------------------------------- pendulum
def _pendulum():
    th, dth, tau = _syms("theta", "dtheta", "tau")
    m, l, g, b = _syms("m", "l", "g", "b")
    return LagrangianSystem(
        th,
        dth,
        kinetic=0.5 * m * l**2 * dth**2,
        potential=-m * g * l * ca.cos(th),
        dissipation=0.5 * b * dth**2,
        inputs=tau,
        input_map=ca.SX(1),
        parameters={"m": 0.7, "l": 0.4, "g": 9.81, "b": 0.05},
    ).derive()


def test_pendulum_matches_closed_form():
    """θ̈ = −(g/l) sin θ + (τ − b θ̇)/(m l²), to 1e-12 relative."""
    model = _pendulum()
    ode = model.ode()
    assert ode.name() == "ode" and ode.name_in() == ["x", "u", "p"] and ode.name_out() == ["xdot"]
    assert model.states.names == ("theta", "dtheta") and model.inputs.names == ("tau",)
    assert model.parameters.names == ("m", "l", "g", "b")
    rng = np.random.default_rng(RNG)
    for _ in range(20):
        x, u = rng.normal(size=2) * 2, rng.normal(size=1)
        p = model.p0 * rng.uniform(0.5, 1.5, size=4)
        m, l, g, b = p
        expected = [x[1], -(g / l) * np.sin(x[0]) + (u[0] - b * x[1]) / (m * l * l)]
        np.testing.assert_allclose(_np(ode(x, u, p)).ravel(), expected, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- cart-pole
def cartpole_system():
    """Cart (x) with a pendulum (θ from the hanging position), force F on the cart."""
    x, th, dx, dth, F = _syms("x", "theta", "dx", "dtheta", "F")
    M, m, l, g, bx, bt = _syms("M", "m", "l", "g", "b_x", "b_theta")
    T = 0.5 * (M + m) * dx**2 + m * l * dx * dth * ca.cos(th) + 0.5 * m * l**2 * dth**2
    return LagrangianSystem(
        ca.vertcat(x, th),
        ca.vertcat(dx, dth),
        kinetic=T,
        potential=-m * g * l * ca.cos(th),
        dissipation=0.5 * bx * dx**2 + 0.5 * bt * dth**2,
        inputs=F,
        input_map=ca.vertcat(1, 0),
        parameters={"M": 1.0, "m": 0.25, "l": 0.5, "g": 9.81, "b_x": 0.2, "b_theta": 0.01},
    )


def _cartpole_closed_form(x, F, p):
    M, m, l, g, bx, bt = p
    _, th, dx, dth = x
    s, c = np.sin(th), np.cos(th)
    f1 = F - bx * dx + m * l * s * dth**2
    f2 = -bt * dth - m * g * l * s
    det = m * l * l * (M + m * s * s)
    xdd = (m * l * l * f1 - m * l * c * f2) / det
    thdd = ((M + m) * f2 - m * l * c * f1) / det
    return np.array([dx, dth, xdd, thdd])


def test_cartpole_matches_closed_form():
    model = cartpole_system().derive()
    ode = model.ode()
    rng = np.random.default_rng(RNG + 1)
    for _ in range(30):
        x, F = rng.normal(size=4) * 2, rng.normal()
        p = model.p0 * rng.uniform(0.5, 1.5, size=6)
        np.testing.assert_allclose(
            _np(ode(x, [F], p)).ravel(), _cartpole_closed_form(x, F, p), rtol=1e-11, atol=1e-11
        )


# --------------------------------------------------------------------------- two-link arm
def test_two_link_arm_matches_textbook():
    from examples.two_link_arm import arm_system, textbook_matrices

    model = arm_system().derive()
    mats = model.matrices()
    rng = np.random.default_rng(RNG + 2)
    for _ in range(20):
        q, dq = rng.normal(size=2) * 2, rng.normal(size=2)
        p = model.p0 * rng.uniform(0.5, 1.5, size=model.parameters.size)
        M, C, G, B = (_np(v) for v in mats(q, dq, np.zeros(2), p)[:4])
        M_ref, C_ref, G_ref = textbook_matrices(q, dq, p)
        np.testing.assert_allclose(M, M_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(C, C_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(G.ravel(), G_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(B, np.eye(2), atol=0)
        # Ṁ − 2C is skew-symmetric (the Christoffel construction)
        Mdot = np.array([[0, 0], [0, 0]], dtype=float)
        h = 1e-6
        Mdot = (
            _np(mats(q + h * dq, dq, np.zeros(2), p)[0]) - _np(mats(q - h * dq, dq, np.zeros(2), p)[0])
        ) / (2 * h)
        N = Mdot - 2 * C
        np.testing.assert_allclose(N, -N.T, atol=1e-7)


def test_power_balance():
    """dE/dt = q̇ᵀ(Q − ∂D/∂q̇) along the ODE (E = T + V), symbolically differentiated."""
    for model in (_pendulum(), cartpole_system().derive()):
        x = ca.vertcat(model.q, model.nu)
        xdot = model.ode()(x, model.u, model.p)
        E = model.kinetic + model.potential
        dE = ca.jtimes(E, x, xdot)
        power = ca.dot(model.dq, model.Q - model.dissipative_force)
        f = ca.Function("pb", [x, model.u, model.p], [dE, power])
        rng = np.random.default_rng(RNG + 3)
        for _ in range(10):
            xv, uv = rng.normal(size=x.numel()), rng.normal(size=model.u.numel())
            a, b = (float(v) for v in f(xv, uv, model.p0))
            assert a == pytest.approx(b, rel=1e-10, abs=1e-10)


# --------------------------------------------------------------------------- constraints
def _unicycle(null_space: bool):
    X, Y, th, dX, dY, dth = _syms("X", "Y", "theta", "dX", "dY", "dtheta")
    m, inertia = _syms("m", "I")
    c, s = ca.cos(th), ca.sin(th)
    B = ca.vertcat(ca.horzcat(c, 0), ca.horzcat(s, 0), ca.horzcat(0, 1))
    extra = {"null_space": B, "reduced_velocities": ca.vertcat(*_syms("v", "omega"))} if null_space else {}
    return LagrangianSystem(
        ca.vertcat(X, Y, th),
        ca.vertcat(dX, dY, dth),
        kinetic=0.5 * m * (dX**2 + dY**2) + 0.5 * inertia * dth**2,
        inputs=ca.vertcat(*_syms("force", "torque")),
        input_map=B,
        constraints=ca.horzcat(-s, c, 0),
        parameters=layout("p", [("m", "kg", "mass", 2.0), ("I", "kg.m2", "yaw inertia", 0.5)]),
        **extra,
    ).derive()


def test_unicycle_reduced_closed_form_and_kkt():
    """With S = [[c, 0], [s, 0], [0, 1]]: v̇ = F/m, ω̇ = τ/I; the KKT q̈ equals S ν̇ + Ṡ ν,
    and coordinate partitioning (ν = (dX, dtheta)) gives the same q̈ (1e-12)."""
    model, part = _unicycle(True), _unicycle(False)
    assert model.states.names == ("X", "Y", "theta", "v", "omega")
    assert part.states.names == ("X", "Y", "theta", "dX", "dtheta")  # A(0) = [0, 1, 0]: dY eliminated
    assert model.parameters.units == ("kg", "kg.m2")
    ode, kkt = model.ode(), model.constrained_dynamics()
    sdot = ca.Function("s", [model.q, model.nu], [model.S, model.S_dot])
    rng = np.random.default_rng(RNG + 4)
    for _ in range(10):
        q, nu, u = rng.normal(size=3), rng.normal(size=2), rng.normal(size=2)
        xdot = _np(ode(np.concatenate([q, nu]), u, model.p0)).ravel()
        np.testing.assert_allclose(xdot[3:], [u[0] / 2.0, u[1] / 0.5], rtol=1e-12)
        S, Sd = (_np(v) for v in sdot(q, nu))
        qdd, lam = kkt(q, S @ nu, u, model.p0)
        np.testing.assert_allclose(_np(qdd).ravel(), S @ xdot[3:] + Sd @ nu, atol=1e-12)
        # lateral force keeps the wheel on its line: λ = m v ω
        assert float(lam) == pytest.approx(2.0 * nu[0] * nu[1], rel=1e-10)
        dq = S @ nu
        qdd_part = _np(part.constrained_dynamics()(q, dq, u, part.p0)[0]).ravel()
        np.testing.assert_allclose(qdd_part, _np(qdd).ravel(), atol=1e-12)


# --------------------------------------------------------------------------- bad input
def _one_link(**overrides):
    th, dth = _syms("theta", "dtheta")
    m = ca.SX.sym("m")
    args = {"q": th, "dq": dth, "kinetic": 0.5 * m * dth**2, "parameters": {"m": 1.0}}
    args.update(overrides)
    return LagrangianSystem(**args)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"q": np.zeros(1)}, "q must be a casadi.SX vector of symbols"),
        ({"q": ca.MX.sym("q")}, "q must be a casadi.SX vector"),
        ({"q": 2 * ca.SX.sym("a")}, "q: entry 0 is an expression"),
        ({"q": ca.SX.sym("Q", 2, 2)}, "q must be a dense n x 1"),
        ({"dq": ca.SX.sym("w", 2)}, "dq must have as many entries as q"),
        ({"q": ca.SX.sym("q[0]")}, "q: symbol name 'q\\[0\\]' is not an identifier"),
        ({"dq": ca.SX.sym("theta")}, "names collide: 'theta' is in q and in dq"),
        ({"parameters": {"m": 1.0, "theta": 2.0}}, "names collide: 'theta' is in q and in parameters"),
        ({"parameters": None}, "kinetic uses the symbol 'm', which is not in q, dq, inputs or parameters"),
        ({"parameters": {"m": float("nan")}}, "parameters: default of signal 'm' must be finite"),
        ({"parameters": (ca.vertcat(ca.SX.sym("m"), ca.SX.sym("k")), [1.0])}, "2 symbols but 1 defaults"),
        ({"parameters": (ca.SX.sym("m"), {"k": 1.0})}, "parameters: no default for 'm'"),
        ({"potential": ca.SX.sym("dtheta")}, "potential"),
        ({"inputs": ca.SX.sym("u", 2)}, "input_map is needed: 2 inputs for 1 coordinates"),
        ({"inputs": ca.SX.sym("u"), "input_map": ca.DM([[1, 2]])}, "input_map must have shape 1 x 1"),
        ({"constraints": ca.DM([[1.0, 2.0]])}, "constraints must have n = 1 columns"),
        ({"kinetic": "T"}, "kinetic must be a casadi.SX expression or numbers"),
    ],
)
def test_bad_input_is_one_line_model_error(overrides, message):
    with pytest.raises(ModelError, match=message) as info:
        _one_link(**overrides)
    assert "\n" not in str(info.value)


def test_potential_may_not_depend_on_velocities():
    th, dth = _syms("theta", "dtheta")
    with pytest.raises(ModelError, match="potential must not depend on dq"):
        LagrangianSystem(th, dth, kinetic=0.5 * dth**2, potential=dth * th)


@pytest.mark.parametrize(
    "kinetic, message",
    [
        (lambda q, dq: dq[0] ** 4, "quadratic in dq: its Hessian in dq depends on dq"),
        (lambda q, dq: 0.5 * dq[0] ** 2 + q[0] * dq[1], "terms of order 0 or 1 in dq"),
        (lambda q, dq: 0.5 * ca.sumsqr(dq) + 3.0, "terms of order 0 or 1 in dq"),
        (lambda q, dq: 0.5 * (dq[0] + dq[1]) ** 2, "mass matrix M is singular or not positive definite"),
        (
            lambda q, dq: 0.5 * q[0] ** 2 * ca.sumsqr(dq),
            "singular or not positive definite at q = \\[0.0, 0.0\\]",
        ),
    ],
)
def test_bad_kinetic_energy(kinetic, message):
    q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
    with pytest.raises(ModelError, match=message):
        LagrangianSystem(q, dq, kinetic=kinetic(q, dq)).derive()


def test_bad_constraints_and_null_space():
    q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
    T = 0.5 * ca.sumsqr(dq)
    with pytest.raises(ModelError, match="constraints must have between 1 and 1 rows"):
        LagrangianSystem(q, dq, T, constraints=ca.DM.eye(2))
    with pytest.raises(ModelError, match="rank deficient"):
        LagrangianSystem(q, dq, T, constraints=ca.horzcat(q[0], 0)).derive()
    with pytest.raises(ModelError, match="null_space: A\\(q\\) S\\(q\\) != 0"):
        LagrangianSystem(q, dq, T, constraints=ca.DM([[1.0, -1.0]]), null_space=ca.DM([1.0, 0.0])).derive()
    with pytest.raises(ModelError, match="null_space must have shape 2 x 1"):
        LagrangianSystem(q, dq, T, constraints=ca.DM([[1.0, -1.0]]), null_space=ca.DM.eye(2))
    ok = LagrangianSystem(q, dq, T, constraints=ca.DM([[1.0, -1.0]]), null_space=ca.DM([1.0, 1.0])).derive()
    assert ok.states.names == ("q_0", "q_1", "nu_1")
