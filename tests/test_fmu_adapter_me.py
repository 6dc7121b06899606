"""Tests of dmeda_ctrl/fmu/adapter_me.py."""

from __future__ import annotations

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np


def test_model_exchange_derivatives_of_both_versions_are_the_kinematics():
    """FMI 2 (``fmi2GetDerivatives``) and FMI 3 (``fmi3GetContinuousStateDerivatives``) give
    the same ẋ, and its kinematic rows are the closed form ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω
    (1e-12)."""
    x = np.array([0.1, 0.2, 0.7, 0.5, 0.3])
    rows = []
    for fmi in (2, 3):
        a = cache.plant_adapter(fmi, "ME", inputs={"tau_r": 0.3, "tau_l": -0.1})
        a.set_time(0.2)
        a.set_states(x)
        rows.append(a.get_derivatives().copy())
        assert np.array_equal(a.get_states(), x) and not a.completed_step()
        assert a.event_iteration().terminate is False
        a.close()
    assert np.max(np.abs(rows[0] - rows[1])) < 1e-12
    closed = [x[3] * np.cos(x[2]), x[3] * np.sin(x[2]), x[4]]
    assert np.max(np.abs(rows[0][:3] - closed)) < 1e-12
    assert abs(rows[0][3]) > 1e-3 and abs(rows[0][4]) > 1e-3  # the torques drive v and ω
