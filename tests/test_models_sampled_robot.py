"""Sampled robot loop: the discrete DME-DA on the continuous plant converges to the continuous
closed loop (first order in T), an unstable Euler ESO diverges, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.config import Config, ESOGains
from dmeda_ctrl.errors import DivergenceError, ModelError
from dmeda_ctrl.models.discrete_robot import discretise_dme_da
from dmeda_ctrl.models.sampled_robot import simulate_sampled_robot, unstable_eso_hint
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop


def _difference(loop, T):
    s = simulate_sampled_robot(loop, discretise_dme_da(T, config=loop.config), 5.0, substeps=1)
    c = np.asarray(simulate(loop, duration=5.0, dt=T).states)
    assert s.u.shape == (2500 if T == 2e-3 else 5000, 2) and s.y.shape == s.u.shape[:1] + (5,)
    return np.max(np.abs(s.plant_states[:, :2] - c[:, :2]))


def test_converges_to_the_continuous_closed_loop():
    """Circle, constant paper disturbance: positions ≤ 1e-5 m from the continuous loop (same RK4
    step) at T = 1 ms, halving with T (ratio 2 ± 0.2)."""
    loop = closed_loop(reference="circle")
    e2, e1 = _difference(loop, 2e-3), _difference(loop, 1e-3)
    assert e1 <= 1e-5 and 1.8 <= e2 / e1 <= 2.2


def test_unstable_euler_observer_diverges():
    cfg = Config(eso=ESOGains.from_bandwidth(40.0))
    loop = closed_loop(cfg, reference="line")
    c = discretise_dme_da(0.06, "euler", config=cfg)  # ω_o T = 2.4 > 2
    assert not c.observer.is_stable
    with pytest.raises(DivergenceError, match="sampled robot loop diverged at t = "):
        simulate_sampled_robot(loop, c, 60.0)
    assert discretise_dme_da(0.06, "zoh", config=cfg).observer.is_stable


def test_the_unstable_eso_hint_names_the_method_and_period_only_when_unstable():
    cfg = Config(eso=ESOGains.from_bandwidth(40.0))
    hint = "; the discrete ESO is unstable (euler at --period 0.06 s): try --method zoh"
    assert unstable_eso_hint(discretise_dme_da(0.06, "euler", config=cfg)) == hint
    assert unstable_eso_hint(discretise_dme_da(0.06, "zoh", config=cfg)) == ""


def test_bad_input():
    c = discretise_dme_da(1e-3)
    with pytest.raises(ModelError, match="no delay states"):
        simulate_sampled_robot(closed_loop(options=ClosedLoopOptions(delay=0.05)), c, 1.0)
    with pytest.raises(ModelError, match="shorter than one sample"):
        simulate_sampled_robot(closed_loop(), c, 1e-4)


def test_sampled_robot_result_is_the_track_result_at_the_samples():
    """The SimulationResult of a sampled run: its states, the held torque applied, and tracking
    metrics within 5 % of the continuous loop's at T = 1 ms (measured 4 % at T = 2 ms)."""
    from dmeda_ctrl.models.sampled_robot import sampled_robot_result

    loop = closed_loop(reference="circle")
    ctrl = discretise_dme_da(1e-3, config=loop.config)
    run = simulate_sampled_robot(loop, ctrl, 3.0, substeps=1)
    res = sampled_robot_result(loop, ctrl, run, {"period": 1e-3})
    assert np.array_equal(res.states[:, :5], run.plant_states) and res.meta == {"period": 1e-3}
    assert np.array_equal(res.torques[:-1], run.u) and np.array_equal(res.torque_commands, res.torques)
    cont = simulate(loop, duration=3.0, dt=1e-3)
    for key in ("position_error_max", "position_error_rms", "disturbance_estimate_error_max"):
        assert getattr(res.metrics, key) == pytest.approx(getattr(cont.metrics, key), rel=0.05)
    with pytest.raises(ModelError, match="needs the DME-DA loop"):
        sampled_robot_result(closed_loop(velocity_controller="pso-ga-pid"), ctrl, run, {})
