"""Discrete margins: the hold against scipy, the bilinear image against the unit circle, python-control
on it against root finding and a closed form, a pole at z = -1 refused."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from dmeda_ctrl.analysis.frequency import evaluate
from dmeda_ctrl.analysis.sampled_margins import discrete_margins, unit_circle_margins, w_plane, zoh_matrices
from dmeda_ctrl.errors import AnalysisError


def test_zoh_matrices_match_scipy():
    """Φ, Γ of one matrix exponential = scipy.signal.cont2discrete (1e-13)."""
    from scipy.signal import cont2discrete

    A = np.array([[0.0, 1.0], [-2.0, -0.4]])
    B = np.array([[0.0], [1.0]])
    Phi, Gam = zoh_matrices(A, B, 0.05)
    P2, G2, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), 0.05, "zoh")
    np.testing.assert_allclose(Phi, P2, rtol=1e-13)
    np.testing.assert_allclose(Gam, G2, rtol=1e-13)


def _integrator_loop(k, T):
    """L(z) = k T / (z − 1): the sampled integrator k/s with a hold."""
    return control.ss([[1.0]], [[1.0]], [[k * T]], [[0.0]], dt=T)


def test_w_plane_is_the_response_on_the_unit_circle():
    T = 0.01
    L = _integrator_loop(5.0, T)
    w = np.array([0.1, 1.0, 10.0, 200.0])
    direct = 5.0 * T / (np.exp(1j * w * T) - 1.0)
    np.testing.assert_allclose(evaluate(w_plane(L), 2 / T * np.tan(w * T / 2)), direct, rtol=1e-12)


def test_margins_of_a_sampled_integrator_have_a_closed_form():
    """|kT/(e^jωT − 1)| = 1 at ω_gc = (2/T) asin(kT/2); phase −90° − ω_gc T/2, so PM = 90° − ω_gc T/2
    [deg], the delay margin PM/ω_gc; python-control on the bilinear image and the root finding
    agree with it to 1e-12."""
    k, T = 5.0, 0.01
    wgc = 2 / T * math.asin(k * T / 2)
    pm = 90.0 - math.degrees(wgc * T / 2)
    gm, pm_pc, _wpc, wgc_pc, delay = discrete_margins(_integrator_loop(k, T))
    assert pm_pc == pytest.approx(pm, rel=1e-12) and wgc_pc == pytest.approx(wgc, rel=1e-12)
    assert delay == pytest.approx(math.radians(pm) / wgc, rel=1e-12)
    assert gm == pytest.approx(2.0 / (k * T), rel=1e-9)  # |L| = kT/2 at Nyquist (z = −1)
    pm_own, wgc_own = unit_circle_margins(lambda om: k * T / (np.exp(1j * om * T) - 1.0), T)
    assert pm_own == pytest.approx(pm, rel=1e-12) and wgc_own == pytest.approx(wgc, rel=1e-12)


def test_no_crossover_and_a_pole_at_minus_one():
    pm, wgc = unit_circle_margins(lambda om: np.full(np.shape(om), 0.5 + 0j), 0.01)
    assert math.isinf(pm) and math.isnan(wgc)
    with pytest.raises(AnalysisError, match="pole at z = -1"):
        w_plane(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=0.1))
