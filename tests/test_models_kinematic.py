"""Tests of ``models/kinematic.py``: the tracking errors, the Kanayama law and the angle wrap."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from conftest import fd_jacobian

from dmeda_ctrl.config import KinematicGains
from dmeda_ctrl.models.kinematic import kinematic_model, reference_rate, wrap_angle
from dmeda_ctrl.models.reference import circle_reference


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
    num_q = fd_jacobian(lambda qq: kin.command(qq, r0), q0)
    num_r = fd_jacobian(lambda rr: kin.command(q0, rr), r0)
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


# -- Written against the survivors of the mutation run of models/kinematic.py ----------------------


# --------------------------------------------------------------------------- kinematic law
def _wrap(a: float) -> float:
    """(−π, π] by hand."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    w = w + 2.0 * math.pi if w <= 0.0 else w
    return w - math.pi


def test_wrap_angle_maps_both_ends_to_pi():
    """(−π, π]: −π and π (and their 2π shifts) give +π; just above −π stays.

    Written against a mutation-run survivor of models/kinematic.py.
    """
    got = wrap_angle(np.array([-math.pi, math.pi, 3 * math.pi, -3 * math.pi, -math.pi + 1e-9]))
    np.testing.assert_allclose(got, [math.pi] * 4 + [-math.pi + 1e-9], rtol=0, atol=1e-12)


def test_tracking_errors_and_kanayama_law_match_a_hand_evaluation():
    """Kills the sign and operator mutants of tracking_errors and kinematic_law, which the
    Jacobian tests (CasADi vs finite differences of the same formula) cannot see: random
    poses and references against the formulas written out here with math, to 1e-12.

    e = R(θ)ᵀ (p_r − p), e_θ = wrap(θ_r − θ);  v_c = v_r cos e_θ + k_x e_x,
    ω_c = ω_r + v_r (k_y e_y + k_θ sin e_θ), with distinct gains so swaps show.

    Written against a mutation-run survivor of models/kinematic.py.
    """
    kx, ky, kth = 1.3, 7.0, 2.2
    kin = kinematic_model(KinematicGains(kx=kx, ky=ky, ktheta=kth))
    rng = np.random.default_rng(5)
    for _ in range(20):
        x, y, th = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-7, 7)
        xr, yr, thr = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-7, 7)
        vr, wr = rng.uniform(-1, 1), rng.uniform(-1, 1)
        ref = [xr, yr, thr, vr, wr, rng.normal(), rng.normal()]
        c, s = math.cos(th), math.sin(th)
        ex, ey = c * (xr - x) + s * (yr - y), -s * (xr - x) + c * (yr - y)
        eth = _wrap(thr - th)
        e = np.asarray(kin.errors([x, y, th], ref)).ravel()
        np.testing.assert_allclose(e, [ex, ey, eth], rtol=0, atol=1e-12)
        vc = kin.command([x, y, th], ref)
        expected = [vr * math.cos(eth) + kx * ex, wr + vr * (ky * ey + kth * math.sin(eth))]
        np.testing.assert_allclose(vc, expected, rtol=0, atol=1e-12)


def test_reference_rate_is_the_derivative_of_a_consistent_reference():
    """ṙef of a circle (a kinematically consistent reference) against central differences of
    the sampled reference, h = 1e-5, to 1e-8; numeric (DM) input gives a DM with zeros in the
    last two entries.

    Written against a mutation-run survivor of models/kinematic.py.
    """
    ref = circle_reference(radius=1.5, speed=0.7)
    h = 1e-5
    for t in (0.3, 2.0, 5.5):
        r0 = ref.evaluate(t)
        rate = reference_rate(ca.DM(r0))
        assert isinstance(rate, ca.DM) and rate.shape == (7, 1)
        numeric = (ref.evaluate(t + h) - ref.evaluate(t - h)) / (2 * h)
        np.testing.assert_allclose(np.asarray(rate).ravel()[:5], numeric[:5], rtol=0, atol=1e-8)
        np.testing.assert_array_equal(np.asarray(rate).ravel()[5:], [0.0, 0.0])
    sym = ca.SX.sym("r", 7)
    f = ca.Function("rate", [sym], [reference_rate(sym)])
    r = np.array([0.1, -0.2, 0.7, 0.5, -0.3, 0.25, 0.125])
    expected = [0.5 * math.cos(0.7), 0.5 * math.sin(0.7), -0.3, 0.25, 0.125, 0.0, 0.0]
    np.testing.assert_allclose(np.asarray(f(r)).ravel(), expected, rtol=0, atol=1e-15)


def test_kinematic_model_refuses_other_gain_objects():
    """Written against a mutation-run survivor of models/kinematic.py."""
    with pytest.raises(TypeError, match="gains must be KinematicGains, got dict"):
        kinematic_model({"kx": 1.0})  # type: ignore[arg-type]
