"""analysis/error_models.py: the tracking-error models (kinematic and full loop) against closed forms,
the rotating-frame form, the nonlinear error dynamics and models.simulation."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
import scipy.linalg
from conftest import sorted_poles
from scipy.integrate import solve_ivp

from dmeda_ctrl.analysis.error_models import (
    kinematic_error_function,
    kinematic_error_model,
    straight_line_kinematic_poles,
    tracking_error_loop,
    tracking_error_model,
)
from dmeda_ctrl.analysis.stability_analysis import stability
from dmeda_ctrl.config import ESOGains, KinematicGains, default_config
from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.robot_loops import robot_loop


@pytest.mark.parametrize("v_ref", [0.2, 0.5, 1.0, 2.0])
def test_straight_line_kinematic_poles_known_answer(v_ref):
    gains = KinematicGains()
    lin = kinematic_error_model(gains, v_ref)
    expected = sorted_poles(
        np.concatenate(([-gains.kx], np.roots([1.0, v_ref * gains.ktheta, v_ref**2 * gains.ky])))
    )
    np.testing.assert_allclose(sorted_poles(lin.eigenvalues), expected, rtol=1e-9)
    np.testing.assert_allclose(
        sorted_poles(straight_line_kinematic_poles(gains, v_ref)), expected, rtol=1e-12
    )


def test_kinematic_error_model_is_heading_invariant_and_matches_rotating_frame_form():
    g = KinematicGains(kx=1.5, ky=20.0, ktheta=4.0)
    vr, wr = 0.5, 0.25
    A0 = kinematic_error_model(g, vr, wr, heading=0.0).A
    A1 = kinematic_error_model(g, vr, wr, heading=2.3).A
    np.testing.assert_allclose(A0, A1, atol=1e-12)
    expected = np.array([[-g.kx, wr, 0.0], [-wr, 0.0, vr], [0.0, -vr * g.ky, -vr * g.ktheta]])
    np.testing.assert_allclose(A0, expected, atol=1e-12)


def test_kinematic_linear_response_matches_nonlinear_for_small_errors():
    f = kinematic_error_function(KinematicGains(), 0.5)
    lin = kinematic_error_model(KinematicGains(), 0.5)
    t = np.linspace(0.0, 4.0, 41)

    def discrepancy(e0):
        sol = solve_ivp(
            lambda _t, e: np.asarray(f(e, np.zeros(2))).ravel(), (0, 4), e0, t_eval=t, rtol=1e-12, atol=1e-16
        )
        linear = np.array([scipy.linalg.expm(lin.A * tk) @ e0 for tk in t])
        return np.abs(sol.y.T - linear).max()

    e0 = np.array([1e-3, -2e-3, 1e-3])
    big, small = discrepancy(e0), discrepancy(e0 / 10)
    # state tolerance: within 2 % of the initial error at |e0| = 2 mm ...
    assert big < 0.02 * np.abs(e0).max()
    # ... and the remainder is second order: 10x smaller errors -> ~100x smaller discrepancy
    assert 1 / 200 < small / big < 1 / 50


def test_full_loop_linear_model_matches_models_simulation_for_small_offset():
    from dmeda_ctrl.models.simulation import simulate
    from dmeda_ctrl.models.tracking_loop import closed_loop

    config = default_config()
    lin = tracking_error_model(config)
    loop = closed_loop(config, reference="line")
    offset = 1e-5  # keeps |omega| well inside the friction linear zone v_s = 0.01
    x0 = loop.x0(initial_offset=offset)
    x0[7:9] = tracking_error_loop(config).x0[7:9]  # ESO starts on the steady-state disturbance
    res = simulate(loop, 6.0, dt=1e-2, method="cvodes", x0=x0, rtol=1e-10, atol=1e-14)
    dx0 = np.zeros(9)
    dx0[1] = -offset  # left offset -> e_y = -offset
    predicted = np.array([scipy.linalg.expm(lin.A * tk) @ dx0 for tk in res.t - res.t[0]])
    err = np.abs(res.errors[:, 1] - predicted[:, 1]).max()
    assert np.abs(res.errors[:, 1]).max() > 0.5 * offset
    assert err < 0.02 * offset, f"linear vs nonlinear lateral error differ by {err:.3g} m"


def test_full_loop_with_friction_small_signal_instability_band_is_reported():
    # a mid-range ESO bandwidth lags the linearised yaw friction: unstable, reported as such
    st = stability(tracking_error_model(eso=ESOGains.from_bandwidth(5.0)), lyapunov=False)
    assert st.verdict == "unstable" and st.spectral_abscissa > 0
    cfg = default_config()
    cfg0 = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, friction=(0.0, 0.0, 0.0)))
    st0 = stability(tracking_error_model(cfg0, eso=ESOGains.from_bandwidth(5.0)), lyapunov=False)
    assert st0.verdict == "stable"  # without friction: separation, kinematic poles + ESO + K_f poles
    expected = np.concatenate(
        (straight_line_kinematic_poles(cfg0.kinematic, 0.5), [-5, -5, -5, -5, -100, -100])
    )
    np.testing.assert_allclose(np.sort(st0.eigenvalues.real), np.sort(expected.real), rtol=1e-5, atol=1e-6)


def test_full_loop_step_response_matches_models_simulation():
    from dmeda_ctrl.models.disturbance import step
    from dmeda_ctrl.models.simulation import simulate
    from dmeda_ctrl.models.tracking_loop import closed_loop

    config = default_config()
    lin = tracking_error_model(config)  # inputs w = (force_x, force_y, force_theta, accel_v, accel_omega)
    amp = 1e-3  # m/s^2 added on the v channel at t = 0: small enough to stay linear
    loop = closed_loop(config, reference="line", disturbance_spec=step(amp, 0.0, "accel_v"))
    x0 = loop.x0()
    x0[7:9] = tracking_error_loop(config).x0[7:9]
    res = simulate(loop, 3.0, dt=1e-2, method="cvodes", x0=x0, rtol=1e-10, atol=1e-14)
    sys = lin.to_statespace()
    t = res.t - res.t[0]
    resp = control.forced_response(sys[:, 3], T=t, U=amp * np.ones_like(t))
    y = resp.outputs  # (9, N) deviations from the steady state
    # z2_v follows the added acceleration; compare the estimate and the velocity deviation
    z2_sim = res.z2[:, 0] - x0[7]
    assert np.abs(z2_sim - y[7]).max() < 0.02 * amp
    assert np.abs(z2_sim[-1] - amp) < 0.02 * amp
    v_sim = res.states[:, 3] - 0.5
    assert np.abs(v_sim - y[3]).max() < 0.02 * np.abs(y[3]).max() + 1e-12


@pytest.mark.parametrize("outer", [False, True])
def test_the_analysis_error_loop_is_the_loop_with_its_parameters_bound(outer):
    """tracking_error_loop is robot_loop with p = p0: f and the cut equal bit for bit at a
    perturbed point, the same layout, operating point and input matrix; its refusals are
    AnalysisErrors."""
    loop = robot_loop(v_ref=0.6, omega_ref=0.2, heading=0.4, outer_loop=outer)
    el = tracking_error_loop(None, 0.6, 0.2, 0.4, outer_loop=outer)
    assert el.states == loop.states and el.state_names == loop.states.names and el.outer_loop is outer
    np.testing.assert_array_equal(el.x0, loop.x0)
    np.testing.assert_array_equal(el.input_matrix, loop.input_matrix)
    rng = np.random.default_rng(5)
    x, u, tau = loop.x0 + 0.1 * rng.standard_normal(loop.states.size), rng.standard_normal(5), [0.3, -0.1]
    np.testing.assert_array_equal(el.f(x, u), loop.f(x, u, loop.p0))
    for a, b in zip(el.open_f(x, tau, u), loop.cut(x, tau, u, loop.p0), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(AnalysisError, match="v_ref"):
        tracking_error_loop(v_ref=float("nan"))
    with pytest.raises(AnalysisError, match="no-such-controller"):
        tracking_error_loop(controller="no-such-controller")
