"""Observer gain study: closed forms vs python-control, exact square-wave error vs simulation."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from dmeda_ctrl.analysis.observer import (
    SquareWaveSpec,
    analyse_observer,
    analytic_disturbance_bandwidth,
    control_noise_peak,
    disturbance_transfer,
    eso_gains,
    noise_transfer,
    observer_grid,
    observer_sweep,
    parse_sweep_range,
    recommend_bandwidth,
    square_wave_error_linear,
)
from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.errors import AnalysisError, ConfigError

GAINS = [(160.0, 110.0), (40.0, 400.0), (2.0, 100.0), (0.5, 3.0), (300.0, 2.5e4)]


@pytest.mark.parametrize("beta1,beta2", GAINS)
def test_disturbance_bandwidth_equals_analytic_minus_3db(beta1, beta2):
    a = analyse_observer(ESOGains(beta1, beta2))
    assert a.disturbance_bandwidth_rad_s == pytest.approx(
        analytic_disturbance_bandwidth(beta1, beta2), rel=1e-8
    )
    assert a.disturbance_bandwidth_analytic_rad_s == pytest.approx(a.disturbance_bandwidth_rad_s, rel=1e-8)
    # the textbook half-power form (c = 1) is where |G| = 1/sqrt(2) exactly
    wb = analytic_disturbance_bandwidth(beta1, beta2, dbdrop=None)
    g = abs(complex(np.squeeze(disturbance_transfer(beta1, beta2)(1j * wb))))
    assert g == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    wn, zeta = math.sqrt(beta2), beta1 / (2 * math.sqrt(beta2))
    assert wb == pytest.approx(
        wn * math.sqrt(1 - 2 * zeta**2 + math.sqrt((1 - 2 * zeta**2) ** 2 + 1)), rel=1e-14
    )


@pytest.mark.parametrize("beta1,beta2", GAINS)
def test_noise_gains_closed_forms(beta1, beta2):
    a = analyse_observer(ESOGains(beta1, beta2))
    G = noise_transfer(beta1, beta2)
    w = np.logspace(-3, 6, 20001)
    mag = np.abs(G(1j * w))
    assert mag.max() == pytest.approx(a.noise_gain_peak, rel=1e-5)
    assert a.noise_gain_peak == pytest.approx(beta2 / beta1, rel=1e-14)
    assert w[np.argmax(mag)] == pytest.approx(math.sqrt(beta2), rel=1e-3)
    assert control.norm(G, 2) == pytest.approx(a.noise_gain_h2, rel=1e-9)


def test_paper_gains_are_slow_and_marked_numbers():
    a = analyse_observer(ESOGains.paper())
    poles = np.sort(a.poles.real)
    np.testing.assert_allclose(poles, [-159.3095202, -0.6904798], rtol=1e-7)
    assert a.slowest_time_constant_s == pytest.approx(1 / 0.6904797644, rel=1e-9)
    assert a.damping == pytest.approx(160 / (2 * math.sqrt(110)))
    assert a.disturbance_bandwidth_rad_s < 0.7
    fast = analyse_observer(ESOGains.from_bandwidth(20.0))
    assert fast.disturbance_bandwidth_rad_s > 18 * a.disturbance_bandwidth_rad_s


def test_square_wave_error_linear_matches_python_control_forced_response():
    spec = SquareWaveSpec(duration=160.0, dt=1e-3)
    exact = square_wave_error_linear(160.0, 110.0, spec)
    t = np.arange(0.0, spec.duration, spec.dt)
    u = spec.value(t)
    resp = control.forced_response(disturbance_transfer(160.0, 110.0), T=t, U=u)
    err = np.abs(resp.outputs - u)
    mask = spec.outside_windows(t)
    assert err[mask].max() == pytest.approx(exact.max_outside_windows, rel=2e-3)
    # known answer: a 2A = 20 m/s^2 edge, 2 s later, through the dominant pole
    p_slow, p_fast = -0.6904797644, -159.3095202
    residual = (p_fast * math.exp(p_slow * 2) - p_slow * math.exp(p_fast * 2)) / (p_fast - p_slow)
    assert exact.max_outside_windows == pytest.approx(20 * residual, rel=1e-3)


def test_square_wave_error_simulated_agrees_with_linear_prediction():
    from dmeda_ctrl.analysis.observer_sim import simulated_square_wave_error

    spec = SquareWaveSpec(duration=120.0)
    linear = square_wave_error_linear(160.0, 110.0, spec)
    sim, res = simulated_square_wave_error(ESOGains.paper(), duration=120.0)
    assert sim.max_outside_windows == pytest.approx(linear.max_outside_windows, rel=0.01)
    fast, _ = simulated_square_wave_error(ESOGains.from_bandwidth(20.0), duration=120.0)
    assert fast.max_outside_windows < 1e-2 * sim.max_outside_windows


def test_fal_studied_through_linear_zone_gain():
    g = ESOGains(160.0, 110.0, alpha=0.5, delta=0.01)
    a = analyse_observer(g)
    assert a.beta2 == pytest.approx(110.0 * 0.01**-0.5)
    np.testing.assert_allclose(np.sort(a.poles.real), np.sort(np.roots([1, 160.0, a.beta2]).real), rtol=1e-12)
    assert any("fal" in n for n in a.notes)


def test_discrete_observer_instability_is_reported_not_raised():
    a = analyse_observer(ESOGains.paper(), sample_time=0.02)  # |1 - 0.02*159.3| > 1
    assert a.stable_continuous and not a.stable
    assert a.discrete_pole_radius > 1
    assert analyse_observer(ESOGains.paper(), sample_time=1e-3).stable


def test_sweep_and_grid():
    sw = observer_sweep([1.0, 10.0, 100.0])
    bw = sw.column("disturbance_bandwidth_rad_s")
    assert np.all(np.diff(bw) > 0)
    np.testing.assert_allclose(sw.column("noise_gain_peak"), [0.5, 5.0, 50.0])
    grid = observer_grid([10.0, 160.0], [110.0, 400.0, 1000.0])
    assert grid["noise_gain_peak"].shape == (2, 3)
    assert grid["noise_gain_peak"][1, 0] == pytest.approx(110 / 160)


def test_recommendation_rules():
    rec = recommend_bandwidth()
    row = next(r for r in rec.table if r["bandwidth_rad_s"] == rec.bandwidth)
    assert row["admissible"] and rec.gains == ESOGains.from_bandwidth(rec.bandwidth)
    smaller = [r for r in rec.table if r["bandwidth_rad_s"] < rec.bandwidth]
    assert smaller and not any(r["admissible"] for r in smaller)
    assert rec.bandwidth == 40.0  # with the paper's robot and gains (see the report for the reasons)
    with pytest.raises(AnalysisError, match="no candidate"):
        recommend_bandwidth(min_damping=0.99)
    # control noise: K_f dominates until omega_o approaches K_f
    assert control_noise_peak(100.0, 40.0, 400.0) == pytest.approx(100.0, rel=1e-3)
    assert control_noise_peak(100.0, 200.0, 1e4) > 110.0


@pytest.mark.parametrize(
    "text,match",
    [
        ("1:10", "LO:HI:N"),
        ("a:b:c", "numbers"),
        ("10:1:3", "LO > HI"),
        ("1:10:0", "N must be"),
        ("-1:10:3", "> 0"),
        ("1:nan:3", "finite"),
    ],
)
def test_sweep_range_errors(text, match):
    with pytest.raises(AnalysisError, match=match):
        parse_sweep_range(text)


def test_sweep_range_values():
    np.testing.assert_allclose(parse_sweep_range("1:100:3"), [1.0, 10.0, 100.0])
    with pytest.raises(AnalysisError, match="empty sweep"):
        observer_sweep([])


@pytest.mark.parametrize(
    "b1,b2,match",
    [(-1.0, 110.0, "beta1 must be > 0"), (160.0, float("nan"), "beta2 must be"), (0.0, 1.0, "beta1")],
)
def test_bad_gains(b1, b2, match):
    with pytest.raises(ConfigError, match=match):
        eso_gains(b1, b2)


def test_gain_argument_errors():
    with pytest.raises(AnalysisError, match="both beta1 and beta2"):
        eso_gains(160.0)
    with pytest.raises(AnalysisError, match="not both"):
        eso_gains(1.0, 2.0, bandwidth=3.0)
    with pytest.raises(AnalysisError, match="ESOGains"):
        analyse_observer((160, 110))
