"""The stage coupling (dmeda_ctrl/fmu/stage.py): monolithic RK4 over the FMU's and the native
blocks' states, ending at the duration."""

from __future__ import annotations

import numpy as np
from conftest import PLANT_MEAS as _MEAS
from conftest import plant_ctrl_system as _plant_ctrl


def test_stage_system_equals_native_rk4():
    """Monolithic RK4 over FMU + native controller states = the native RK4 closed loop (1e-10)."""
    from dmeda_ctrl.models.simulation import simulate

    loop, system = _plant_ctrl(3, coupling="stage")
    with system:
        res = system.run(2.0, 1e-3, start_time=float(loop.t0))
    native = simulate(loop, 2.0, 1e-3, method="rk4")
    ours = np.column_stack([res.outputs[f"plant.{n}"] for n in _MEAS] + [res.states["ctrl"]])
    assert ours.shape == native.states.shape
    assert np.max(np.abs(ours - native.states)) < 1e-10
    assert np.max(np.abs(res.outputs["ctrl.tau_r"] - native.torque_commands[:, 0])) < 1e-8


def test_stage_coupling_ends_at_the_duration():
    _, system = _plant_ctrl(3, coupling="stage")
    with system:
        res, whole = system.run(0.1, 0.03), system.run(0.09, 0.03)
    assert res.time[-1] == 0.1 and res.time.size == 5
    for name, col in whole.outputs.items():
        assert np.array_equal(res.outputs[name][:4], col), name
