"""Sampled-data loop: convergence to the continuous margins, python-control (bilinear image)
against an own unit-circle evaluation, the first-order phase loss, the closed loop against the
nonlinear sampled simulation, an exact computation delay, verdicts and bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import FIXTURES

from dmeda_ctrl.analysis.model_loop import analyse_model_loop
from dmeda_ctrl.analysis.sampled_loop import analyse_sampled_loop, sampled_loop
from dmeda_ctrl.analysis.sampled_margins import unit_circle_margins, w_plane
from dmeda_ctrl.analysis.sampling import phase_loss_terms
from dmeda_ctrl.errors import AnalysisError, ModelError
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.user_model import ControllerSpec

MOTOR = str(FIXTURES.parents[1] / "examples" / "dc_motor.py") + ":motor"


@pytest.fixture(scope="module")
def cartpole():
    return resolve_model("cartpole")


@pytest.fixture(scope="module")
def motor_angle():
    return resolve_model(MOTOR, controller=ControllerSpec(output="theta", b0=2.0, controller_bandwidth=5.0))


@pytest.fixture(scope="module")
def motor_speed():
    return resolve_model(MOTOR, controller=ControllerSpec(output="omega", b0=2.0, controller_bandwidth=5.0))


@pytest.mark.parametrize("which", ["cartpole", "motor_angle", "motor_speed"])
def test_margins_converge_to_the_continuous_ones(which, request):
    """At T = 1e-5 s the sampled phase margin is within 0.05 deg of the continuous one (the
    target; measured 3e-4 to 0.021 deg), crossover, delay margin and peaks within 1e-3 relative;
    the gain margin and the phase crossover within 1e-3 relative too."""
    ml = request.getfixturevalue(which)
    (c,) = analyse_model_loop(ml).channels
    (d,) = analyse_sampled_loop(ml, 1e-5).channels
    assert abs(d.phase_margin_deg - c.phase_margin_deg) <= 0.05
    for name in ("gain_crossover_rad_s", "delay_margin_s", "Ms", "Mt"):
        assert getattr(d, name) == pytest.approx(getattr(c, name), rel=1e-3), name
    assert math.isfinite(c.gain_margin) and d.gain_margin == pytest.approx(c.gain_margin, rel=1e-3)
    assert d.phase_crossover_rad_s == pytest.approx(c.phase_crossover_rad_s, rel=1e-3)


@pytest.mark.parametrize(
    ("which", "period", "method", "rtol"),
    [
        ("cartpole", 1e-3, "zoh", 1e-9),
        ("cartpole", 0.05, "euler", 1e-9),
        ("cartpole", 0.1, "tustin", 1e-9),
        ("motor_angle", 1e-3, "zoh", 1e-9),
        ("motor_angle", 1e-5, "zoh", 3e-8),  # L(e^jwT) known to ~eps/(w T): 2.2e-6 at w = 0.01
    ],
)
def test_margins_equal_an_own_unit_circle_evaluation(which, period, method, rtol, request):
    """python-control on the bilinear image = root finding on L(e^(jωT)) evaluated from the
    plant and controller blocks (relative tolerance as stated)."""
    ml = request.getfixturevalue(which)
    (d,) = analyse_sampled_loop(ml, period, method).channels
    sl = sampled_loop(ml, period, method)
    pm, wgc = unit_circle_margins(sl.response, period)
    assert d.phase_margin_deg == pytest.approx(pm, rel=rtol)
    assert d.gain_crossover_rad_s == pytest.approx(wgc, rel=rtol)
    w = np.logspace(-2, math.log10(math.pi / period), 7)
    from dmeda_ctrl.analysis.frequency import evaluate

    full = evaluate(w_plane(_full_L(sl)), 2 / period * np.tan(w * period / 2))
    np.testing.assert_allclose(full, sl.response(w), rtol=100 * rtol)


def _full_L(sl):
    import control

    A, B, C = sl.matrices()
    return control.ss(A, B, C, np.zeros((1, 1)), dt=sl.period)


@pytest.mark.parametrize("which", ["cartpole", "motor_angle"])
@pytest.mark.parametrize("form", ["predictive", "current"])
def test_phase_loss_is_the_hold_plus_the_controller_to_first_order(which, form, request):
    """loss = hold's part + controller's part + O(T²): the relative residual is below 1e-2 at
    T = 1e-4 s (4.8e-3 measured for the motor) and falls by more than 50x from T = 1e-3 s
    (second order); the loss itself is first order (x 9 to 11 per decade)."""
    ml = request.getfixturevalue(which)
    a, b = phase_loss_terms(ml, 1e-4, "zoh", form), phase_loss_terms(ml, 1e-3, "zoh", form)
    res_a, res_b = abs(a["loss_deg"] - a["predicted_deg"]), abs(b["loss_deg"] - b["predicted_deg"])
    assert res_a <= 1e-2 * abs(a["loss_deg"])
    assert res_b >= 50 * res_a
    assert 9 <= b["loss_deg"] / a["loss_deg"] <= 11
    assert a["half_sample_deg"] == pytest.approx(math.degrees(a["gain_crossover_rad_s"] * 1e-4 / 2))


def test_a_computation_delay_costs_phase_the_observer_partly_recovers(cartpole):
    """N samples of delay cost phase margin, less than the bare ω_gc N T: the observer runs on
    the command actually applied (the delayed one) and so partly compensates (0.43° of 0.69°
    here); the delayed loop's margins equal the root finding on its own L(e^(jωT)) (1e-9)."""
    T = 2e-3
    (c0,) = analyse_sampled_loop(cartpole, T).channels
    (c2,) = analyse_sampled_loop(cartpole, T, delay_samples=2).channels
    drop = c0.phase_margin_deg - c2.phase_margin_deg
    assert 0 < drop < math.degrees(c0.gain_crossover_rad_s * 2 * T)
    pm, wgc = unit_circle_margins(sampled_loop(cartpole, T, delay_samples=2).response, T)
    assert c2.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert c2.gain_crossover_rad_s == pytest.approx(wgc, rel=1e-9)


