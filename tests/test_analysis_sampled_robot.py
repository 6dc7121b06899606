"""The robot's sampled loop: T -> 0 gives the continuous margins and poles, the crossovers
on the unit circle by direct evaluation, first-order phase loss, the delay's cost, bad input."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dmeda_ctrl.analysis.loops import loop_analysis
from dmeda_ctrl.analysis.sampled_robot import analyse_sampled_robot_loop, sampled_robot_loop
from dmeda_ctrl.config import default_config
from dmeda_ctrl.errors import AnalysisError, ModelError

CASES = [
    {},  # the default cut: velocity loops alone, acceleration coordinates
    {"coordinates": "torque"},
    {"outer_loop": True},
    {"v_ref": 0.3, "omega_ref": 0.2},
]


@pytest.mark.parametrize("case", CASES)
def test_margins_converge_to_the_continuous_ones(case):
    """At T = 1e-5 s every channel's PM is within 0.05 deg of the continuous analysis's
    (the issue's target; measured 0.03 deg: the hold's ω_gc T/2), its crossover within 1e-3."""
    cont = loop_analysis(**case)
    res = analyse_sampled_robot_loop(1e-5, **case)
    assert res.stable and [c.channel for c in res.channels] == [c.channel for c in cont.channels]
    for c, d in zip(cont.channels, res.channels):
        assert abs(d.phase_margin_deg - c.phase_margin_deg) <= 0.05, c.channel
        assert d.phase_margin_deg < c.phase_margin_deg  # sampling costs phase
        assert abs(d.gain_crossover_rad_s / c.gain_crossover_rad_s - 1) <= 1e-3, c.channel


def test_poles_converge_to_the_continuous_ones_first_order():
    """Without delay the sampled loop has the continuous loop's states; the s-plane images
    ln(z)/T of its poles approach the continuous poles as T → 0, the largest distance first
    order in T (ratio 2 ± 10 % from T = 1e-4 to 5e-5 s) and below 1 % of |p| at 5e-5 s."""
    p = np.asarray(loop_analysis().closed_loop.eigenvalues)
    worst = {}
    for T in (1e-4, 5e-5):
        s = analyse_sampled_robot_loop(T).poles_s
        assert s.size == p.size
        dist = np.array([np.abs(s - pole).min() for pole in p])
        assert np.all(dist <= 0.01 * np.abs(p)), T
        worst[T] = dist.max()
    assert 1.8 < worst[1e-4] / worst[5e-5] < 2.2


@pytest.mark.parametrize("case", [{}, {"coordinates": "torque", "outer_loop": True}])
def test_crossover_is_on_the_unit_circle_by_direct_evaluation(case):
    """L_i(e^(jω_gc T)) evaluated from the loop's matrices (no python-control, no bilinear map):
    |L| = 1 to 1e-6 and 180 deg + arg L = PM to 1e-4 deg."""
    T = 2e-3
    sl = sampled_robot_loop(T, **case)
    res = analyse_sampled_robot_loop(T, **case)
    for i, c in enumerate(res.channels):
        A, B, C = sl.channel_matrices(i)
        z = np.exp(1j * c.gain_crossover_rad_s * T)
        L = (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B))[0, 0]
        assert abs(abs(L) - 1.0) <= 1e-6, c.channel
        pm = math.degrees(np.angle(L)) + 180.0
        assert abs((pm - c.phase_margin_deg + 180.0) % 360.0 - 180.0) <= 1e-4, c.channel


def test_phase_loss_is_first_order_in_t_and_a_delay_costs_a_sample():
    """The loss of the v channel halves with T (ratio 2 ± 5 %); one sample of computation delay
    at T = 1 ms costs about ω_gc T more (±20 %)."""
    cont = loop_analysis().channel("v").phase_margin_deg
    loss = {T: cont - analyse_sampled_robot_loop(T).channel("v").phase_margin_deg for T in (2e-4, 1e-4)}
    assert 1.9 < loss[2e-4] / loss[1e-4] < 2.1
    T = 1e-3
    base = analyse_sampled_robot_loop(T).channel("v")
    late = analyse_sampled_robot_loop(T, delay_samples=1)
    extra = base.phase_margin_deg - late.channel("v").phase_margin_deg
    assert late.state_names[-2:] == ("tau_r_hist0", "tau_l_hist0")
    assert extra == pytest.approx(math.degrees(base.gain_crossover_rad_s * T), rel=0.2)


def test_an_unstable_euler_eso_is_a_result():
    """Forward-Euler ESO at ω_o T = 2.4 (β1 = 2 ω_o = 80, T = 60 ms: its error poles at
    1 − ω_o T = −1.4): the loop unstable and a note, not an error."""
    res = analyse_sampled_robot_loop(0.06, "euler")
    assert not res.observer_stable and res.verdict == "unstable"
    assert any("euler ESO is unstable" in n for n in res.notes)
    d = res.to_dict()
    assert d["sampling"]["observer_stable"] is False and d["stable"] is False


def test_bad_input():
    with pytest.raises(AnalysisError, match="coordinates must be one of"):
        sampled_robot_loop(1e-3, coordinates="wheel")
    with pytest.raises(AnalysisError, match="the frequency grid must lie in"):
        analyse_sampled_robot_loop(1e-3, omega=np.array([1.0, 1e4]))
    fal = dataclasses.replace(default_config().eso, alpha=0.5)
    with pytest.raises(ModelError, match="a fal ESO has no sampled form"):
        analyse_sampled_robot_loop(1e-3, eso=fal)
    with pytest.raises(ModelError, match="period"):
        analyse_sampled_robot_loop(-1e-3)
