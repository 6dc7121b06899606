"""The observer gain study of any ADRC loop (analysis/loop_observer.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.analysis.linearisation import linearise_function
from dmeda_ctrl.analysis.loop_observer import (
    CANDIDATE_FACTORS,
    LoopObserverCriteria,
    loop_observer_study,
)
from dmeda_ctrl.analysis.stability_analysis import stability
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.adrc import adrc_controller
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.user_model import ControllerSpec

PLANTS = Path(__file__).parent / "fixtures" / "models" / "plants.py"


@pytest.fixture(scope="module")
def msd():
    spec = ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0)
    ml = resolve_model(f"{PLANTS}:msd", controller=spec)
    return ml, loop_observer_study(ml)


def test_candidates_rules_and_the_recommendation(msd):
    ml, s = msd
    wc = 2.0
    assert s.available and s.controller_bandwidth == wc and s.window_s == pytest.approx(0.5)
    assert [r.bandwidth for r in s.candidates] == pytest.approx([f * wc for f in CANDIDATE_FACTORS])
    c = s.criteria
    for r in s.candidates:  # each rule is what it says
        assert r.rule_speed == (r.step_error <= c.error_fraction)
        assert r.rule_separation == (r.bandwidth >= c.separation * wc * (1 - 1e-12))
        assert r.rule_damping == (r.loop_verdict != "unstable" and r.loop_min_damping >= c.min_damping)
    first = next(r for r in s.candidates if r.admissible)
    assert s.recommended is first and s.recommended.bandwidth == pytest.approx(16.0)
    assert s.current.bandwidth == pytest.approx(10.0)  # the loop's own (5 w_c)
    assert len(s.reasons) == 4 and "16" in s.reasons[1]
    # both noise gains grow with w_o: why the smallest admissible candidate is chosen
    for key in ("noise_gain_h2", "control_noise_peak"):
        col = [getattr(r, key) for r in s.candidates]
        assert all(b > a for a, b in zip(col, col[1:])), key
    d = s.to_dict()
    assert d["recommended_bandwidth_rad_s"] == pytest.approx(16.0) and len(d["candidates"]) == 13


def test_step_error_against_the_eso_simulated_by_solve_ivp(msd):
    """Independent path: the ESO Function driven by y = t²/2 (ÿ = f = 1, u = 0), integrated
    by scipy (rtol 1e-11): |z3 − 1| at t ≥ T_w against the exact matrix-exponential value."""
    ml, s = msd
    row = s.recommended
    sub = adrc_controller(ml.model, "pos", 1.0, 2.0, row.bandwidth)
    eso = sub.eso.function
    sol = solve_ivp(
        lambda t, z: np.asarray(eso(z, 0.5 * t * t, 0.0)).ravel(),
        (0.0, s.window_s + 3.0),
        np.zeros(3),
        rtol=1e-11,
        atol=1e-13,
        dense_output=True,
    )
    t = np.linspace(s.window_s, s.window_s + 3.0, 3001)
    err = np.abs(sol.sol(t)[2] - 1.0).max()
    assert err == pytest.approx(row.step_error, rel=1e-5)


def test_loop_damping_against_a_loop_closed_directly(msd):
    ml, s = msd
    for row in (s.candidates[0], s.recommended):
        loop = adrc_controller(ml.model, "pos", 1.0, 2.0, row.bandwidth)
        point = {"x": loop.x0(), "u": np.zeros(1), "p": loop.parameters.defaults}
        st = stability(linearise_function(loop.f, point), lyapunov=False)
        assert st.min_damping == pytest.approx(row.loop_min_damping, rel=1e-9)
        assert st.spectral_abscissa == pytest.approx(row.loop_abscissa, rel=1e-9)


def test_control_noise_gain_closed_form_for_a_double_integrator_limit(msd):
    """At low frequency the ESO + law acts on y like the PD part k1 (b0 = 1): ‖KS‖∞ ≥ k1 = w_c²."""
    _, s = msd
    assert all(r.control_noise_peak >= 4.0 * (1 - 1e-9) for r in s.candidates)


def test_not_available_for_a_returned_loop_or_without_eso():
    ml = resolve_model(f"{PLANTS}:msd_loop")
    s = loop_observer_study(ml)
    assert not s.available and "returned a closed loop" in s.reason
    assert s.to_dict() == {"available": False, "reason": s.reason}
    p = loop_observer_study(resolve_model(f"{PLANTS}:p_controlled_msd"))
    assert not p.available and "no ESO" in p.reason
    robot = loop_observer_study(resolve_model("robot"))  # by the same rule: a loop used as given
    assert not robot.available and "used as given" in robot.reason


def test_criteria_are_checked():
    with pytest.raises(AnalysisError, match="min_damping"):
        LoopObserverCriteria(min_damping=1.5)
    with pytest.raises(AnalysisError, match="separation"):
        LoopObserverCriteria(separation=0.0)
