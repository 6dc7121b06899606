"""The robot's period sweep: rows are the sampled analysis's numbers of the fastest channel,
the rule's recommendation, gains without a bandwidth, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.analysis.loops import loop_analysis
from dmeda_ctrl.analysis.sampled_robot import analyse_sampled_robot_loop
from dmeda_ctrl.analysis.sampling_robot import robot_observer_bandwidth, robot_sampling_sweep
from dmeda_ctrl.config import ESOGains
from dmeda_ctrl.errors import AnalysisError


def test_rows_and_recommendation():
    """v binds (w_gc ≈ 100 rad/s against ≈ 9 for omega); each row is analyse_sampled_robot_loop's
    v channel; the recommendation is the last period of the leading rows within 5 deg."""
    Ts = [5e-4, 1e-3, 2e-3, 4e-3]
    sw = robot_sampling_sweep(Ts, methods=("zoh", "euler"))
    cont = loop_analysis().channel("v")
    assert sw.channel == "v" and sw.name == "robot" and sw.observer_bandwidth == 40.0
    assert sw.continuous_phase_margin_deg == cont.phase_margin_deg
    for r in sw.rows:
        c = analyse_sampled_robot_loop(r.period, r.method).channel("v")
        assert r.phase_margin_deg == c.phase_margin_deg and r.gain_crossover_rad_s == c.gain_crossover_rad_s
        assert r.phase_loss_deg == cont.phase_margin_deg - c.phase_margin_deg
        assert r.omega_o_T == pytest.approx(40.0 * r.period, rel=1e-12)
    zoh = [r.phase_loss_deg for r in sw.method_rows("zoh")]
    assert zoh == sorted(zoh) and zoh[1] <= 5.0 < zoh[2]  # 2.6 deg at 1 ms, 5.2 deg at 2 ms
    assert sw.recommended_period("zoh") == 1e-3 and sw.recommendation == ("zoh", 1e-3)
    d = sw.to_dict()
    assert d["channel"] == "v" and d["recommended"]["period_s"] == 1e-3


def test_gains_without_a_bandwidth():
    """The paper's gains (β1 = 160, β2 = 110: not 2ω, ω²) have no ω_o: ω_o T is NaN and the
    default periods span 0.01 … 3 over the fastest ESO pole (159.3 rad/s)."""
    paper = ESOGains(beta1=160.0, beta2=110.0)
    assert (
        math.isnan(robot_observer_bandwidth(paper)) and robot_observer_bandwidth(ESOGains(80.0, 1600.0)) == 40
    )
    sw = robot_sampling_sweep(methods=("zoh",), eso=paper)
    fastest = 80.0 + math.sqrt(80.0**2 - 110.0)
    assert len(sw.periods) == 13 and sw.periods[0] == pytest.approx(0.01 / fastest, rel=1e-9)
    assert sw.periods[-1] == pytest.approx(3.0 / fastest, rel=1e-9)
    assert all(math.isnan(r.omega_o_T) for r in sw.rows)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"periods": []}, "the periods must be finite and > 0"),
        ({"periods": [1e-3, -1.0]}, "the periods must be finite and > 0"),
        ({"periods": [1e-3], "methods": ()}, "no discretisation method"),
        ({"periods": [1e-3], "max_phase_loss_deg": 0.0}, "the allowed phase loss must be > 0"),
        ({"periods": [1e-3], "coordinates": "wheel"}, "coordinates must be one of"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(AnalysisError, match=match):
        robot_sampling_sweep(**kwargs)


def test_periods_are_sorted():
    sw = robot_sampling_sweep([2e-3, 5e-4], methods=("tustin",))
    assert sw.periods == (5e-4, 2e-3) and np.all(np.diff([r.period for r in sw.rows]) > 0)
