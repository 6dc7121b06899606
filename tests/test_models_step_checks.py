"""models/step_checks.py: the RK4 stability region and the monitor's compiled probe.

Cross-checks: the RK4 stability boundary against the real root of R(z) = 1, the step-doubling
estimate against the true one-step error (CVODES at tight tolerance), the probe's norms against
NumPy on its own Jacobian and difference.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from dmeda_ctrl.models.evaluate import BufferedFunction
from dmeda_ctrl.models.integrators import rk4_step
from dmeda_ctrl.models.monitor import (
    rk4_amplification,
    stable_step,
)
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.step_checks import probe_function
from dmeda_ctrl.models.tracking_loop import closed_loop


def test_rk4_stability_boundary_matches_the_real_root_of_r_minus_one():
    # R > 0 on the real axis: |R| = 1 where R(z) = 1, i.e. z (1 + z/2 + z²/6 + z³/24) = 0
    roots = np.roots([1 / 24, 1 / 6, 1 / 2, 1])
    edge = float(min(r.real for r in roots if abs(r.imag) < 1e-9))
    assert edge == pytest.approx(-2.785293563, abs=1e-8)
    assert abs(rk4_amplification(edge)) == pytest.approx(1.0, abs=1e-12)
    assert stable_step(1.0, np.array([-100.0])) == pytest.approx(-edge / 100.0, rel=1e-9)
    assert stable_step(1e-3, np.array([-100.0, -5.0 + 2j])) == 1e-3  # already stable: unchanged
    # imaginary axis: the region reaches ±2√2
    assert abs(rk4_amplification(2j * math.sqrt(2))) == pytest.approx(1.0, abs=1e-12)


def test_huge_eigenvalues_overflow_silently_and_count_as_unstable():
    """kv = 1e300 gives |dt·λ| ~ 1e297: R(z) overflows to inf/nan without a numpy warning,
    and an overflowed R(z) is unstable, not stable."""
    from dmeda_ctrl.models.step_checks import unstable_modes

    eig = np.array([-1e300 + 1e300j, -1e300, -1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        amp = np.abs(rk4_amplification(1e-3 * eig))
        assert not np.isfinite(amp[:2]).any() and amp[2] == pytest.approx(abs(rk4_amplification(-1e-3)))
        assert unstable_modes(1e-3, eig).tolist() == [True, True, False]
        # the stable step is found below dt·2⁻⁵⁰ too (halving first): 2.785/1e300 within 1e-9
        assert stable_step(1e-3, np.array([-1e300])) == pytest.approx(2.785293563e-300, rel=1e-8)
        assert stable_step(1e-3, np.array([complex(-np.inf)])) == 0.0


def test_step_doubling_estimates_the_true_one_step_error():
    """16/15·(x_dt − x_dt/2,dt/2) against the exact step from CVODES (rtol 1e-12)."""
    loop = closed_loop(reference="line")
    dt, x0 = 5e-3, loop.x0(0.3)
    probe = BufferedFunction(probe_function(loop, dt, False))
    probe.args[0][:] = x0
    probe.args[2][:] = loop.p0
    _jac, diff, _stats = probe()
    one = np.asarray(rk4_step(loop.f_noisy, dt)(x0, 0.0, loop.p0, np.zeros(2))).ravel()
    exact = simulate(loop, 2 * dt, dt, method="cvodes", x0=x0, rtol=1e-13, atol=1e-15, monitor=False).states[
        1
    ]
    true_err = np.abs(one - exact)
    estimate = np.abs(diff) * 16.0 / 15.0
    big = true_err > 1e-3 * true_err.max()
    assert np.all(estimate[big] < 2.0 * true_err[big]) and np.all(estimate[big] > 0.5 * true_err[big])


def test_probe_norms_and_flags_equal_numpy_on_its_jacobian_and_difference():
    """The compiled probe's stats against NumPy on its own J and d (rel 1e-12); NaN/inf flagged."""
    loop = closed_loop(reference="line")
    probe = BufferedFunction(probe_function(loop, 5e-3, False))
    fun = probe.function
    scale = np.linspace(0.5, 3.0, loop.n_states)
    probe.args[fun.index_in("scale")][:] = scale
    probe.args[fun.index_in("p")][:] = loop.p0
    probe.args[fun.index_in("x")][:] = loop.x0(0.3) + np.linspace(0.0, 0.2, loop.n_states)
    jac, diff, stats = (r.copy() for r in probe())
    n = loop.n_states
    jm = jac.reshape(n, n, order="F")
    assert stats[0] == pytest.approx(np.abs(jm).sum(axis=1).max(), rel=1e-12)
    assert stats[1] == pytest.approx(math.sqrt(np.abs(jm @ jm).sum(axis=1).max()), rel=1e-12)
    assert stats[2] == pytest.approx(np.max(np.abs(diff) * 16.0 / 15.0 / scale), rel=1e-12)
    assert stats[2] > 0.0 and list(stats[3:]) == [1.0, 1.0]
    for bad in (math.nan, math.inf, -math.inf):
        probe.args[fun.index_in("x")][3] = bad  # the speed: every rate depends on it
        assert list(probe()[2][3:]) == [0.0, 0.0]
