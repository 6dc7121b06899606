"""analysis/stability_analysis.py: verdicts, Lyapunov certificates, damping, the reason of an
unstable loop and margins (against python-control and a Padé-delayed loop)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from dmeda_ctrl.analysis.error_models import kinematic_error_model
from dmeda_ctrl.analysis.linearisation import linearise_function
from dmeda_ctrl.analysis.model_loop import stability_reason
from dmeda_ctrl.analysis.stability_analysis import lyapunov_check, stability
from dmeda_ctrl.config import KinematicGains
from dmeda_ctrl.errors import AnalysisError


def test_stability_verdicts_and_lyapunov():
    stable = stability(kinematic_error_model(KinematicGains(), 0.5))
    assert stable.verdict == "stable" and stable.lyapunov.certified
    unstable = stability(kinematic_error_model(KinematicGains(), -0.5))  # reversing: unstable, not a crash
    assert unstable.verdict == "unstable" and not unstable.stable
    assert not lyapunov_check(kinematic_error_model(KinematicGains(), -0.5)).certified
    marginal = stability(np.array([[0.0, 1.0], [0.0, 0.0]]))
    assert marginal.verdict == "marginal"
    s = stability(np.array([[-1.0, 2.0], [-2.0, -1.0]]))
    np.testing.assert_allclose(s.damping_ratios, 1 / np.sqrt(5))
    np.testing.assert_allclose(s.natural_frequencies, np.sqrt(5))
    assert s.settling_time_2pct == pytest.approx(4.0)


def test_stability_and_margins_on_the_cartpole_adrc_loop():
    """Margins of the ADRC loop cut at the force: |L(jω_gc)| = 1 and 180° + ∠L(jω_gc) = PM
    (1e-6); the loop closed with a Padé delay of 0.9·DM is stable, of 1.1·DM unstable."""
    from dmeda_ctrl.analysis import linearise
    from dmeda_ctrl.analysis.stability_analysis import rhp_pole_count, stability, stability_margins
    from examples import cartpole

    model = cartpole.cartpole_system().derive()
    loop = cartpole.adrc_controller(model, "x", 1.0, 1.5, 8.0)
    L = cartpole._loop_transfer(loop)
    m = stability_margins(L)
    assert m.input == "F_applied" and m.output == "minus_F_command"
    gain = L(1j * m.gain_crossover_rad_s)
    assert abs(gain) == pytest.approx(1.0, rel=1e-6)
    assert 180.0 + np.degrees(np.angle(gain)) == pytest.approx(m.phase_margin_deg, rel=1e-6)
    st = stability(linearise_function(loop, {"x": np.zeros(7), "u": [0.0], "p": model.p0}, inputs=()))
    assert st.stable == m.closed_loop_stable is True
    assert st.state_names[:2] == ("x", "theta")
    for factor, stable in ((0.9, True), (1.1, False)):
        num, den = control.pade(factor * m.delay_margin_s, 6)
        closed = control.feedback(control.series(control.tf(num, den), L), 1)
        assert bool(np.all(np.real(control.poles(closed)) < 0)) is stable
    assert rhp_pole_count([1e-9, -1e-9, -3.0 + 4j, -3.0 - 4j]) == 0
    assert rhp_pole_count([0.5, -2.0]) == 1
    with pytest.raises(AnalysisError, match="name one"):
        stability_margins(linearise(model))


def test_poles_on_the_imaginary_axis_have_a_damping_of_plus_zero():
    """ζ = −Re λ / |λ| is −0.0 for Re λ = 0: reported as 0 (``analyse kinematic`` printed
    "min damping -0" for an undamped pair)."""
    import math

    st = stability(np.array([[0.0, 1.0], [-4.0, 0.0]]), lyapunov=False)
    assert st.verdict == "marginal"
    assert st.min_damping == 0.0 and math.copysign(1.0, st.min_damping) == 1.0
    assert f"{st.min_damping:.4g}" == "0"


def test_reason_of_an_unstable_loop_names_the_state():
    """The eigenvector of 0.5 is (2.5, 1) for the first A, (1, 2.5) for the second."""
    A = np.array([[0.5, 0.0], [1.0, -2.0]])
    assert stability_reason(A, stability(A)) == "unstable: pole 0.5 from x0"
    A = np.array([[-2.0, 1.0], [0.0, 0.5]])
    assert stability_reason(A, stability(A)) == "unstable: pole 0.5 from x1"
    A = np.array([[0.0, 0.0], [1.0, -2.0]])  # x0 drives x1 (a non-zero column): no "not fed back"
    assert stability_reason(A, stability(A)) == "marginally stable: pole 0 from x0"
