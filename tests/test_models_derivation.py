"""Tests of models/derivation.py: the Lagrange derivation against closed forms,
the plant, finite differences of an independently written kinetic energy, and the
full constrained model."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.derivation import derive_robot
from dmeda_ctrl.models.plant import PARAMETER_NAMES, plant_model

RNG_SEED = 20261213


def _random_params(rng, d=0.0):
    """Random plant parameters around the defaults with com_offset = d."""
    base = np.asarray(RobotParameters().as_vector(), dtype=float)
    p = base * rng.uniform(0.5, 1.5, size=base.size)
    p[PARAMETER_NAMES.index("com_offset")] = d
    return p


def _dm(x):
    return np.asarray(x, dtype=float)


def test_d0_reduced_matrices_match_closed_form():
    rng = np.random.default_rng(RNG_SEED)
    model = derive_robot()
    for _ in range(20):
        p = _random_params(rng)
        m, inertia, r, b = p[:4]
        q, V = rng.normal(size=3) * 3, rng.normal(size=2)
        M_bar, V_bar, B_bar, F_bar, eps_bar = (_dm(o) for o in model.reduced_matrices(q, V, p))
        assert np.allclose(M_bar, np.diag([m, inertia]), atol=1e-12, rtol=0)
        assert np.allclose(V_bar, 0.0, atol=1e-12)
        R = b / 2
        assert np.allclose(B_bar, np.array([[1, 1], [R, -R]]) / r, atol=1e-12, rtol=1e-14)
        c, s = np.cos(q[2]), np.sin(q[2])
        eps = p[7:10]
        assert np.allclose(eps_bar.ravel(), [c * eps[0] + s * eps[1], eps[2]], atol=1e-12)
        F = p[4:7] * np.tanh(np.array([V[0] * c, V[0] * s, V[1]]) / p[10])
        assert np.allclose(F_bar.ravel(), [c * F[0] + s * F[1], F[2]], atol=1e-12)


def test_d0_symbolic_simplification_of_mbar():
    """M̄ − diag(m, I) is zero for d = 0 (q at the CoM or the axle: both coincide)."""
    model = derive_robot(reference_offset=None)
    diff = ca.simplify(model.M_bar - ca.diag(ca.vertcat(model.p[0], model.p[1])))
    # cos² + sin² is not simplified by CasADi; evaluate the residual on a θ grid instead
    fun = ca.Function("res", [model.q, model.p], [diff])
    p = np.asarray(RobotParameters().as_vector())
    worst = max(np.max(np.abs(_dm(fun([0.0, 0.0, th], p)))) for th in np.linspace(-4, 4, 33))
    assert worst < 1e-12


@pytest.mark.parametrize("d, a", [(0.0, None), (0.15, None), (0.15, 0.0), (-0.07, 0.3), (0.2, 0.0)])
def test_constraint_is_satisfied(d, a):
    model = derive_robot(reference_offset=a)
    AS = model.A @ model.S
    fun = ca.Function("AS", [model.q, model.p], [AS])
    rng = np.random.default_rng(1)
    for _ in range(10):
        assert np.max(np.abs(_dm(fun(rng.normal(size=3) * 3, _random_params(rng, d))))) < 1e-14
    # forward speed of the axle is v: [cos θ, sin θ, 0] S = [1, 0]  (parametrisation check)
    fwd = ca.horzcat(ca.cos(model.q[2]), ca.sin(model.q[2]), 0) @ model.S
    ffun = ca.Function("fwd", [model.q, model.p], [fwd])
    out = _dm(ffun([0.1, 0.2, 0.7], _random_params(rng, d)))
    assert np.allclose(out, [[1.0, 0.0]], atol=1e-15)


def test_d0_reduced_dynamics_equal_plant():
    rng = np.random.default_rng(RNG_SEED + 1)
    model = derive_robot()
    plant = plant_model()
    for _ in range(50):
        x = np.concatenate([rng.normal(size=3) * 3, rng.normal(size=2)])
        u = rng.normal(size=2) * 3
        p = _random_params(rng)
        w = rng.normal(size=5)
        assert np.allclose(
            _dm(model.f(x, u, p, w)).ravel(), _dm(plant.f(x, u, p, w)).ravel(), atol=1e-10, rtol=0
        )
    # named call: w defaults to zero
    out = model.reduced(q=[0, 0, 0.3], V=[0.4, 0.1], tau=[1.0, 0.5], p=plant.p0)["Vdot"]
    ref = plant.rhs([0, 0, 0.3, 0.4, 0.1], [1.0, 0.5])[3:]
    assert np.allclose(_dm(out).ravel(), ref, atol=1e-12)


def _kinetic_energy_numpy(q, qdot, m, inertia, d, a):
    """T written independently: CoM velocity of the point (d − a) ahead of q."""
    th, thd = q[2], qdot[2]
    off = d - a
    vx = qdot[0] - off * np.sin(th) * thd
    vy = qdot[1] + off * np.cos(th) * thd
    return 0.5 * m * (vx * vx + vy * vy) + 0.5 * inertia * thd * thd


def _grad_qdot(q, qdot, args, h=1e-2):  # T is quadratic in q̇: central differences exact
    g = np.zeros(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        g[i] = (_kinetic_energy_numpy(q, qdot + e, *args) - _kinetic_energy_numpy(q, qdot - e, *args)) / (
            2 * h
        )
    return g


def _grad_q(q, qdot, args, h=1e-5):
    g = np.zeros(3)
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        g[i] = (_kinetic_energy_numpy(q + e, qdot, *args) - _kinetic_energy_numpy(q - e, qdot, *args)) / (
            2 * h
        )
    return g


@pytest.mark.parametrize("d, a", [(0.12, None), (0.12, 0.0), (-0.2, 0.05)])
def test_numerical_lagrange_check(d, a):
    """d/dt ∂T/∂q̇ − ∂T/∂q by finite differences equals M q̈ + V_m q̇ (d ≠ 0)."""
    rng = np.random.default_rng(7)
    model = derive_robot(reference_offset=a)
    a_num = d if a is None else a
    for _ in range(5):
        p = _random_params(rng, d)
        args = (p[0], p[1], d, a_num)
        q, qd, qdd = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        M, V_m = (_dm(o) for o in model.matrices(q, qd, p)[:2])
        h = 1e-3  # along q(t) = q + qd t + qdd t²/2, fourth-order central difference in t

        def dT_dqdot_at(t, q=q, qd=qd, qdd=qdd, args=args):
            return _grad_qdot(q + qd * t + 0.5 * qdd * t * t, qd + qdd * t, args)

        ddt = (8 * (dT_dqdot_at(h) - dT_dqdot_at(-h)) - (dT_dqdot_at(2 * h) - dT_dqdot_at(-2 * h))) / (12 * h)
        lhs = ddt - _grad_q(q, qd, args)
        assert np.allclose(lhs, M @ qdd + V_m @ qd, atol=1e-6, rtol=0)
        # M by central differences of the gradient
        M_num = np.column_stack(
            [(_grad_qdot(q, qd + e, args) - _grad_qdot(q, qd - e, args)) / 2e-3 for e in np.eye(3) * 1e-3]
        )
        assert np.allclose(M_num, M, atol=1e-6)


def test_coriolis_skew_property():
    model = derive_robot(reference_offset=0.0)
    Mdot = ca.reshape(ca.jacobian(ca.vec(model.M), model.q) @ model.qdot, 3, 3)
    N = ca.Function("N", [model.q, model.qdot, model.p], [Mdot - 2 * model.V_m])
    rng = np.random.default_rng(3)
    for _ in range(5):
        n = _dm(N(rng.normal(size=3), rng.normal(size=3), _random_params(rng, 0.2)))
        assert np.allclose(n, -n.T, atol=1e-12)


@pytest.mark.parametrize("a", [None, 0.0])
def test_offset_reduced_closed_form_and_point_invariance(a):
    """d ≠ 0: M̄ = diag(m, I_c + m d²), V̄_m = m d ω [[0, −1], [1, 0]], B̄ as for d = 0,
    whatever point q refers to."""
    d = 0.13
    model = derive_robot(reference_offset=a)
    rng = np.random.default_rng(11)
    for _ in range(10):
        p = _random_params(rng, d)
        m, inertia, r, b = p[:4]
        q, V = rng.normal(size=3), rng.normal(size=2)
        M_bar, V_bar, B_bar = (_dm(o) for o in model.reduced_matrices(q, V, p)[:3])
        assert np.allclose(M_bar, np.diag([m, inertia + m * d * d]), atol=1e-12)
        assert np.allclose(V_bar, m * d * V[1] * np.array([[0, -1], [1, 0]]), atol=1e-12)
        assert np.allclose(B_bar, np.array([[1, 1], [b / 2, -b / 2]]) / r, atol=1e-12)


@pytest.mark.parametrize("d, a", [(0.0, None), (0.1, None), (0.1, 0.0)])
def test_constrained_model_agrees_with_reduced(d, a):
    """q̈ of the KKT-solved full model equals S V̇ + Ṡ V of the reduced one."""
    model = derive_robot(reference_offset=a)
    sdot = ca.Function("sdot", [model.q, model.V, model.p], [model.S, model.S_dot])
    rng = np.random.default_rng(5)
    for _ in range(10):
        p = _random_params(rng, d)
        q, V, tau, w = rng.normal(size=3), rng.normal(size=2), rng.normal(size=2), rng.normal(size=5)
        S, Sd = (_dm(o) for o in sdot(q, V, p))
        qdot = S @ V
        Vdot = _dm(model.reduced(q, V, tau, p, w)).ravel()
        qddot, _lam = model.constrained(q, qdot, tau, p, w)
        assert np.allclose(_dm(qddot).ravel(), S @ Vdot + Sd @ V, atol=1e-10)


def test_baked_parameters():
    p = np.asarray(RobotParameters().as_vector())
    x, u, w = [0.3, -0.2, 1.1, 0.4, -0.3], [0.7, 0.2], [0.1, 0.2, 0.3, 0.4, 0.5]
    baked = derive_robot(symbolic_parameters=False)
    assert baked.f.name_in() == ["x", "u", "w"]
    assert np.allclose(_dm(baked.f(x, u, w)).ravel(), plant_model().rhs(x, u, w), atol=1e-12)
    offset = derive_robot(RobotParameters(com_offset=0.08), symbolic_parameters=False)
    p[PARAMETER_NAMES.index("com_offset")] = 0.08
    assert np.allclose(_dm(offset.f(x, u, w)), _dm(derive_robot().f(x, u, p, w)), atol=1e-13)


def test_bad_offset():
    with pytest.raises(ModelError, match="reference_offset must be finite"):
        derive_robot(reference_offset=float("inf"))
    with pytest.raises(ModelError, match="reference_offset must be a number"):
        derive_robot(reference_offset="front")


@pytest.mark.parametrize("d", [0.13, -0.2, 0.05])
def test_plant_with_com_offset_equals_lagrange_derivation(d):
    """Plant (closed form with d, q at the axle midpoint) vs the Lagrange derivation
    (reference_offset=0): ẋ agrees to 1e-10 (absolute, |ẋ| ~ 10) for random states,
    inputs, parameters and disturbances; the lumped disturbance + control acceleration
    of the plant sum to its V̇."""
    rng = np.random.default_rng(RNG_SEED + 7)
    model = derive_robot(reference_offset=0.0)
    plant = plant_model(RobotParameters(com_offset=d))
    assert plant.p0[PARAMETER_NAMES.index("com_offset")] == d
    for _ in range(30):
        x = np.concatenate([rng.normal(size=3) * 3, rng.normal(size=2)])
        u, w = rng.normal(size=2) * 3, rng.normal(size=5)
        p = _random_params(rng, d)
        ref = _dm(model.f(x, u, p, w)).ravel()
        got = _dm(plant.f(x, u, p, w)).ravel()
        assert np.allclose(got, ref, atol=1e-10, rtol=0)
        split = _dm(plant.control_acc(u, p)).ravel() + _dm(plant.disturbance(x, p, w)).ravel()
        assert np.allclose(split, got[3:], atol=1e-12, rtol=0)
    # the offset changes the dynamics (the test could fail): yaw inertia I + m d^2
    x, u = np.array([0, 0, 0, 0.5, 1.0]), np.array([1.0, -1.0])
    assert abs(plant.rhs(x, u)[4] - plant_model().rhs(x, u)[4]) > 1e-3


def _closed_form_d0(x, u, p, w):
    """The d = 0 plant exactly as it was written before com_offset existed (CasADi ops)."""
    m, inertia, r, b = p[0], p[1], p[2], p[3]
    fc, eps, vs = p[4:7], p[7:10], p[10]
    theta, v, omega = x[2], x[3], x[4]
    c, s = ca.cos(theta), ca.sin(theta)
    friction = fc * ca.tanh(ca.vertcat(v * c, v * s, omega) / vs)
    gen = friction + eps + w[0:3]
    xt_v = -(c * gen[0] + s * gen[1]) / m + w[3]
    xt_w = -gen[2] / inertia + w[4]
    acc = ca.vertcat((u[0] + u[1]) / (r * m), 0.5 * b * (u[0] - u[1]) / (r * inertia))
    return ca.vertcat(v * c, v * s, omega, acc[0] + xt_v, acc[1] + xt_w)


def test_plant_d0_is_bit_for_bit_the_closed_form():
    rng = np.random.default_rng(RNG_SEED + 8)
    plant = plant_model()
    xs, us, ps, ws = ca.SX.sym("x", 5), ca.SX.sym("u", 2), ca.SX.sym("p", 12), ca.SX.sym("w", 5)
    ref = ca.Function("ref", [xs, us, ps, ws], [_closed_form_d0(xs, us, ps, ws)])
    for _ in range(200):
        x = np.concatenate([rng.normal(size=3) * 3, rng.normal(size=2)])
        u, w, p = rng.normal(size=2) * 3, rng.normal(size=5), _random_params(rng, 0.0)
        assert np.array_equal(_dm(plant.f(x, u, p, w)), _dm(ref(x, u, p, w)))
