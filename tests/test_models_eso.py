"""ESO and kinematic controller: dynamics, poles, Jacobians, exact command derivative."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.config import ESOGains, KinematicGains
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.models.eso import eso_error_poles, eso_model, fal
from dmeda_ctrl.models.kinematic import kinematic_model, wrap_angle
from dmeda_ctrl.models.reference import circle_reference


def _fd_jacobian(fun, x0, h=1e-6):
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.size):
        d = np.zeros_like(x0)
        d[i] = h
        cols.append((fun(x0 + d) - fun(x0 - d)) / (2 * h))
    return np.column_stack(cols)


def test_fal_branches_and_linear_case():
    assert fal(0.3, 1.0, 0.01) == 0.3
    assert fal(0.25, 0.5, 0.01) == pytest.approx(0.5)  # |e|^α outside the zone
    assert fal(-0.25, 0.5, 0.01) == pytest.approx(-0.5)
    assert fal(0.005, 0.5, 0.01) == pytest.approx(0.005 / 0.1)  # e / δ^(1-α) inside
    e = ca.SX.sym("e")
    f = ca.Function("f", [e], [fal(e, 0.5, 0.01)])
    for v in (-0.3, -0.004, 0.002, 0.7):
        assert float(f(v)) == pytest.approx(fal(v, 0.5, 0.01), rel=1e-14)
    # continuity at |e| = δ
    assert fal(0.01 + 1e-12, 0.5, 0.01) == pytest.approx(fal(0.01, 0.5, 0.01), abs=1e-9)


def test_linear_eso_error_poles_are_roots_of_characteristic_polynomial():
    for gains in (ESOGains.paper(), ESOGains.from_bandwidth(20.0), ESOGains(beta1=30.0, beta2=50.0)):
        model = eso_model(gains)
        z, y, u = ca.SX.sym("z", 4), ca.SX.sym("y", 2), ca.SX.sym("u", 2)
        a = ca.Function("A", [z, y, u], [ca.jacobian(model.f(z, y, u), z)])
        eig = np.sort_complex(np.linalg.eigvals(np.asarray(a(np.zeros(4), np.zeros(2), np.zeros(2)))))
        roots = np.roots([1.0, gains.beta1, gains.beta2])
        expected = np.sort_complex(np.concatenate([roots, roots]))  # two identical channels
        np.testing.assert_allclose(eig, expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.sort_complex(model.poles()), np.sort_complex(roots), rtol=1e-12)
    paper = np.sort(eso_error_poles(160.0, 110.0).real)
    np.testing.assert_allclose(paper, [-159.3, -0.69], atol=0.01)  # the paper's gains: s² + 160 s + 110


def _eso_tracking(gains, d, duration):
    """Integrate v̇ = d + u(t) with the ESO alongside (cvodes, tight tolerances)."""
    model = eso_model(gains)
    s, t = ca.SX.sym("s", 6), ca.SX.sym("t")
    v, z = s[0:2], s[2:6]
    u = ca.vertcat(0.5 * ca.sin(2 * t), -0.3 * ca.cos(t))
    ode = ca.vertcat(d + u, model.f(z, v, u))
    integ = ca.integrator(
        "eso_test",
        "cvodes",
        {"x": s, "t": t, "ode": ode},
        0.0,
        [duration],
        {"reltol": 1e-10, "abstol": 1e-12},
    )
    return np.asarray(integ(x0=[0.2, -0.1, 0, 0, 0, 0])["xf"]).ravel()


def test_linear_eso_converges_to_constant_disturbance():
    d = np.array([-0.7, 2.5])
    final = _eso_tracking(ESOGains.from_bandwidth(20.0), d, 3.0)
    np.testing.assert_allclose(final[4:6], d, atol=1e-8)  # z2 -> x_t
    np.testing.assert_allclose(final[2:4], final[0:2], atol=1e-8)  # z1 -> v
    slow = _eso_tracking(ESOGains.paper(), d, 3.0)  # pole -0.69: still far after 3 s
    assert np.max(np.abs(slow[4:6] - d)) > 0.05 * np.max(np.abs(d))


def test_fal_eso_converges_near_disturbance():
    d = np.array([1.5, -1.0])
    gains = ESOGains(beta1=40.0, beta2=400.0 * 0.01**0.5, alpha=0.5, delta=0.01)
    final = _eso_tracking(gains, d, 6.0)
    np.testing.assert_allclose(final[4:6], d, atol=1e-4)


def test_eso_jacobian_matches_finite_differences():
    model = eso_model(ESOGains(beta1=40, beta2=400, alpha=0.5, delta=0.01))
    rng = np.random.default_rng(0)
    z0, y0, u0 = rng.normal(size=4), rng.normal(size=2), rng.normal(size=2)
    z = ca.SX.sym("z", 4)
    jac = ca.Function("J", [z], [ca.jacobian(model.f(z, y0, u0), z)])
    num = _fd_jacobian(lambda zz: np.asarray(model.f(zz, y0, u0)).ravel(), z0)
    np.testing.assert_allclose(np.asarray(jac(z0)), num, rtol=1e-6, atol=1e-6)


def test_bad_eso_gains_raise():
    with pytest.raises(ConfigError, match="beta1"):
        ESOGains(beta1=float("nan"), beta2=1.0)
    with pytest.raises(ConfigError, match="beta2 must be > 0"):
        ESOGains(beta1=1.0, beta2=-3.0)
    with pytest.raises(ConfigError, match="eso bandwidth"):
        ESOGains.from_bandwidth(-1.0)


def test_wrap_angle():
    np.testing.assert_allclose(
        wrap_angle(np.array([3 * math.pi - 1e-9, -3.5 * math.pi, 0.2])),
        [math.pi - 1e-9, 0.5 * math.pi, 0.2],
        atol=1e-12,
    )
    kin = kinematic_model()
    e = np.asarray(kin.errors([0, 0, 0.1], [0, 0, 0.1 + 4 * math.pi + 0.3, 0, 0, 0, 0])).ravel()
    assert e[2] == pytest.approx(0.3, abs=1e-12)


def test_symbolic_wrap_equals_the_numeric_one_and_has_slope_one():
    """The CasADi wrap (a floor) against the NumPy one on (−π, π] (both ends, many turns, 1e-12)
    and against atan2(sin a, cos a) away from the cut; its derivative is 1 (as the identity)."""
    a = ca.SX.sym("a")
    f = ca.Function("wrap", [a], [wrap_angle(a), ca.jacobian(wrap_angle(a), a)])
    angles = np.concatenate(
        [[-math.pi, math.pi, 3 * math.pi, -3 * math.pi, 0.0, -1e-12], np.linspace(-20.0, 20.0, 4001)]
    )
    got, slope = (np.asarray(v).ravel() for v in f(angles[None, :]))
    np.testing.assert_allclose(got, wrap_angle(angles), rtol=0, atol=1e-12)
    assert ((got > -math.pi) & (got <= math.pi)).all()
    inside = np.abs(np.abs(got) - math.pi) > 1e-9
    np.testing.assert_allclose(got[inside], np.arctan2(np.sin(angles), np.cos(angles))[inside], atol=1e-12)
    np.testing.assert_array_equal(slope, 1.0)


def test_kinematic_law_values_and_sign():
    kin = kinematic_model(KinematicGains())
    # robot 0.1 m to the right of a +x line reference: e_y > 0, turns left (ω_c > 0)
    vc = kin.command([0.0, -0.1, 0.0], [0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    assert vc[0] == pytest.approx(0.5)
    assert vc[1] == pytest.approx(0.5 * 50.0 * 0.1)


def test_kinematic_jacobians_match_finite_differences():
    kin = kinematic_model()
    rng = np.random.default_rng(1)
    q0 = rng.normal(size=3)
    r0 = np.concatenate([rng.normal(size=3), [0.6, 0.2, 0.1, -0.05]])
    q, r = ca.SX.sym("q", 3), ca.SX.sym("r", 7)
    jq = ca.Function("jq", [q, r], [ca.jacobian(kin.f(q, r), q)])
    jr = ca.Function("jr", [q, r], [ca.jacobian(kin.f(q, r), r)])
    num_q = _fd_jacobian(lambda qq: kin.command(qq, r0), q0)
    num_r = _fd_jacobian(lambda rr: kin.command(q0, rr), r0)
    np.testing.assert_allclose(np.asarray(jq(q0, r0)), num_q, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(np.asarray(jr(q0, r0)), num_r, rtol=1e-6, atol=1e-7)


def _unicycle(q, v, w, h):
    x, y, th = q
    if abs(w) < 1e-12:
        return np.array([x + v * h * math.cos(th), y + v * h * math.sin(th), th])
    return np.array(
        [
            x + v / w * (math.sin(th + w * h) - math.sin(th)),
            y - v / w * (math.cos(th + w * h) - math.cos(th)),
            th + w * h,
        ]
    )


def test_kinematic_rate_is_the_time_derivative_along_the_motion():
    kin = kinematic_model()
    ref = circle_reference(radius=2.0, speed=0.5)
    rng = np.random.default_rng(2)
    for _ in range(5):
        t0 = rng.uniform(0, 20)
        r0 = ref.evaluate(t0)
        q0 = r0[:3] + rng.normal(scale=0.2, size=3)
        v, w = rng.uniform(0.2, 0.8), rng.uniform(-0.5, 0.5)
        h = 1e-5
        num = (
            kin.command(_unicycle(q0, v, w, h), ref.evaluate(t0 + h))
            - kin.command(_unicycle(q0, v, w, -h), ref.evaluate(t0 - h))
        ) / (2 * h)
        exact = np.asarray(kin.rate(q0, [v, w], r0)).ravel()
        np.testing.assert_allclose(exact, num, rtol=1e-6, atol=1e-7)