def test_closed_loop_equals_the_sampled_simulation(cartpole):
    """The linear sampled closed loop (A − B C) against simulate_sampled (nonlinear plant, RK4
    with 20 substeps, the controller's own step) from a 1e-6 m cart offset: 1e-4 relative to the
    largest deviation over 200 samples."""
    from dmeda_ctrl.models.sampled import simulate_sampled

    T, K, dx = 0.01, 200, 1e-6
    sl = sampled_loop(cartpole, T)
    loop = cartpole.loop
    nx = sl.Phi.shape[0]
    sim = simulate_sampled(
        loop,
        sl.controller,
        K * T,
        substeps=20,
        plant_x0=np.r_[dx, np.zeros(nx - 1)],
        controller_state=np.zeros(sl.controller.n_state),
    )
    A = sl.closed_loop_matrix()
    state = np.r_[dx, np.zeros(A.shape[0] - 1)]
    lin = [state]
    for _ in range(K):
        state = A @ state
        lin.append(state)
    lin = np.array(lin)
    both = np.hstack([sim.plant_states - cartpole.x0[:nx], sim.controller_states])
    scale = np.abs(lin).max()
    assert np.abs(both - lin).max() <= 1e-4 * scale


def test_euler_beyond_its_limit_is_an_unstable_result(cartpole):
    """An Euler observer at ω_o T = 2.4 is unstable: the loop is reported, not refused."""
    res = analyse_sampled_loop(cartpole, 0.3, "euler")
    assert res.verdict == "unstable" and not res.stable and not res.observer_stable
    assert res.reason.startswith("unstable: pole z = ")
    d = res.to_dict()
    assert d["stable"] is False and d["sampling"]["observer_stable"] is False
    assert any("observer is unstable" in n for n in d["notes"])


def test_marginal_loop_names_the_uncontrolled_integrator(motor_speed):
    """The motor's angle, not fed back, is a pole at z = 1 exactly (s = 0)."""
    res = analyse_sampled_loop(motor_speed, 1e-3)
    assert res.verdict == "marginal"
    assert res.reason == "marginally stable: pole z = 1 (s = 0) from theta (not fed back)"


def test_json_keys_and_pole_planes(cartpole):
    """Same channel keys as the continuous analysis; closed_loop_poles = ln(z)/T; z = 0 -> null."""
    T = 0.02
    res = analyse_sampled_loop(cartpole, T)
    d, c = res.to_dict(), analyse_model_loop(cartpole).to_dict()
    assert set(d["channels"]["F"]) == set(c["channels"]["F"])
    for key in ("stable", "closed_loop_poles", "channels", "verdict", "reason", "damping"):
        assert key in d
    z = np.array([complex(*p) for p in d["closed_loop_poles_z"]])
    s = np.array([complex(*p) for p in d["closed_loop_poles"]])
    np.testing.assert_allclose(s, np.log(z) / T, rtol=1e-12)
    assert np.all(np.abs(z) < 1) and d["stable"] is True
    assert d["sampling"]["nyquist_rad_s"] == pytest.approx(math.pi / T)
    zero = dataclasses.replace(res, poles_z=np.array([0.5 + 0j, 0j])).to_dict()
    assert zero["closed_loop_poles"][1] == [None, 0.0]
    assert zero["closed_loop_poles"][0] == [pytest.approx(math.log(0.5) / T), 0.0]


def test_bad_input():
    robot = resolve_model("robot")
    with pytest.raises(AnalysisError, match="needs an ADRC loop"):
        analyse_sampled_loop(robot, 0.01)
    plants = FIXTURES / "models" / "plants.py"
    with pytest.raises(ModelError, match="discretise needs an ADRCLoop"):
        analyse_sampled_loop(resolve_model(f"{plants}:p_controlled_msd"), 0.01)
    ml = resolve_model("cartpole")
    with pytest.raises(ModelError, match="period"):
        analyse_sampled_loop(ml, 0.0)
    with pytest.raises(ModelError, match="method"):
        analyse_sampled_loop(ml, 0.01, "rk4")
    with pytest.raises(ModelError, match="delay_samples"):
        analyse_sampled_loop(ml, 0.01, delay_samples=65)
    with pytest.raises(AnalysisError, match="pi/T"):
        analyse_sampled_loop(ml, 0.01, omega=np.array([1.0, 400.0]))
