"""The co-simulation benchmark (dmeda_ctrl/fmu/benchmark.py): its hand-written FMPy loop computes
what the master computes, and its arguments are checked before anything is built.  The timings
themselves are measured by ``dmeda bench fmu``, never here."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import BenchmarkError, ConfigError
from dmeda_ctrl.fmu.benchmark import cosim_benchmark, hand_loop
from dmeda_ctrl.fmu.export import build_closed_loop
from dmeda_ctrl.fmu.master import cosimulate
from dmeda_ctrl.models.disturbance import square_wave
from dmeda_ctrl.models.simulation import simulate


def test_the_hand_loop_is_the_masters_run_bitwise_and_near_the_native_loop():
    """The same FMI 2 CS plant (internal RK4 at 1 ms) and controller step: the hand loop's
    positions equal :func:`cosimulate`'s bit for bit; the native RK4 closed loop (the controller
    integrated with the plant, not held over the step) stays within 1e-4 m over 0.5 s of a
    0.25 m move."""
    loop = build_closed_loop("circle", None, disturbance=square_wave(amplitude=5.0, period=1.0, start=0.25))
    cs = cache.plant_fmu(2)
    hand = hand_loop(cs, loop, 0.5, 1e-3)
    master = cosimulate(cs, loop, 0.5, 1e-3)
    assert hand["steps"] == 500 and hand["position"].shape == (501, 2)
    assert np.array_equal(master.states[:, :2], hand["position"])
    np.testing.assert_array_equal(hand["states"], master.states[-1, :5])
    native = simulate(loop, 0.5, 1e-3, method="rk4")
    assert np.max(np.abs(native.states[:, :2] - hand["position"])) < 1e-4
    assert np.max(np.abs(hand["position"] - hand["position"][0])) > 0.2  # the robot moved
    assert hand["loop_seconds"] > 0 and hand["loop_cpu_seconds"] >= 0


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"duration": 0.0}, ConfigError, r"^duration must be > 0, got 0.0"),
        ({"step": -1e-3}, ConfigError, r"^step must be > 0, got -0.001"),
        ({"repeats": 0}, BenchmarkError, "repeats must be >= 1, got 0"),
    ],
)
def test_bad_benchmark_arguments_are_refused_before_building(kwargs, error, match):
    with pytest.raises(error, match=match):
        cosim_benchmark(peers=False, threads=0, **kwargs)
