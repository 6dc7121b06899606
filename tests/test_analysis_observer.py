"""Observer gain study: closed forms vs python-control, exact square-wave error vs simulation."""

from __future__ import annotations

import math
from types import SimpleNamespace

import control
import numpy as np
import pytest
from scipy import integrate, signal
from test_analysis_loops import MINUS_3DB

from dmeda_ctrl.analysis import observer as obs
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
)
from dmeda_ctrl.errors import AnalysisError, LimitError
from dmeda_ctrl.models.eso import ESOGains, design_eso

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


def test_gain_argument_errors():
    with pytest.raises(AnalysisError, match="both beta1 and beta2"):
        eso_gains(160.0)
    with pytest.raises(AnalysisError, match="not both"):
        eso_gains(1.0, 2.0, bandwidth=3.0)
    with pytest.raises(AnalysisError, match="ESOGains"):
        analyse_observer((160, 110))


# -- From the mutation run of analysis/observer.py -------------------------------------------------
# Tests written against mutants of ``analysis/observer.py`` that survived (docs/testing.rst).
#
# Independent paths: the ESO's state space against the Jacobians of the model's own
# ``eso_rhs`` (CasADi), transfer functions evaluated by hand at jω, the noise peak and H2
# norm by dense frequency grids and quadrature, the settling time from a scipy step
# response, the forward-Euler radius from the closed-form eigenvalues, ‖K S‖∞ from the
# formula evaluated in NumPy.


SHORT = SquareWaveSpec(amplitude=2.0, period=4.0, duration=8.0, edge_window=0.5, dt=0.01)


@pytest.mark.parametrize("b1, b2", [(160.0, 110.0), (4.0, 100.0), (30.0, 100.0)])
def test_order2_analysis_against_independent_numbers(b1, b2):
    """Written against a mutation-run survivor of analysis/observer.py."""
    a = analyse_observer(ESOGains(b1, b2), square_wave=SHORT)
    roots = np.roots([1.0, b1, b2])
    assert a.stable and a.stable_continuous and a.sample_time is None and a.discrete_pole_radius is None
    assert abs(a.poles[0].real) >= abs(a.poles[1].real)  # fastest first
    np.testing.assert_allclose(sorted(a.poles.real), sorted(roots.real), rtol=1e-12)
    assert a.natural_frequency == pytest.approx(math.sqrt(b2), rel=1e-12)
    assert a.damping == pytest.approx(b1 / (2 * math.sqrt(b2)), rel=1e-12)
    assert a.slowest_time_constant_s == pytest.approx(-1 / roots.real.max(), rel=1e-9)
    assert a.disturbance_bandwidth_analytic_rad_s == pytest.approx(
        analytic_disturbance_bandwidth(b1, b2), rel=1e-12
    )
    w = np.geomspace(1e-3, 1e5, 400_001)
    mag = np.abs(b2 * 1j * w / (-(w**2) + b1 * 1j * w + b2))
    assert a.noise_gain_peak == pytest.approx(mag.max(), rel=1e-6)
    assert a.noise_gain_peak_frequency_rad_s == pytest.approx(w[mag.argmax()], rel=1e-3)
    h2 = math.sqrt(
        integrate.quad(lambda x: abs(b2 * 1j * x / (-(x**2) + b1 * 1j * x + b2)) ** 2, 0, np.inf, limit=500)[
            0
        ]
        / math.pi
    )
    assert a.noise_gain_h2 == pytest.approx(h2, rel=1e-6)
    t = np.linspace(0.0, 20.0 / abs(roots.real.max()), 20_001)
    _, step = signal.step(signal.lti([b2], [1.0, b1, b2]), T=t)
    outside = np.flatnonzero(np.abs(step - 1.0) > 0.02)
    # python-control finds it on its own time grid: 3 % (a 2 % -> 1.02 threshold is 5x off)
    assert a.settling_time_2pct_s == pytest.approx(t[outside[-1]], rel=0.03)
    assert a.to_dict()["square_wave_error_max_linear"] == a.square_wave.max_outside_windows
    assert a.notes == ()


