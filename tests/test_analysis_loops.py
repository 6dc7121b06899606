"""Loop-at-a-time margins: CasADi-cut loops vs the closed form, S/T identities, delay margin by Padé."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from dmeda_ctrl.analysis.loops import analytic_velocity_loop, loop_analysis, rhp_pole_count
from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError


def _frictionless():
    c = default_config()
    return dataclasses.replace(c, robot=dataclasses.replace(c.robot, friction=(0.0, 0.0, 0.0)))


@pytest.fixture(scope="module")
def frictionless_loops():
    return loop_analysis(_frictionless(), eso=ESOGains.paper())


def test_cut_loop_equals_closed_form(frictionless_loops):
    La = analytic_velocity_loop(100.0, 160.0, 110.0)
    w = np.array([0.05, 0.7, 3.0, 20.0, 100.0, 1e3])
    for ch in ("v", "omega"):
        L = frictionless_loops.channel(ch).L
        np.testing.assert_allclose(L(1j * w).ravel(), La(1j * w).ravel(), rtol=1e-9)
        assert L.nstates == 3  # the other channel's states are removed (not controllable/observable)
    gm, pm, _sm, _wpc, wgc, _ = control.stability_margins(La, epsw=1e-3)
    c = frictionless_loops.channel("v")
    assert c.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert c.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-6)


def test_closed_velocity_loop_separates(frictionless_loops):
    ev = np.sort(frictionless_loops.closed_loop.eigenvalues.real)
    expected = np.sort(
        np.concatenate([[-100.0, -100.0], np.roots([1, 160, 110]), np.roots([1, 160, 110])]).real
    )
    np.testing.assert_allclose(ev, expected, rtol=1e-7)
    assert frictionless_loops.stable


def test_sensitivity_identities_and_peaks():
    res = loop_analysis(eso=ESOGains.from_bandwidth(20.0))
    w = np.logspace(-2, 4, 400)
    for c in res.channels:
        L, S, T = (np.asarray(g(1j * w)).ravel() for g in (c.L, c.S, c.T))
        np.testing.assert_allclose(S, 1 / (1 + L), rtol=1e-8)
        np.testing.assert_allclose(S + T, 1.0, atol=1e-8)
        grid = np.logspace(-3, 5, 8000)
        assert c.Ms == pytest.approx(np.abs(c.S(1j * grid)).max(), rel=1e-4)
        assert c.Mt == pytest.approx(np.abs(c.T(1j * grid)).max(), rel=1e-4)
        assert c.stability_margin == pytest.approx(1 / c.Ms)


def test_delay_margin_checked_with_pade():
    c = loop_analysis(eso=ESOGains.from_bandwidth(20.0)).channel("v")
    dm = c.delay_margin_s
    assert 0.01 < dm < 0.02  # K_f = 100: crossover near 100 rad/s, PM ~87 deg

    def closed_stable(delay):
        num, den = control.pade(delay, 8)
        Lt = c.L * control.tf(num, den)
        return bool(np.all(control.feedback(Lt, 1).poles().real < 0))

    assert closed_stable(0.9 * dm)
    assert not closed_stable(1.1 * dm)


def test_torque_cut_is_symmetric_and_outer_loop_reports_rhp_poles():
    t = loop_analysis(coordinates="torque")
    a, b = t.channel("tau_r").to_dict(), t.channel("tau_l").to_dict()
    for k in ("phase_margin_deg", "gain_crossover_rad_s", "Ms", "Mt"):
        assert a[k] == pytest.approx(b[k], rel=1e-8)
    full = loop_analysis(eso=ESOGains.paper(), outer_loop=True)
    assert full.stable
    # yaw channel open, kinematic loop closed: heading and ESO integrators (poles at 0), no RHP
    # pole (the +2.2 and +15 rad/s poles reported before were artefacts of the state reduction)
    assert full.channel("omega").open_loop_rhp_poles == 0


def test_loop_bad_requests():
    with pytest.raises(AnalysisError, match="coordinates"):
        loop_analysis(coordinates="wheels")
    with pytest.raises(AnalysisError, match="no channel"):
        loop_analysis().channel("x")
    with pytest.raises(AnalysisError, match="v_ref must be finite"):
        loop_analysis(v_ref=float("nan"))


# --------------------------------------------------------------------------- RHP pole count
def _clockwise_encirclements(L, rho: float = 5e-4, big: float = 1e6) -> int:
    """Clockwise encirclements of -1 by L(s) on the Nyquist D-contour (argument principle).

    The contour runs up the imaginary axis from -j·big to +j·big, passing the origin on a
    half circle of radius *rho* to its right (poles within *rho* of 0 count as on the axis),
    and closes through the right half plane (L is strictly proper: 1 + L -> 1 there).
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    w = np.logspace(np.log10(rho), np.log10(big), 20000)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 4001)
    s = np.concatenate([-1j * w[::-1], rho * np.exp(1j * theta), 1j * w])
    eye = np.eye(A.shape[0])
    F = np.empty(s.size, dtype=complex)
    for k in range(0, s.size, 4096):  # batched solves of (sI - A) X = B
        part = s[k : k + 4096]
        X = np.linalg.solve(part[:, None, None] * eye - A, np.broadcast_to(B, (part.size, *B.shape)))
        F[k : k + 4096] = 1.0 + (C @ X)[:, 0, 0] + D[0, 0]
    turns = (np.unwrap(np.angle(F))[-1] - np.angle(F[0])) / (2 * np.pi)  # counter-clockwise
    assert abs(turns - round(turns)) < 1e-3  # a closed, well-sampled curve
    return -round(turns)


