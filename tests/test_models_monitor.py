"""The divergence monitor: diverged or numerically invalid runs fail; valid runs pass.

Cross-checks: the RK4 stability boundary against the real root of R(z) = 1, the step-doubling
estimate against the true one-step error (CVODES at tight tolerance), fixed-step garbage
against CVODES, and bounded CVODES work.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dmeda_ctrl.config import Config, DynamicGains, default_config
from dmeda_ctrl.errors import DivergenceError, ModelError, SimulationError
from dmeda_ctrl.models.monitor import (
    MonitorOptions,
    divergence_monitor,
)
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

LINE = r"diverged at t = [0-9.e+-]+ s: .+; try --dt [0-9.e+-]+ / --method cvodes"


@pytest.mark.parametrize(
    "kwargs, duration, dt, reason",
    [
        ({"options": ClosedLoopOptions(delay=0.1)}, 1.2, 1e-3, "away from the reference"),
        ({}, 3.0, 1.0, "fixed-step RK4 is unstable"),
        ({"velocity_controller": "ga-smc", "options": ClosedLoopOptions(delay=0.1)}, 1.5, 1e-3, "away from"),
    ],
)
def test_diverging_runs_raise_one_line(kwargs, duration, dt, reason):
    loop = closed_loop(**kwargs)
    with pytest.raises(DivergenceError, match=LINE) as info:
        simulate(loop, duration, dt)
    err = info.value
    assert reason in err.reason and err.t is not None and 0.0 <= err.t <= duration
    assert "\n" not in str(err)


def test_high_gains_rk4_garbage_is_caught_and_cvodes_disagrees():
    """kv = kω = 10⁴ with a 5000 N·m limit: RK4 at 1 ms chatters (0.1–1 m of error), CVODES ~1e-5 m."""
    cfg = dataclasses.replace(default_config(), dynamic=DynamicGains(kv=1e4, komega=1e4))
    loop = closed_loop(cfg, options=ClosedLoopOptions(torque_limit=5000.0))
    garbage = simulate(loop, 10.0, 1e-3, monitor=False)
    exact = simulate(loop, 10.0, 1e-3, method="cvodes", rtol=1e-8, atol=1e-10)
    assert garbage.metrics.position_error_max > 0.05  # the wrong number the monitor must refuse
    assert exact.metrics.position_error_max < 1e-4  # the independent adaptive solver
    with pytest.raises(DivergenceError, match="fixed-step RK4 is unstable at dt = 0.001 s") as info:
        simulate(loop, 10.0, 1e-3)
    assert info.value.t == 0.0
    suggested = float(str(info.value).split("try --dt ")[1].split(" ")[0])
    assert suggested < 1e-3 * 2.8 / 10.0  # dt·ρ = 10 must come inside the region (−2.78 on the axis)


@pytest.mark.parametrize(
    "kwargs, offset, dt",
    [
        ({}, 0.0, 1e-3),
        ({"reference": "line"}, 0.5, 1e-3),
        ({"reference": "line"}, 0.0, 5e-3),  # stiff friction at ω = 0: stable, accurate enough
        ({"velocity_controller": "pso-ga-pid"}, 0.3, 1e-3),
        ({"velocity_controller": "aco-nn"}, 0.3, 1e-3),
        ({"velocity_controller": "ga-smc"}, 0.3, 1e-3),
        ({"reference": "line", "disturbance_spec": "square"}, 0.0, 1e-3),
        ({"options": ClosedLoopOptions(noise=0.2)}, 0.0, 1e-3),
        (
            {
                "config": Config(dynamic=DynamicGains(kv=5.0, komega=5.0)),
                "reference": "line",
                "options": ClosedLoopOptions(delay=0.1, eso_input="applied"),
            },
            0.5,
            1e-3,
        ),
    ],
)
def test_valid_runs_pass_the_monitor(kwargs, offset, dt):
    loop = closed_loop(**kwargs)
    res = simulate(loop, 12.0, dt, initial_offset=offset, seed=1)
    mon = res.meta["monitor"]
    assert mon["probes"] >= 2 and mon["max_step_error"] < 1e-2
    assert res.metrics.position_error_max < 1.0


def _synthetic_monitor(duration=20.0):
    loop = closed_loop(reference="line")
    return loop, divergence_monitor(loop, duration, None, method="external")


def test_growth_and_non_finite_are_detected_in_chunks():
    loop, mon = _synthetic_monitor()
    t = np.arange(0.0, 20.0, 1e-2)
    x = np.tile(loop.x0(), (t.size, 1))
    x[:, 0] = 0.5 * t  # on the line
    x[:, 3] = 0.5 + 1e-3 * np.exp(1.5 * t) * np.sin(40 * t)  # exponential speed oscillation
    with pytest.raises(DivergenceError, match="exponential growth") as info:
        for k in range(0, t.size, 50):
            mon.check_chunk(t[k : k + 50], x[k : k + 50])
    assert info.value.t < 10.0  # long before the bound (|v| > 15 m/s at t ≈ 6.6 s)
    _, calm = _synthetic_monitor()
    x[:, 3] = 0.5 + 0.3 * np.exp(-0.5 * t) * np.sin(40 * t)  # decaying: fine
    for k in range(0, t.size, 50):
        calm.check_chunk(t[k : k + 50], x[k : k + 50])
    _, nan = _synthetic_monitor()
    x[1234:, 6] = np.nan
    with pytest.raises(DivergenceError, match="non-finite state") as info:
        nan.check_chunk(t, x)
    assert info.value.t == pytest.approx(t[1234])


def test_a_chunk_must_have_one_time_per_state_row():
    """A check pairs each state with its own sample's time; mismatched rows are refused
    instead of read out of step (the sample-by-sample CVODES path once risked it)."""
    loop, mon = _synthetic_monitor()
    t = np.arange(0.0, 1.0, 0.1)
    x = np.tile(loop.x0(), (t.size, 1))
    with pytest.raises(ModelError, match="divergence monitor: 2 times for 1 state rows"):
        mon.check_chunk(t[3:5], x[3:4])
    with pytest.raises(ModelError, match="10 times for 10 state rows and 9 applied rows"):
        mon.check_chunk(t, x, np.zeros((9, 2)))
    mon.check_chunk(t[3:4], x[3:4])  # one sample, one row: fine
    mon.check_chunk(t[:0], x[:0])


@pytest.mark.parametrize(
    "column, value, message",
    [
        (3, 40.0, r"speed \|v\| = 40 m/s beyond the bound 15 m/s"),
        (3, -40.0, r"speed \|v\| = 40 m/s beyond the bound 15 m/s"),
        (4, 30.0, r"yaw rate \|omega\| = 30 rad/s beyond the bound 20 rad/s"),
        (6, 3e8, r"state 6 = 3e\+08 beyond the bound 1e\+08"),
        (6, -1.5e8, r"state 6 = -1.5e\+08 beyond the bound 1e\+08"),
    ],
)
def test_each_bound_is_named_at_its_first_violating_sample(column, value, message):
    """On the line, one state pushed beyond its bound from sample 321 on: the message names
    that bound and the time is that sample's (speed 10·0.5 + 10, yaw rate 10·0 + 20)."""
    loop, mon = _synthetic_monitor()
    t = np.arange(0.0, 5.0, 1e-2)
    x = np.tile(loop.x0(), (t.size, 1))
    x[:, 0], x[:, 3] = 0.5 * t, 0.5
    x[321:, column] = value
    with pytest.raises(DivergenceError, match=message) as info:
        mon.check_chunk(t, x)
    assert info.value.t == pytest.approx(t[321])


