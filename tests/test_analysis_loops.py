"""Loop-at-a-time margins: CasADi-cut loops vs the closed form, S/T identities, delay margin by Padé."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from dmeda_ctrl.analysis.loops import analytic_velocity_loop, loop_analysis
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
    assert full.channel("omega").open_loop_rhp_poles >= 1  # yaw channel open: kinematic loop unstable


def test_loop_bad_requests():
    with pytest.raises(AnalysisError, match="coordinates"):
        loop_analysis(coordinates="wheels")
    with pytest.raises(AnalysisError, match="no channel"):
        loop_analysis().channel("x")
    with pytest.raises(AnalysisError, match="v_ref must be finite"):
        loop_analysis(v_ref=float("nan"))
