"""The DME-DA dynamic controller (``models/dme_da.py``).

The independent path: the plant's own control acceleration ``M̄⁻¹ B̄ τ``
(:func:`~dmeda_ctrl.models.plant.control_acceleration`) applied to the controller's torque
must give back the commanded acceleration ``u = V̇_c + K_f (V_c − V) − z2``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from dmeda_ctrl.config import Config, DynamicGains, RobotParameters, default_config
from dmeda_ctrl.models.dme_da import dme_da_controller
from dmeda_ctrl.models.plant import control_acceleration

#: A robot far from the defaults in every parameter the controller uses.
ROBOT = RobotParameters(mass=7.5, inertia=0.31, wheel_radius=0.11, track_width=0.6, com_offset=0.05)
GAINS = DynamicGains(kv=7.0, komega=13.0)


def _control_acceleration(tau: np.ndarray, robot: RobotParameters) -> np.ndarray:
    """``M̄⁻¹ B̄ τ`` of the plant model with *robot*'s parameters."""
    p = np.asarray(robot.as_vector(), dtype=float)
    return np.asarray(control_acceleration(ca.DM(tau), ca.DM(p)), dtype=float).ravel()


def _signals(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "y": rng.normal(size=2),
        "vc": rng.normal(size=2),
        "dvc": rng.normal(size=2),
        "z": rng.normal(size=4),
    }


def _torque(ctrl, s: dict[str, np.ndarray], k: np.ndarray) -> np.ndarray:
    out = ctrl.function(np.zeros(0), s["y"], s["vc"], s["dvc"], s["z"], k)
    return np.asarray(out[0], dtype=float).ravel()


def test_dme_da_uses_the_given_config_robot_and_gains():
    """Kills ``config or default_config()`` -> ``config and default_config()`` (the given
    config would be replaced by the default one): the gains and the nominal M̄, B̄ of a
    non-default robot are used, checked through the plant's M̄⁻¹B̄ to 1e-12.

    Written against a mutation-run survivor of models/dme_da.py.
    """
    ctrl = dme_da_controller(Config(robot=ROBOT, dynamic=GAINS))
    assert ctrl.p0 == (7.0, 13.0)
    k = np.array(ctrl.p0)
    for seed in range(3):
        s = _signals(seed)
        z2 = s["z"][2:4]
        u = s["dvc"] + k * (s["vc"] - s["y"]) - z2
        acc = _control_acceleration(_torque(ctrl, s, k), ROBOT)
        np.testing.assert_allclose(acc, u, rtol=1e-12, atol=1e-12)


def test_dme_da_without_config_is_the_default_one():
    """``dme_da_controller()`` equals ``dme_da_controller(default_config())``.

    Written against a mutation-run survivor of models/dme_da.py.
    """
    a, b = dme_da_controller(), dme_da_controller(default_config())
    assert a.p0 == b.p0 == (DynamicGains().kv, DynamicGains().komega)
    s = _signals(5)
    k = np.array(a.p0)
    np.testing.assert_array_equal(_torque(a, s, k), _torque(b, s, k))


def test_dme_da_without_eso_ignores_the_estimate():
    """Kills ``ca.SX.zeros(2)`` -> ``zeros(3)`` in the no-compensation branch (never built
    otherwise): the controller builds, does not depend on z, and its torque gives back
    ``V̇_c + K_f (V_c − V)`` through the plant's M̄⁻¹B̄ (1e-12).

    Written against a mutation-run survivor of models/dme_da.py.
    """
    ctrl = dme_da_controller(Config(robot=ROBOT, dynamic=GAINS), compensate=False)
    assert ctrl.name == "dme-da-no-eso"
    assert not ctrl.uses_eso
    k = np.array(ctrl.p0)
    s = _signals(1)
    u = s["dvc"] + k * (s["vc"] - s["y"])
    tau = _torque(ctrl, s, k)
    np.testing.assert_allclose(_control_acceleration(tau, ROBOT), u, rtol=1e-12, atol=1e-12)
    other = dict(s, z=s["z"] + 10.0)
    np.testing.assert_array_equal(_torque(ctrl, other, k), tau)
    with_eso = dme_da_controller(Config(robot=ROBOT, dynamic=GAINS))
    assert np.max(np.abs(_torque(with_eso, s, k) - tau)) > 1e-3