@pytest.mark.parametrize("ts", [1e-3, 0.012, 0.0126, 0.02])
def test_forward_euler_radius_and_its_boundary(ts):
    """Radius = max |1 + T λ| over the continuous poles λ; unstable (and a note) from radius 1 on.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    b1, b2 = 160.0, 110.0  # poles −159.3, −0.69: radius 1 at T = 0.01255
    a = analyse_observer(ESOGains(b1, b2), sample_time=ts, square_wave=SHORT)
    radius = np.abs(1 + ts * np.roots([1.0, b1, b2])).max()
    assert a.discrete_pole_radius == pytest.approx(radius, rel=1e-9)
    assert a.sample_time == ts and a.stable_continuous
    assert a.stable == (radius < 1.0)
    assert any("forward-Euler ESO with T=" in n for n in a.notes) == (radius >= 1.0)


def test_forward_euler_radius_exactly_one_is_unstable():
    """A double pole −50: |1 − 50 T| = 1 at T = 0.04 (radius 1: unstable), below 1 just before.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    b1, b2 = 100.0, 2500.0
    a = analyse_observer(ESOGains(b1, b2), sample_time=0.04, square_wave=SHORT)
    assert a.discrete_pole_radius == pytest.approx(1.0, abs=1e-6) and not a.stable
    b = analyse_observer(ESOGains(b1, b2), sample_time=0.0399, square_wave=SHORT)
    assert b.stable and b.discrete_pole_radius < 1.0


@pytest.mark.parametrize(
    ("b1", "b2", "stable"),
    [
        (32.0 - 2.0**-24, 255.99999904632566, False),  # here eigvals: |z|max 0.9999999963
        (32.0 - 2.0**-34, 255.9999999990687, True),  # here eigvals: |z|max 1.00000002
    ],
)
def test_the_forward_euler_verdict_is_the_exact_schur_cohn_test(b1, b2, stable):
    """A near-double pole at z = -1 (T = 0.125: every entry exact): the eigenvalues' moduli round
    to the wrong side of 1, the verdict follows the exact test (as the sampled loops' does)."""
    a = analyse_observer(ESOGains(b1, b2), sample_time=0.125, square_wave=SHORT)
    assert a.stable is stable
    assert abs(a.discrete_pole_radius - 1.0) < 1e-7  # the moduli's side of 1 depends on LAPACK
    assert any("forward-Euler ESO with T=0.125 s is unstable" in n for n in a.notes) is not stable


def test_an_order2_linear_design_is_the_closed_form_analysis():
    """Written against a mutation-run survivor of analysis/observer.py."""
    d = design_eso(2, 1.0, bandwidth=12.0)
    a, g = (
        analyse_observer(d, square_wave=SHORT),
        analyse_observer(ESOGains.from_bandwidth(12.0), square_wave=SHORT),
    )
    assert a.design is d and a.beta == (24.0, 144.0) and a.order == 2
    for key in ("noise_gain_peak", "settling_time_2pct_s", "disturbance_bandwidth_rad_s", "noise_gain_h2"):
        assert getattr(a, key) == getattr(g, key)
    d3 = design_eso(3, 1.0, bandwidth=12.0)
    a3 = analyse_observer(d3, square_wave=SHORT)
    assert a3.order == 3 and len(a3.beta) == 3 and a3.beta == pytest.approx((36.0, 432.0, 1728.0))