@pytest.mark.parametrize("outer", [False, True])
@pytest.mark.parametrize("coordinates", ["acceleration", "torque"])
@pytest.mark.parametrize("eso", [None, ESOGains.paper()], ids=["recommended", "paper"])
def test_rhp_pole_count_satisfies_the_nyquist_criterion(outer, coordinates, eso):
    """P (open-loop RHP poles) must equal Z - N: Z the closed loop's RHP poles, N the clockwise
    encirclements of -1 computed independently by the argument principle on L(jω).

    The contour passes the origin at radius 5e-4: the poles within it (split integrators,
    and with the torque cut and the kinematic loop closed a pair 2e-6 ± 1e-4j, 1e-8 of the
    fastest pole off the axis) count as on the axis; a slow real pole at ±2e-3 rad/s of
    that loop lies outside and is counted by both.
    """
    res = loop_analysis(eso=eso, outer_loop=outer, coordinates=coordinates)
    for c in res.channels:
        Z = int(np.sum(control.feedback(c.L).poles().real > 1e-6))
        assert c.open_loop_rhp_poles == Z - _clockwise_encirclements(c.L), c.channel


def test_split_double_integrator_is_not_an_rhp_pole():
    """The issue's case: L_v has a double pole at 0 that rounding splits to about ±1e-6.

    The naive count (real part > 1e-9) says 1; the loop has none (closed-form denominator
    s²(s + β1)).  The argument principle on the realisation gives N = 0, and python-control's
    Nyquist count of the closed form with the paper gains agrees (N = 0, Z = 0).  Not
    python-control's count of the rounded realisation: where the split pair lands (±3.6e-7 on
    the real axis, or 2.8e-16 ± 8.5e-8j) depends on the machine's LAPACK, and with the pair
    python-control's contour gives -2 on some machines.
    """
    import warnings

    for eso in (None, ESOGains.paper()):
        c = loop_analysis(eso=eso).channel("v")
        ev = np.linalg.eigvals(c.L.A)
        assert np.sort(np.abs(ev))[1] < 1e-5  # the double pole at 0, split by rounding
        assert c.open_loop_rhp_poles == 0
        assert _clockwise_encirclements(c.L) == 0
    g = ESOGains.paper()
    exact = analytic_velocity_loop(100.0, g.beta1, g.beta2)  # paper K_f = 100
    w = np.logspace(-1, 4, 50)
    np.testing.assert_allclose(c.L(1j * w), exact(1j * w), rtol=1e-9)  # the same loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert control.nyquist_response(exact).count == 0


