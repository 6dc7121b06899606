"""models/mechanics.py: Christoffel/Coriolis matrix, Lagrange terms and the KKT accelerations
against a particle in polar coordinates and a particle held on a circle (closed forms)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.models.mechanics import christoffel_matrix, kkt_solution, lagrange_terms

M_PARTICLE = 2.0


def _polar():
    """A free particle in polar coordinates: T = ½ m (ṙ² + r² θ̇²)."""
    q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
    r, rdot, thdot = q[0], dq[0], dq[1]
    return q, dq, 0.5 * M_PARTICLE * (rdot**2 + r**2 * thdot**2)


def _numeric(expr, q, dq, qv, dqv):
    return np.array(ca.Function("e", [q, dq], [expr])(qv, dqv))


@pytest.mark.parametrize(("qv", "dqv"), [([1.5, 0.3], [0.4, -2.0]), ([0.2, -1.0], [-1.0, 0.5])])
def test_polar_particle_mass_matrix_and_velocity_terms(qv, dqv):
    """M = diag(m, m r²); h = C q̇ = (−m r θ̇², 2 m r ṙ θ̇); Ṁ − 2C is skew."""
    q, dq, kinetic = _polar()
    mass, h = lagrange_terms(kinetic, q, dq)
    cm = christoffel_matrix(mass, q, dq)
    r, rdot, thdot = qv[0], dqv[0], dqv[1]
    m = M_PARTICLE
    np.testing.assert_allclose(_numeric(mass, q, dq, qv, dqv), np.diag([m, m * r**2]), rtol=1e-14)
    expected_h = np.array([[-m * r * thdot**2], [2 * m * r * rdot * thdot]])
    np.testing.assert_allclose(_numeric(h, q, dq, qv, dqv), expected_h, rtol=1e-13)
    np.testing.assert_allclose(_numeric(cm @ dq, q, dq, qv, dqv), expected_h, rtol=1e-13)
    mdot = ca.jtimes(mass, q, dq)
    skew = _numeric(mdot - 2 * cm, q, dq, qv, dqv)
    np.testing.assert_allclose(skew, -skew.T, atol=1e-13)


def test_kkt_accelerations_of_a_particle_held_on_a_circle():
    """A particle at (x, y) on x² + y² = R² under gravity −g ŷ: the constraint A = (x, y)
    keeps the acceleration on the circle (A q̈ = −Ȧ q̇ = −|v|²); from m q̈ = f + Aᵀλ and
    q·q̈ = −|v|² the multiplier is λ = m (g y − |v|²) / R² (the rod's force is λ q)."""
    q, dq = ca.SX.sym("q", 2), ca.SX.sym("dq", 2)
    m, g = 1.5, 9.81
    mass = m * ca.SX.eye(2)
    a = ca.horzcat(q[0], q[1])
    rhs = ca.vertcat(0.0, -m * g)
    ddq, lam = kkt_solution(mass, a, rhs, q, dq)
    f = ca.Function("f", [q, dq], [ddq, lam])
    radius, angle, speed = 0.8, 0.7, 1.3
    qv = radius * np.array([np.cos(angle), np.sin(angle)])
    dqv = speed * np.array([-np.sin(angle), np.cos(angle)])  # tangential
    acc, mult = (np.asarray(v).ravel() for v in f(qv, dqv))
    assert qv @ acc == pytest.approx(-(speed**2), rel=1e-12)  # second derivative of the constraint
    assert mult[0] == pytest.approx(m * (g * qv[1] - speed**2) / radius**2, rel=1e-12)
    np.testing.assert_allclose(m * acc, np.array([0.0, -m * g]) + mult[0] * qv, rtol=1e-12, atol=1e-12)
    free, none = kkt_solution(mass, ca.SX(0, 2), rhs, q, dq)
    assert none.shape == (0, 1)
    np.testing.assert_allclose(
        np.array(ca.Function("g", [q, dq], [free])(qv, dqv)).ravel(), [0.0, -g], rtol=1e-14
    )
