"""Second-order ESO in closed form: validated gains, the state space against the model's
``eso_rhs``, the transfer functions and bandwidth evaluated by hand, ‖K S‖∞ from the formula."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.analysis.observer_linear import (
    analytic_disturbance_bandwidth,
    control_noise_peak,
    disturbance_transfer,
    eso_gains,
    eso_statespace,
    noise_transfer,
)
from dmeda_ctrl.errors import AnalysisError, ConfigError
from dmeda_ctrl.models.eso import eso_rhs


@pytest.mark.parametrize(
    "b1,b2,match",
    [(-1.0, 110.0, "beta1 must be > 0"), (160.0, float("nan"), "beta2 must be"), (0.0, 1.0, "beta1")],
)
def test_bad_gains(b1, b2, match):
    with pytest.raises(ConfigError, match=match):
        eso_gains(b1, b2)


def test_eso_gains_from_a_bandwidth_or_from_the_gains():
    """Written against a mutation-run survivor of analysis/observer.py."""
    g = eso_gains(bandwidth=7.0, alpha=0.5, delta=0.02)
    assert (g.beta1, g.beta2, g.alpha, g.delta) == (14.0, 49.0, 0.5, 0.02)
    g = eso_gains(3.0, 5.0, alpha=0.7, delta=0.05)
    assert (g.beta1, g.beta2, g.alpha, g.delta) == (3.0, 5.0, 0.7, 0.05)
    with pytest.raises(AnalysisError, match="give either beta1/beta2 or bandwidth, not both"):
        eso_gains(None, 2.0, bandwidth=3.0)
    with pytest.raises(AnalysisError, match="both beta1 and beta2 are needed"):
        eso_gains(beta2=2.0)


@pytest.mark.parametrize("b1, b2", [(160.0, 110.0), (3.0, 20.0)])
def test_statespace_is_the_linearised_eso_rhs(b1, b2):
    """A, B of ``eso_statespace`` = ∂ż/∂(z, y, u) of the model's ``eso_rhs`` (one channel).

    Written against a mutation-run survivor of analysis/observer.py.
    """
    z, y, u = ca.SX.sym("z", 4), ca.SX.sym("y", 2), ca.SX.sym("u", 2)
    zdot = eso_rhs(z, y, u, b1, b2)
    rows = [0, 2]  # channel v: z1_v, z2_v
    A = np.asarray(ca.evalf(ca.jacobian(zdot, z)))[np.ix_(rows, rows)]
    B = np.column_stack(
        [
            np.asarray(ca.evalf(ca.jacobian(zdot, y)))[rows, 0],
            np.asarray(ca.evalf(ca.jacobian(zdot, u)))[rows, 0],
        ]
    )
    ss = eso_statespace(b1, b2)
    np.testing.assert_allclose(ss.A, A, atol=1e-12)
    np.testing.assert_allclose(ss.B, B, atol=1e-12)
    np.testing.assert_allclose(ss.C, np.eye(2), atol=0)
    np.testing.assert_allclose(ss.D, 0.0, atol=0)
    assert (
        ss.input_labels == ["y", "u"] and ss.output_labels == ["z1", "z2"] and ss.state_labels == ["z1", "z2"]
    )
    for w in (0.3, 5.0, 80.0):
        s = 1j * w
        delta = s * s + b1 * s + b2
        assert complex(disturbance_transfer(b1, b2)(s)) == pytest.approx(b2 / delta, rel=1e-12)
        assert complex(noise_transfer(b1, b2)(s)) == pytest.approx(b2 * s / delta, rel=1e-12)
        # y -> z2 of the state space is the noise transfer
        G = ss.C @ np.linalg.solve(s * np.eye(2) - ss.A, ss.B)
        assert G[1, 0] == pytest.approx(b2 * s / delta, rel=1e-10)


@pytest.mark.parametrize("dbdrop", [None, -1.0, -6.0, -3.0])
@pytest.mark.parametrize("b1, b2", [(160.0, 110.0), (2.0, 100.0), (20.0, 100.0)])
def test_analytic_bandwidth_is_where_the_gain_has_dropped(b1, b2, dbdrop):
    """Written against a mutation-run survivor of analysis/observer.py."""
    wb = analytic_disturbance_bandwidth(b1, b2, dbdrop)
    s = 1j * wb
    gain = abs(b2 / (s * s + b1 * s + b2))
    level = 1 / math.sqrt(2) if dbdrop is None else 10 ** (dbdrop / 20)
    assert gain == pytest.approx(level, rel=1e-9)


@pytest.mark.parametrize("dbdrop", [0.0, 3.0])
def test_analytic_bandwidth_needs_a_drop(dbdrop):
    """Written against a mutation-run survivor of analysis/observer.py."""
    with pytest.raises(AnalysisError, match=f"dbdrop must be negative, got {dbdrop}"):
        analytic_disturbance_bandwidth(160.0, 110.0, dbdrop)


def test_control_noise_peak_is_the_formula_evaluated_directly():
    """Written against a mutation-run survivor of analysis/observer.py."""
    for kf, b1, b2 in ((100.0, 40.0, 400.0), (10.0, 200.0, 1e4), (3.0, 2.0, 1.0)):
        w = np.logspace(-2, 5, 1500)
        s = 1j * w
        K = (kf * (s * s + b1 * s + b2) + b2 * s) / (s * (s + b1))
        assert control_noise_peak(kf, b1, b2) == pytest.approx(np.abs(K / (1 + K / s)).max(), rel=1e-9)