@pytest.mark.parametrize("kf, beta1, beta2", [(100.0, 160.0, 110.0), (100.0, 40.0, 400.0), (3.0, 2e3, 1e6)])
def test_rhp_count_of_the_closed_form_loop(kf, beta1, beta2):
    """L(s) = (...)/(s² (s + β1)): no RHP pole, whatever the realisation rounding does."""
    sys = control.ss(analytic_velocity_loop(kf, beta1, beta2))
    assert rhp_pole_count(sys.A) == 0
    assert rhp_pole_count(np.diag([-1.0, 0.0, 0.0])) == 0


def test_rhp_count_keeps_genuine_rhp_poles():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(4, 4)) + 4 * np.eye(4)
    for eig, expected in (
        ([0.0, 0.0, -80.0, 1e-3], 1),  # a slow real RHP pole beside an exact double integrator
        ([1.0, -1.0, -5.0, -6.0], 1),  # symmetric pair ±1: the mean is 0 but the modulus is not small
        ([1e-7, -80.0, -90.0, -100.0], 0),  # growth 1e9 times slower than the fastest mode: marginal
        ([1e-3, -80.0, -90.0, -100.0], 1),
        ([2.0, 3.0, -1.0, -1.0], 2),
        ([-1.0, -2.0, -3.0, -4.0], 0),
    ):
        A = V @ np.diag(eig) @ np.linalg.inv(V)
        assert rhp_pole_count(A) == expected, eig
    jordan = V @ (np.diag([0.0, 0.0, -80.0, -90.0]) + np.diag([1.0, 0.0, 0.0], 1)) @ np.linalg.inv(V)
    assert np.linalg.eigvals(jordan).real.max() > 1e-12  # split by rounding
    assert rhp_pole_count(jordan) == 0
    assert rhp_pole_count(np.zeros((0, 0))) == 0 and rhp_pole_count(np.zeros((3, 3))) == 0


@pytest.mark.parametrize("outer", [False, True])
@pytest.mark.parametrize("coordinates", ["acceleration", "torque"])
@pytest.mark.parametrize("eso", [None, ESOGains.paper()], ids=["recommended", "paper"])
def test_reduced_loop_equals_the_full_realisation(monkeypatch, outer, coordinates, eso):
    """Removing hidden states must not change L(jω) nor add poles.

    Independent path: the same loop without the reduction (all 9 states).  Tolerance: relative
    1e-9 for ω >= 1 rad/s (below, |L| ~ 1/ω³ amplifies rounding of both realisations), and
    every pole of the reduced L within 1e-3·max(1, |p|) of a pole of the full realisation.
    """
    import dmeda_ctrl.analysis.loops as loops

    reduced = loop_analysis(eso=eso, outer_loop=outer, coordinates=coordinates)
    monkeypatch.setattr(loops, "_reduce", lambda sys, tol=1e-9: sys)
    full = loop_analysis(eso=eso, outer_loop=outer, coordinates=coordinates)
    w = np.logspace(0, 4, 30)
    for r, f in zip(reduced.channels, full.channels):
        a, b = (np.asarray(c.L(1j * w)).ravel() for c in (r, f))
        np.testing.assert_allclose(a, b, rtol=1e-9)
        poles_full = np.linalg.eigvals(f.L.A)
        for p in np.linalg.eigvals(r.L.A):
            assert np.abs(poles_full - p).min() <= 1e-3 * max(1.0, abs(p)), (r.channel, p)
        assert np.all(control.feedback(r.L).poles().real < 0) == full.stable
