"""analysis/observer_sim.py: the simulated square-wave error of the ESO agrees with the linear
prediction."""

from __future__ import annotations

import pytest

from dmeda_ctrl.analysis.observer import (
    SquareWaveSpec,
    square_wave_error_linear,
)
from dmeda_ctrl.models.eso import ESOGains


def test_square_wave_error_simulated_agrees_with_linear_prediction():
    from dmeda_ctrl.analysis.observer_sim import simulated_square_wave_error

    spec = SquareWaveSpec(duration=120.0)
    linear = square_wave_error_linear(160.0, 110.0, spec)
    sim, res = simulated_square_wave_error(ESOGains.paper(), duration=120.0)
    assert sim.max_outside_windows == pytest.approx(linear.max_outside_windows, rel=0.01)
    fast, _ = simulated_square_wave_error(ESOGains.from_bandwidth(20.0), duration=120.0)
    assert fast.max_outside_windows < 1e-2 * sim.max_outside_windows
