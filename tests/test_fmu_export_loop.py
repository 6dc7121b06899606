"""fmu/export.py export_model_loop: a --model's plant and closed loop as FMUs, run by FMPy.

Two compilations in this module (a plant FMU, a closed-loop FMU); the controller FMU is
built once in tests/test_fmu_cli.py.
"""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.export import export_model_loop
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.loop_run import simulate_loop


def test_plant_fmu_with_set_parameters_matches_solve_ivp(tmp_path):
    """Cart-pole plant, M = 2 by --set, FMI 2 CS (RK4 at 1 ms inside) against DOP853: 1e-8."""
    out = tmp_path / "plant.fmu"
    res = export_model_loop("cartpole", "plant", out, parameters={"M": 2.0}, fmi=2, interface="cs")
    assert res.kind == "plant" and res.to_dict()["problems"] == [] and validate_fmu(str(out)) == []
    sim = fmpy.simulate_fmu(
        str(out), stop_time=2.0, output_interval=0.01, start_values={"F": 0.3, "theta": 0.2}
    )
    ode = resolve_model("cartpole", parameters={"M": 2.0}).model.f
    p = resolve_model("cartpole", parameters={"M": 2.0}).model.p0
    assert p[0] == 2.0

    def rate(t, x):
        return np.asarray(ode(x, [0.3], p), dtype=float).ravel()

    ref = solve_ivp(
        rate, (0, 2.0), [0.0, 0.2, 0.0, 0.0], method="DOP853", t_eval=sim["time"], rtol=1e-11, atol=1e-12
    )
    for i, name in enumerate(("x", "theta", "dx", "dtheta")):
        np.testing.assert_allclose(sim[name], ref.y[i], rtol=0, atol=1e-8, err_msg=name)


def test_closed_loop_fmu_matches_the_toolbox_simulation(tmp_path):
    """Cart-pole ADRC loop, FMI 3 ME under CVode (rtol 1e-10) against simulate_loop (RK4, 1 ms): 1e-7.

    The set-point step is the input x_ref's start value; the output named like the state
    x is exported as x_output.
    """
    ml = resolve_model("cartpole")
    out = tmp_path / "loop.fmu"
    res = export_model_loop("cartpole", "closed-loop", out, ml=ml)
    names = res.to_dict()["variables"]
    assert res.kind == "closed-loop" and validate_fmu(str(out)) == []
    assert names[:7] == list(ml.loop.states.names) and {
        "x_ref",
        "x_output",
        "F",
        "disturbance_estimate",
    } <= set(names)
    fmu = fmpy.simulate_fmu(
        str(out),
        stop_time=4.0,
        output_interval=0.01,
        start_values={"x_ref": 0.5},
        relative_tolerance=1e-10,
        output=["x", "theta", "eso_z3", "x_output", "F"],
    )
    ours = simulate_loop(ml, 4.0, 1e-3, setpoint=0.5)
    k = np.round(fmu["time"] / 1e-3).astype(int)
    np.testing.assert_allclose(fmu["x"], ours.states[k, 0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(fmu["theta"], ours.states[k, 1], rtol=0, atol=1e-7)
    np.testing.assert_allclose(fmu["eso_z3"], ours.states[k, 6], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fmu["F"], ours.command[k], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(fmu["x_output"], fmu["x"])


def test_bad_kinds_and_sources(tmp_path):
    out = tmp_path / "x.fmu"
    with pytest.raises(FMUInputError, match="exports as plant, closed-loop, controller"):
        export_model_loop("cartpole", "model", out)
    with pytest.raises(FMUInputError, match="the robot exports through"):
        export_model_loop("robot", "plant", out)
    with pytest.raises(FMUInputError, match="needs the resolved loop"):
        export_model_loop("cartpole", "controller", out)
    with pytest.raises(FMUInputError, match="--set: unknown parameter 'MM'; did you mean 'M'"):
        export_model_loop("cartpole", "plant", out, parameters={"MM": 1.0})
    assert list(tmp_path.iterdir()) == []