def test_check_sample_api_for_sample_by_sample_paths():
    loop = closed_loop(reference="circle")
    res = simulate(loop, 3.0, 1e-3, monitor=False)
    mon = divergence_monitor(loop, 3.0, 1e-3, "rk4", options=MonitorOptions(max_probes=3))
    mon.start(res.t[0], res.states[0])
    for k in range(0, res.t.size, 7):
        mon.check_sample(res.t[k], res.states[k])
    assert 1 <= mon.summary()["probes"] <= 3
    far = res.states[-1].copy()
    far[0] += 1e3
    with pytest.raises(DivergenceError, match="away from the reference"):
        mon.check_sample(3.0, far)


def test_cvodes_divergence_and_bounded_work():
    loop = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.1))  # K_f·T = 10: unstable
    with pytest.raises(DivergenceError, match="adaptive solver diverges too"):
        simulate(loop, 10.0, 1e-2, method="cvodes", initial_offset=0.5)
    stiff = closed_loop(reference="line")
    with pytest.raises(SimulationError, match="CVODES needed more than 3 steps"):
        simulate(stiff, 1.0, 0.1, method="cvodes", max_steps=3, rtol=1e-12, atol=1e-14)
    with pytest.raises(SimulationError, match=r"wall time \(limit 1e-06 s; set DMEDA_CVODES_WALL_TIME"):
        simulate(stiff, 5.0, 1e-3, method="cvodes", wall_time=1e-6)


def test_monitor_options_are_validated():
    with pytest.raises(ValueError, match="growth_factor must be > 0"):
        MonitorOptions(growth_factor=0.0)
    with pytest.raises(ValueError, match="max_probes"):
        MonitorOptions(max_probes=0)


def test_a_loop_unstable_by_its_delay_is_named_as_such():
    """The fixed-step checks pass (dt·ρ small): the message says the loop itself diverges."""
    loop = closed_loop(options=ClosedLoopOptions(delay=0.1))
    with pytest.raises(DivergenceError, match=LINE) as info:
        simulate(loop, 1.2, 1e-3)
    assert "although the fixed-step checks passed" in str(info.value)
    assert "the loop itself looks unstable" in str(info.value)
    with pytest.raises(DivergenceError) as info:  # a step problem is not blamed on the loop
        simulate(closed_loop(), 3.0, 1.0)
    assert "fixed-step RK4 is unstable" in str(info.value) and "loop itself" not in str(info.value)
