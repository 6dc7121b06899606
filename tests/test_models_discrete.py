"""Discrete ESO: Φ/Γ against scipy's cont2discrete, pole placement checked in exact rational
arithmetic, the Euler stability limit, current vs predictive form, convergence on an exactly
sampled plant, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.discrete import (
    discretise_eso,
    exact_characteristic_polynomial,
    map_poles,
    schur_stable,
)
from dmeda_ctrl.models.eso import design_eso

B0 = 2.5


def _chain(order):
    A = np.eye(order, k=1)
    B = np.zeros((order, 1))
    B[order - 2, 0] = B0
    return A, B


@pytest.mark.parametrize("order", [2, 3, 4])
@pytest.mark.parametrize("period", [1e-5, 1e-3, 0.05])
@pytest.mark.parametrize("method", [("zoh", "zoh"), ("tustin", "bilinear"), ("euler", "euler")])
def test_plant_matrices_match_scipy(order, period, method):
    """Closed-form Φ, Γ = scipy.signal.cont2discrete of the channel model (1e-14 relative)."""
    ours, theirs = method
    d = discretise_eso(design_eso(order, B0, bandwidth=30.0), period, ours)
    A, B = _chain(order)
    Phi, Gamma, *_ = cont2discrete((A, B, np.eye(order), np.zeros((order, 1))), period, theirs)
    np.testing.assert_allclose(d.Phi, Phi, rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(d.Gamma, Gamma.ravel(), rtol=1e-13, atol=1e-300)


@pytest.mark.parametrize("order", [2, 3, 4])
@pytest.mark.parametrize("period", [1e-5, 1e-3, 0.02])
@pytest.mark.parametrize("w", [10.0, 100.0])
@pytest.mark.parametrize("form", ["predictive", "current"])
def test_zoh_poles_at_exp_minus_bandwidth(order, period, w, form):
    """Exact characteristic polynomial of the error matrix = (z − e^{−ω_o T})^n to 1e-12 (target
    1e-9); numpy's eigenvalue-based np.poly agrees to 1e-9; poles within a multiple root's accuracy."""
    d = discretise_eso(design_eso(order, B0, bandwidth=w), period, "zoh", form)
    p = math.exp(-w * period)
    target = np.array([math.comb(order, i) * (-p) ** i for i in range(order + 1)])
    np.testing.assert_allclose(d.characteristic_polynomial(), target, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.target_polynomial(), target, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.poly(d.error_matrix()).real, target, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(d.poles()), p, atol=4 * np.finfo(float).eps ** (1 / order))
    assert d.is_stable


def _exact_zoh_gain(order, w, period):
    """Predictive zoh gain by Ackermann in exact rationals (scaled coordinates, the pole's
    ``1 − e^(−ω_o T)`` taken as the float ``−expm1(−ω_o T)``)."""
    from fractions import Fraction

    n = order
    mu = Fraction(-math.expm1(-w * period))
    phi = [
        [Fraction(1, math.factorial(j - i)) if j >= i else Fraction(0) for j in range(n)] for i in range(n)
    ]
    factor = [[phi[i][j] - (1 - mu if i == j else 0) for j in range(n)] for i in range(n)]

    def mul(a, b):
        return [[sum(a[i][k] * b[k][j] for k in range(n)) for j in range(n)] for i in range(n)]

    poly = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    for _ in range(n):
        poly = mul(poly, factor)
    rows, row = [], [Fraction(int(j == 0)) for j in range(n)]
    for _ in range(n):
        rows.append(row)
        row = [sum(row[k] * phi[k][j] for k in range(n)) for j in range(n)]
    aug = [r + [Fraction(int(i == n - 1))] for i, r in enumerate(rows)]  # O' v = e_n
    for c in range(n):  # Gauss-Jordan (O' is unit lower-triangular-like, nonsingular)
        piv = next(r for r in range(c, n) if aug[r][c] != 0)
        aug[c], aug[piv] = aug[piv], aug[c]
        aug[c] = [v / aug[c][c] for v in aug[c]]
        for r in range(n):
            if r != c and aug[r][c] != 0:
                aug[r] = [a - aug[r][c] * b for a, b in zip(aug[r], aug[c])]
    v = [aug[i][n] for i in range(n)]
    gain_s = [sum(poly[i][k] * v[k] for k in range(n)) for i in range(n)]
    return np.array([float(g) / period**i for i, g in enumerate(gain_s)])


@pytest.mark.parametrize("order", [2, 3, 4])
@pytest.mark.parametrize("period", [1e-6, 1e-5, 1e-3])
def test_zoh_gain_is_accurate_at_small_bandwidth_times_period(order, period):
    """The zoh gain equals exact-rational Ackermann to 1e-12 relative per entry, down to
    ω_o T = 2.5e-5 (the expanded polynomial p(Φ') lost the last gain to cancellation: 23 %
    at order 4, ω_o T = 2.5e-4); and L → T β as T → 0 (first order in ω_o T)."""
    w = 25.0
    design = design_eso(order, B0, bandwidth=w)
    d = discretise_eso(design, period, "zoh")
    np.testing.assert_allclose(d.L, _exact_zoh_gain(order, w, period), rtol=1e-12, atol=0)
    np.testing.assert_allclose(d.L, period * np.array(design.linear_zone_beta), rtol=order * w * period)


def test_tustin_and_distinct_poles():
    """Tustin: (1 − ω_oT/2)/(1 + ω_oT/2); explicit gains with distinct poles: zoh poles exp(s_i T)
    by eigenvalues (accurate for simple roots)."""
    d = discretise_eso(design_eso(3, B0, bandwidth=40.0), 0.01, "tustin")
    q = (1 - 0.2) / (1 + 0.2)
    np.testing.assert_allclose(d.characteristic_polynomial(), np.poly([q, q, q]), atol=1e-12)
    design = design_eso(3, B0, beta=(60.0, 1100.0, 6000.0))  # s^3 + 60 s^2 + 1100 s + 6000
    s = np.roots([1.0, 60.0, 1100.0, 6000.0])
    d = discretise_eso(design, 0.004, "zoh")
    np.testing.assert_allclose(np.sort(d.poles().real), np.sort(np.exp(s * 0.004).real), rtol=1e-10)
    np.testing.assert_allclose(map_poles(s, 0.004, "zoh"), np.exp(s * 0.004))


@pytest.mark.parametrize("order", [2, 3, 4])
def test_euler_is_the_forward_euler_observer_and_its_limit(order):
    """Euler: L = Tβ, poles 1 − ω_o T; stable below ω_o T = 2, unstable beyond (exact Schur–Cohn),
    while zoh at the same period is stable."""
    w = 50.0
    design = design_eso(order, B0, bandwidth=w)
    for wT, stable in ((1.9, True), (2.1, False), (3.0, False)):
        d = discretise_eso(design, wT / w, "euler")
        np.testing.assert_allclose(d.L, wT / w * np.array(design.beta), rtol=1e-15)
        expected = np.poly([1 - wT] * order)
        np.testing.assert_allclose(d.characteristic_polynomial(), expected, atol=1e-12)
        assert d.is_stable is stable
        assert discretise_eso(design, wT / w, "zoh").is_stable


def test_schur_stable_and_exact_polynomial():
    assert schur_stable(np.diag([0.5, -0.99]))
    assert not schur_stable(np.diag([0.5, 1.0]))  # on the circle: not strictly inside
    assert not schur_stable(np.array([[0.0, 1.0], [-1.0001, 0.0]]))  # |z| = 1.00005
    A = np.array([[1.0, 2.0, 0.0], [0.5, -1.0, 3.0], [0.0, 0.25, 2.0]])
    np.testing.assert_allclose(exact_characteristic_polynomial(A), np.poly(A), rtol=1e-13)


def test_current_form_equals_predictive_with_phi_gain():
    """Current form: L_c = Φ⁻¹ L_p and its a-priori state sequence is the predictive one."""
    design = design_eso(3, B0, bandwidth=30.0)
    dp = discretise_eso(design, 2e-3, "zoh", "predictive")
    dc = discretise_eso(design, 2e-3, "zoh", "current")
    np.testing.assert_allclose(dc.Phi @ dc.L, dp.L, rtol=1e-13)
    rng = np.random.default_rng(4)
    zp = zc = np.array([0.1, -0.2, 0.3])
    for _ in range(200):
        y, u = rng.normal(), rng.normal()
        zp = np.asarray(dp.step(zp, y, u)[0]).ravel()
        nxt, zhat = (np.asarray(v).ravel() for v in dc.step(zc, y, u))
        np.testing.assert_allclose(zhat, zc + dc.L * (y - zc[0]), rtol=1e-14, atol=1e-15)
        zc = nxt
        np.testing.assert_allclose(zc, zp, rtol=1e-9, atol=1e-12)


def test_step_is_the_stated_recursion():
    """eso_step = Φ z + Γ u + L (y − C z) (NumPy, independent of the increment form) to 1e-13."""
    d = discretise_eso(design_eso(4, B0, bandwidth=20.0), 5e-3, "tustin")
    rng = np.random.default_rng(5)
    for _ in range(20):
        z, y, u = rng.normal(size=4), rng.normal(), rng.normal()
        expect = d.Phi @ z + d.Gamma * u + d.L * (y - d.C[0] @ z)
        got, zhat = (np.asarray(v).ravel() for v in d.step(z, y, u))
        np.testing.assert_allclose(got, expect, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(zhat, z)


@pytest.mark.parametrize("form", ["predictive", "current"])
def test_observer_converges_on_an_exactly_sampled_plant(form):
    """ÿ = f + b0 u with constant f and u: zoh is exact for it, so (z1, z2, z3) → (y, ẏ, f)
    (closed-form y(t)) to 1e-7 after 300 samples at ω_o T = 0.5."""
    T, f, u = 0.01, -1.2, 0.3
    d = discretise_eso(design_eso(3, B0, bandwidth=50.0), T, "zoh", form)
    acc = f + B0 * u
    z = np.zeros(3)
    for k in range(300):
        t = k * T
        y = 0.5 + 0.2 * t + acc * t * t / 2
        z_next, zhat = (np.asarray(v).ravel() for v in d.step(z, y, u))
        z = z_next
    t = 300 * T
    truth = np.array([0.5 + 0.2 * t + acc * t * t / 2, 0.2 + acc * t, f])
    np.testing.assert_allclose(z, truth, rtol=1e-7, atol=1e-7)


def test_bad_input():
    design = design_eso(3, B0, bandwidth=30.0)
    with pytest.raises(ModelError, match="did you mean 'tustin'"):
        discretise_eso(design, 1e-3, "tustn")
    with pytest.raises(ModelError, match="form must be one of"):
        discretise_eso(design, 1e-3, "zoh", "now")
    with pytest.raises(ModelError, match="period"):
        discretise_eso(design, 0.0)
    with pytest.raises(ModelError, match="needs an ESODesign"):
        discretise_eso("eso", 1e-3)
    fal = design_eso(3, B0, bandwidth=30.0, nonlinear={"alpha": 0.5, "delta": 0.01})
    with pytest.raises(ModelError, match="needs a linear ESO"):
        discretise_eso(fal, 1e-3)
