"""analysis/square_wave.py: the exact square-wave disturbance error of the linear ESO against
python-control's forced response and a hand-worked residual."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from dmeda_ctrl.analysis.observer import (
    SquareWaveSpec,
    disturbance_transfer,
    square_wave_error_linear,
)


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
