"""Tests of models/disturbance.py: exact profiles, composition, channels, CLI specs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.models.disturbance import (
    DisturbanceProfile,
    acceleration,
    channel_index,
    disturbance_from_spec,
    sine,
    square_wave,
    step,
    zero,
)
from dmeda_ctrl.models.plant import DISTURBANCE_INPUT_NAMES, plant_model

AV = DISTURBANCE_INPUT_NAMES.index("accel_v")


def test_zero_profile():
    prof = zero()
    assert prof.function.name() == "disturbance"
    assert prof.function.name_in() == ["t"] and prof.function.name_out() == ["w"]
    assert np.all(prof.evaluate(3.0) == 0.0) and prof.evaluate(3.0).shape == (5,)
    assert prof.edges == () and prof.is_zero


def test_square_wave_exact_values_and_edges():
    prof = square_wave(amplitude=10.0, period=100.0, channel="accel_v", start=0.0)
    eps = 1e-9
    cases = {
        0.0: 10.0,
        25.0: 10.0,
        50.0 - eps: 10.0,
        50.0: -10.0,
        99.999: -10.0,
        100.0: 10.0,
        150.0 + eps: -10.0,
        275.0: -10.0,
        225.0: 10.0,
        -1.0: 0.0,
    }
    for t, val in cases.items():
        w = prof.evaluate(t)
        assert w[AV] == val, t  # exact: no smoothing
        assert np.all(np.delete(w, AV) == 0.0)
    assert prof.edges_until(300.0) == (0.0, 50.0, 100.0, 150.0, 200.0, 250.0, 300.0)
    assert len(prof.edges) == 73  # up to the 3600 s default horizon
    late = square_wave(amplitude=2.0, period=4.0, start=10.0)
    assert late.evaluate(9.99)[AV] == 0.0 and late.evaluate(10.0)[AV] == 2.0
    assert late.evaluate(12.0)[AV] == -2.0
    assert late.edges_until(13.0) == (10.0, 12.0)
    # the symbolic expression is discontinuous: samples on a fine grid take only ±A
    vals = prof.sample(np.linspace(0.0, 300.0, 3001))[:, AV]
    assert set(np.unique(vals)) == {-10.0, 10.0}


def test_step_sine_acceleration_and_composition():
    prof = (
        step(3.0, 2.0, "force_x")
        + sine(0.5, 0.25, "accel_omega", phase=0.1)
        + acceleration(-1.5, "accel_v")
        + square_wave(1.0, 10.0, "accel_v")
    )
    assert len(prof.parts) == 4 and "step" in prof.name
    for t in (0.0, 1.9, 2.0, 7.3):
        w = prof.evaluate(t)
        assert w[0] == (3.0 if t >= 2.0 else 0.0)
        assert w[4] == pytest.approx(0.5 * np.sin(2 * np.pi * 0.25 * t + 0.1), abs=1e-15)
        sq = 1.0 if (t % 10.0) < 5.0 else -1.0
        assert w[AV] == pytest.approx(-1.5 + sq, abs=1e-15)
    assert prof.edges_until(20.0) == (0.0, 2.0, 5.0, 10.0, 15.0, 20.0)
    assert sum([step(1.0, 0.0, 1), step(2.0, 0.0, 1)]).evaluate(1.0)[1] == 3.0
    assert (zero() + step(1.0, 1.0, 0)).name.startswith("step")


def test_expr_is_symbolic_and_feeds_the_plant():
    prof = square_wave(10.0, 100.0)
    t = ca.SX.sym("t")
    w = prof.expr(t)
    assert w.shape == (5, 1) and ca.depends_on(w, t)
    plant = plant_model()
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    base = plant.rhs(x, [0.0, 0.0], w=np.zeros(5))
    pushed = plant.rhs(x, [0.0, 0.0], w=prof.evaluate(10.0))
    assert pushed[3] - base[3] == pytest.approx(10.0, abs=1e-12)


def test_channels_by_name_and_errors():
    assert channel_index("accel_omega") == 4 and channel_index(2) == 2
    with pytest.raises(ConfigError, match="did you mean 'accel_v'"):
        square_wave(channel="accel_w")
    with pytest.raises(ConfigError, match="out of range"):
        step(1.0, 0.0, 7)
    with pytest.raises(ConfigError, match="period must be > 0"):
        square_wave(period=0.0)
    with pytest.raises(ConfigError, match="finite"):
        step(float("nan"), 0.0, 0)


def test_disturbance_from_spec():
    none = disturbance_from_spec("none")
    assert not none.constant and none.profile.is_zero
    p = none.parameter_vector(RobotParameters())
    names = RobotParameters.PARAMETER_NAMES
    assert p[names.index("disturbance_x")] == 0.0 and p[names.index("mass")] == 20.0
    const = disturbance_from_spec("constant")
    assert const.constant and const.profile.is_zero
    assert const.parameter_vector()[names.index("disturbance_theta")] == 4.5
    square = disturbance_from_spec("square")
    assert square.constant and square.profile.evaluate(60.0)[AV] == -10.0
    with pytest.raises(ConfigError, match="did you mean 'square'"):
        disturbance_from_spec("sqare")


def test_profiles_are_frozen_and_comparable():
    a, b = square_wave(), square_wave()
    assert a == b and isinstance(a, DisturbanceProfile)
    with pytest.raises(AttributeError):
        a.name = "x"
