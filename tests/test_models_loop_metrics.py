"""models/loop_metrics.py: step-response metrics against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.errors import AnalysisError
from dmeda_ctrl.models.loop_metrics import step_metrics


def test_first_order_step_closed_forms():
    """y = r (1 - e^-t): rise ln 9, settling ln 50, IAE = ∫ r e^-t, ITAE = ∫ t r e^-t (to 1e-6)."""
    t = np.linspace(0.0, 30.0, 300_001)
    r = 2.0
    y = r * (1.0 - np.exp(-t))
    u = np.exp(-t)
    m = step_metrics(t, y, r, u)
    assert m.step == r and m.overshoot_percent == 0.0
    assert m.rise_time_s == pytest.approx(math.log(9.0), abs=1e-6)
    # the first sample inside the 2 % band for good: ln 50 rounded up to the grid (1e-4 s)
    assert m.settling_time_s == pytest.approx(math.log(50.0), abs=1e-4)
    assert m.iae == pytest.approx(r * (1 - math.exp(-30.0)), rel=1e-8)
    assert m.itae == pytest.approx(r * (1 - 31.0 * math.exp(-30.0)), rel=1e-8)
    assert m.control_effort == pytest.approx(0.5, rel=1e-8) and m.control_peak == 1.0
    assert m.estimation_error_max is None and m.final_error == pytest.approx(r * math.exp(-30.0))


def test_underdamped_overshoot_and_downward_step():
    """2nd order, ζ = 0.5: overshoot 100 exp(-πζ/√(1-ζ²)) = 16.3 %; a step down mirrors it."""
    zeta, wn = 0.5, 2.0
    t = np.linspace(0.0, 20.0, 200_001)
    wd = wn * math.sqrt(1 - zeta**2)
    s = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    up = step_metrics(t, 1.0 + 3.0 * s, 4.0, s)
    down = step_metrics(t, 1.0 - 3.0 * s, -2.0, s)
    assert up.overshoot_percent == pytest.approx(expected, rel=1e-6)
    assert down.overshoot_percent == pytest.approx(expected, rel=1e-6) and down.step == -3.0
    assert up.rise_time_s == pytest.approx(down.rise_time_s, rel=1e-12)
    assert up.settling_time_s == pytest.approx(down.settling_time_s, rel=1e-12)


def test_not_reached_and_no_step():
    t = np.linspace(0.0, 1.0, 11)
    slow = step_metrics(t, 0.5 * t, 1.0, np.zeros(11))
    assert slow.rise_time_s is None and slow.settling_time_s is None  # y reaches only 0.5
    flat = step_metrics(t, np.ones(11), 1.0, np.zeros(11), np.full(11, -0.25), np.zeros(11))
    assert flat.rise_time_s is None and flat.settling_time_s is None and flat.overshoot_percent is None
    assert flat.estimation_error_max == 0.25 and flat.output_estimation_error_max == 0.0


@pytest.mark.parametrize(
    "args, message",
    [
        (([0.0], [0.0], 1.0, [0.0]), "at least 2 samples"),
        (([0.0, 0.0], [0.0, 1.0], 1.0, [0.0, 0.0]), "increasing times"),
        (([0.0, 1.0], [0.0, np.nan], 1.0, [0.0, 0.0]), "y has non-finite samples"),
        (([0.0, 1.0], [0.0, 1.0], 1.0, [0.0]), "u has 1 samples, expected 2"),
        (([0.0, 1.0], [0.0, 1.0], np.inf, [0.0, 0.0]), "reference must be finite"),
    ],
)
def test_bad_series(args, message):
    with pytest.raises(AnalysisError, match=message):
        step_metrics(*args)