def test_fal_gains_are_analysed_through_the_linear_zone_gain():
    """Written against a mutation-run survivor of analysis/observer.py."""
    g = ESOGains(20.0, 100.0, alpha=0.5, delta=0.04)
    a = analyse_observer(g, square_wave=SHORT)
    assert a.beta2 == pytest.approx(100.0 / 0.2, rel=1e-12) and a.beta1 == 20.0
    assert a.natural_frequency == pytest.approx(math.sqrt(500.0), rel=1e-12)
    assert len(a.notes) == 1 and a.notes[0].startswith(
        "fal ESO (alpha=0.5, delta=0.04): linear-zone beta2 = 500"
    )


def test_sweep_columns_and_dict():
    """Written against a mutation-run survivor of analysis/observer.py."""
    sw = observer_sweep([2.0, 25.0], square_wave=SHORT, sample_time=0.1)
    d = sw.to_dict()
    assert d["parameter"] == "bandwidth" and list(d["values"]) == [2.0, 25.0]
    np.testing.assert_allclose(d["beta1"], [4.0, 50.0])
    np.testing.assert_allclose(d["beta2"], [4.0, 625.0])
    np.testing.assert_allclose(
        d["noise_gain_h2"], [4.0 / math.sqrt(8.0), 625.0 / math.sqrt(100.0)], rtol=1e-12
    )
    np.testing.assert_allclose(d["slowest_time_constant_s"], [0.5, 0.04], rtol=1e-6)
    assert d["stable"] == [True, False]  # double poles −2, −25: |1 − 0.1·2| = 0.8, |1 − 0.1·25| = 1.5
    for key in ("disturbance_bandwidth_rad_s", "noise_gain_peak", "square_wave_error_max_linear"):
        np.testing.assert_allclose(d[key], sw.column(key))
    fal = observer_sweep([5.0], alpha=0.5, delta=0.04, square_wave=SHORT).analyses[0]
    assert fal.gains.alpha == 0.5 and fal.gains.delta == 0.04
    d3 = design_eso(3, 2.0, bandwidth=1.0, nonlinear={"alpha": [1.0, 0.5, 0.25], "delta": 0.05})
    sw3 = observer_sweep([4.0], square_wave=SHORT, design=d3).analyses[0]
    assert sw3.design.order == 3 and sw3.design.b0 == 2.0 and list(sw3.design.alpha) == [1.0, 0.5, 0.25]
    assert sw3.design.beta == pytest.approx((12.0, 48.0, 64.0))  # C(3, i) ω_o^i
    assert sw3.beta == pytest.approx((12.0, 48.0 * 0.05**-0.5, 64.0 * 0.05**-0.75), rel=1e-12)  # linear zone


@pytest.mark.parametrize("bad", [[1.0, 0.0], [-2.0], [1.0, float("nan")], [float("inf")]])
def test_sweep_values_must_be_positive_and_finite(bad):
    """Written against a mutation-run survivor of analysis/observer.py."""
    with pytest.raises(AnalysisError, match="sweep values of bandwidth must be finite and > 0"):
        observer_sweep(bad)
    with pytest.raises(AnalysisError, match="sweep values of beta2 must be finite and > 0"):
        observer_grid([1.0], bad)


def test_grid_entries_are_the_single_analyses():
    """Written against a mutation-run survivor of analysis/observer.py."""
    b1s, b2s = [4.0, 30.0], [9.0, 100.0, 400.0]
    grid = observer_grid(b1s, b2s, square_wave=SHORT)
    assert list(grid["beta1"]) == b1s and list(grid["beta2"]) == b2s
    for i, b1 in enumerate(b1s):
        for j, b2 in enumerate(b2s):
            d = analyse_observer(ESOGains(b1, b2), square_wave=SHORT).to_dict()
            for key in ("disturbance_bandwidth_rad_s", "slowest_time_constant_s", "noise_gain_peak",
                        "noise_gain_h2", "square_wave_error_max_linear"):  # fmt: skip
                assert grid[key][i, j] == d[key]


