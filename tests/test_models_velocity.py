"""Velocity controllers (``models/velocity.py``): the registry and the model's size checks."""

from __future__ import annotations

import casadi as ca
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.velocity import (
    VelocityControllerModel,
    available_velocity_controllers,
    get_velocity_controller,
    velocity_controller_model,
)


def test_registry_and_unknown_controller():
    assert available_velocity_controllers()[0] == "dme-da"
    ctrl = get_velocity_controller("dme-da")
    assert ctrl.param_names == ("kv", "komega") and ctrl.n_states == 0 and ctrl.uses_eso
    with pytest.raises(ModelError, match=r"unknown controller 'foo'; valid controllers: dme-da"):
        get_velocity_controller("foo")


def test_velocity_controller_model_validates_sizes():
    xc, y, vc, dvc, z, k = (
        ca.SX.sym(n, s) for n, s in (("xc", 1), ("y", 2), ("vc", 2), ("dvc", 2), ("z", 4), ("k", 0))
    )
    bad = ca.Function("velocity_controller", [xc, y, vc, dvc, z, k], [y, ca.vertcat(xc, xc)])
    with pytest.raises(ModelError, match="output 'xc_dot' has 2 entries, expected 1"):
        VelocityControllerModel(name="bad", function=bad, state_names=("s",), x0=(0.0,))
    with pytest.raises(ModelError, match="x0 has 2 entries for 1 states"):
        velocity_controller_model("bad2", lambda *a: (a[1], a[0]), state_names=("s",), x0=(0.0, 1.0))