def test_sweep_range_edges():
    """Written against a mutation-run survivor of analysis/observer.py."""
    np.testing.assert_array_equal(parse_sweep_range("5:5:3"), [5.0, 5.0, 5.0])
    np.testing.assert_array_equal(parse_sweep_range("2:8:1"), [2.0])
    np.testing.assert_allclose(parse_sweep_range("1:16:5"), [1, 2, 4, 8, 16], rtol=1e-12)
    for text in ("0:10:3", "1:0:3", "1:inf:3", "inf:1:3"):
        with pytest.raises(AnalysisError, match="LO and HI must be finite and > 0|LO > HI"):
            parse_sweep_range(text)
    with pytest.raises(AnalysisError, match="sweep range must be LO:HI:N, got '1:2:3:4'"):
        parse_sweep_range("1:2:3:4")
    with pytest.raises(LimitError, match="DMEDA_MAX_BATCH"):
        parse_sweep_range("1:2:100000000")


def _fake(err, h2=1.0, peak=2.0):
    return SimpleNamespace(
        square_wave=SimpleNamespace(max_outside_windows=err), noise_gain_peak=peak, noise_gain_h2=h2
    )


def test_candidate_rules_hold_at_their_thresholds():
    """Each rule is ``≤``/``≥`` its threshold: at equality it holds, just beyond it fails.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    crit = dict(velocity_gain=10.0, error_fraction=0.01, jump=20.0, separation=5.0,
                tracking_bandwidth_rad_s=2.0, min_damping=0.2, control_noise_increase=0.05)  # fmt: skip
    row = obs._candidate_row(10.0, _fake(0.2), 0.2, 10.5, crit)
    assert [row[k] for k in obs._RULES] == [True, True, True, True] and row["admissible"]
    assert (
        row["square_wave_error_linear"] == 0.2 and row["z2_noise_peak"] == 2.0 and row["z2_noise_h2"] == 1.0
    )
    assert row["tracking_loop_min_damping"] == 0.2 and row["control_noise_peak"] == 10.5
    bad = obs._candidate_row(9.999, _fake(0.2001), 0.1999, 10.5001, crit)
    assert [bad[k] for k in obs._RULES] == [False, False, False, False] and not bad["admissible"]
    one = obs._candidate_row(10.0, _fake(0.2001), 0.2, 10.5, crit)
    assert not one["admissible"] and one["rule_separation"]


def test_recommendation_over_two_candidates():
    """Written against a mutation-run survivor of analysis/observer.py."""
    rec = obs.recommend_bandwidth(candidates=(60.0, 40.0), square_wave=SHORT)
    assert rec.bandwidth == 40.0 and [r["bandwidth_rad_s"] for r in rec.table] == [40.0, 60.0]
    d = rec.to_dict()
    assert (d["bandwidth_rad_s"], d["beta1"], d["beta2"]) == (40.0, 80.0, 1600.0)
    assert d["candidates"] == list(rec.table) and d["reasons"] == list(rec.reasons) and len(rec.reasons) == 5
    crit = d["criteria"]
    assert "jump" not in crit and crit["velocity_gain"] == 100.0 and crit["v_ref"] == 0.5
    assert rec.reasons[0].startswith("speed: square-wave error outside the 0.5 s windows")
    assert "of the 4 m/s^2 edge" in rec.reasons[0]  # symmetric wave: jump 2A
    asym = obs.recommend_bandwidth(
        candidates=(40.0,),
        square_wave=SquareWaveSpec(amplitude=2.0, period=4.0, duration=8.0, edge_window=0.5, symmetric=False),
    )
    assert "of the 2 m/s^2 edge" in asym.reasons[0]


def test_eso_gains_defaults_are_the_linear_eso():
    """Without a ``fal`` shape the gains are those of a linear ESO (α = 1, δ = ESOGains' default).

    Written against a mutation-run survivor of analysis/observer.py.
    """
    assert eso_gains(3.0, 5.0) == ESOGains(beta1=3.0, beta2=5.0)
    assert eso_gains(bandwidth=7.0) == ESOGains.from_bandwidth(7.0)
    assert eso_gains(3.0, 5.0).is_linear
    assert observer_sweep([5.0], square_wave=SHORT).analyses[0].gains == ESOGains.from_bandwidth(5.0)


def test_forward_euler_radius_exactly_one_with_distinct_poles_is_unstable():
    """Poles −4 and −2 at T = 0.5: 1 + Tλ = −1 and 0, so |z|max is exactly 1 (every number
    is a power of two): marginal, not asymptotically stable.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    a = analyse_observer(ESOGains(6.0, 8.0), sample_time=0.5, square_wave=SHORT)
    assert a.discrete_pole_radius == 1.0 and not a.stable and a.stable_continuous
    assert analyse_observer(ESOGains(6.0, 8.0), sample_time=0.25, square_wave=SHORT).stable  # |z| = 0.5


@pytest.mark.parametrize("fal", [None, {"alpha": [1.0, 0.5], "delta": 0.05}])
def test_an_order2_design_with_a_linear_first_gain_is_analysed_as_its_gains(fal):
    """Such a design *is* an :class:`ESOGains` (``to_gains``): the analysis carries those gains
    and equals the analysis of the gains themselves; a higher order is the general analysis.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    d = design_eso(2, 1.0, bandwidth=12.0, nonlinear=fal)
    a = analyse_observer(d, square_wave=SHORT)
    g = analyse_observer(d.to_gains(), square_wave=SHORT)
    assert a.gains == d.to_gains() and a.design is d
    for key in ("beta1", "beta2", "natural_frequency", "damping", "noise_gain_h2", "notes"):
        assert getattr(a, key) == getattr(g, key), key
    d3 = design_eso(3, 1.0, bandwidth=12.0)
    a3 = analyse_observer(d3, square_wave=SHORT)
    assert a3.gains is None and a3.order == 3
    assert (
        a3.disturbance_bandwidth_rad_s
        == obs.analyse_design(d3, square_wave=SHORT).disturbance_bandwidth_rad_s
    )


def test_sweep_range_messages_name_the_first_problem():
    """HI = 0 is "not > 0" (not "LO > HI"); two points are LO and HI themselves.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    with pytest.raises(AnalysisError, match=r"sweep range '1:0:3': LO and HI must be finite and > 0"):
        parse_sweep_range("1:0:3")
    np.testing.assert_array_equal(parse_sweep_range("1:100:2"), [1.0, 100.0])


def test_recommendation_states_the_default_rules():
    """The default thresholds of the design rules (Recommendation): error ≤ 1 % of the edge,
    ω_o ≥ 5 × the kinematic-loop frequency, ‖K S‖∞ ≤ (1 + 0.05) K_f — as the report shows them.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    rec = obs.recommend_bandwidth(candidates=(40.0,), square_wave=SHORT)
    assert "<= 1% of the 4 m/s^2 edge" in rec.reasons[0]
    assert ">= 5 x kinematic-loop natural frequency" in rec.reasons[1]
    assert "<= (1 + 0.05) K_f = 105" in rec.reasons[3]


# -- Written against the survivors of the mutation run of analysis/observer.py ---------------------


@pytest.mark.parametrize("beta1,beta2", [(160.0, 110.0), (40.0, 400.0), (2.0, 100.0)])
def test_disturbance_bandwidth_is_the_minus_3db_point(beta1, beta2):
    """The ESO's disturbance bandwidth: |β2/(β2 − ω² + jβ1ω)| = 10^(−3/20) at ω_b, evaluated
    here by hand (not through the module's transfer function), to 1e-9.

    Written against a mutation-run survivor of analysis/observer.py.
    """
    wb = analyse_observer(ESOGains(beta1, beta2)).disturbance_bandwidth_rad_s
    assert abs(beta2 / complex(beta2 - wb**2, beta1 * wb)) == pytest.approx(MINUS_3DB, rel=1e-9)
