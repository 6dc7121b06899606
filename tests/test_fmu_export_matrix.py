"""The whole FMI matrix (3.0 ME, 3.0 CS, 2.0 ME, 2.0 CS) for plant, closed loop and controller.

Each FMU is compiled once per session (``tests/fixtures/fmu/fmu_cache.py``) and

- passes ``fmpy.validation.validate_fmu`` with no problems, carries its C sources, and
  declares the units of the models' layouts (``UnitDefinitions``);
- agrees with the native CasADi model: Model Exchange under FMPy's CVode vs CasADi's
  CVODES, Co-Simulation vs the native RK4 (``models.integrators.rk4_step``) at the same
  internal step;
- provides directional derivatives (CasADi forward AD) that agree with central finite
  differences taken through the same FMU.

Run with ``-s`` to see the measured numbers (lines starting with ``MATRIX``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import casadi as ca
import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

MATRIX = cache.MATRIX
KINDS = ("plant", "closed-loop", "controller")
H = cache.CS_STEP


def _fmu(kind: str, fmi: int, interface: str):
    if kind == "plant":
        return cache.plant_fmu(fmi, interface)
    if kind == "closed-loop":
        return cache.closed_loop_fmu("circle", fmi, interface)
    return cache.controller_fmu("circle", fmi, interface)


def record(what: str, **numbers: float) -> None:
    """Print one measured line (visible with ``pytest -s``)."""
    print("MATRIX", what, " ".join(f"{k}={v:.3g}" for k, v in numbers.items()))


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("fmi,interface", MATRIX)
@pytest.mark.parametrize("kind", KINDS + ("model",))
def test_every_fmu_of_the_matrix_validates_with_units_and_sources(kind, fmi, interface):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    path = cache.pendulum_fmu(fmi, interface) if kind == "model" else _fmu(kind, fmi, interface)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.fmiVersion == f"{fmi}.0"
    assert (md.modelExchange is not None) == (interface == "me")
    assert (md.coSimulation is not None) == (interface == "cs")
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for src in ("dmeda_codegen.c", "dmeda_core.h", "dmeda_model.h", f"fmi{fmi}.c"):
        assert f"sources/{src}" in names
    assert ("sources/buildDescription.xml" in names) == (fmi == 3)
    element = root.find("ModelExchange" if interface == "me" else "CoSimulation")
    flag = "providesDirectionalDerivatives" if fmi == 3 else "providesDirectionalDerivative"
    assert element is not None and element.get(flag) == "true"
    units = {u.name for u in md.unitDefinitions}
    used = {v.unit for v in md.modelVariables if v.unit}
    assert used and used <= units
    assert all(v.unit for v in md.modelVariables if v.causality == "output" and v.initial == "exact")
    ders = [v for v in md.modelVariables if v.derivative is not None]
    assert len(ders) == (len(md.derivatives) if interface == "me" else 0)


def test_matrix_units_come_from_the_layouts():
    from fmpy import read_model_description

    loop = cache.closed_loop("circle")
    md = read_model_description(str(cache.controller_fmu("circle", 3, "me")))
    var = {v.name: v for v in md.modelVariables}
    for sig in loop.states.group("plant"):
        assert var[sig.name].causality == "input" and var[sig.name].unit == sig.unit
    for sig in loop.states.group("eso"):
        assert var[sig.name].initial == "exact" and var[sig.name].unit == sig.unit
    for g in ("kinematic", "eso", "controller"):
        for sig in loop.parameters.group(g):
            assert var[sig.name].causality == "parameter" and float(var[sig.name].start) == sig.default
    assert var["tau_r"].unit == "N.m" and var["position_error"].unit == "m"
    assert var["der(z1_v)"].unit == "m/s2" and var["der(z2_omega)"].unit == "rad/s3"
    # the controller's torques depend directly on its inputs; the plant's outputs do not
    deps = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert {"x", "y", "theta", "v", "omega"} <= deps["tau_r"] and deps["z2_v"] == set()
    plant = read_model_description(str(cache.plant_fmu(3, "cs")))
    assert all(o.dependencies == [] for o in plant.outputs)


# --------------------------------------------------------------------------- vs native


def _keep(res):
    return np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]  # drop event duplicates


def _columns(res, names):
    k = _keep(res)
    return res["time"][k], np.column_stack([res[n][k] for n in names])


def _plant_rk4():
    from dmeda_ctrl.models.integrators import rk4_step
    from dmeda_ctrl.models.plant import plant_model

    plant = plant_model()
    x, t, u = plant.states.sym(), ca.SX.sym("t"), plant.inputs.sym()
    p, w = plant.parameters.sym(), plant.disturbances.sym()
    rate = ca.Function(
        "plant_rate", [x, t, u, p, w], [plant.f(x, u, p, w)], ["x", "t", "u", "p", "w"], ["xdot"]
    )
    return plant, rk4_step(rate, H)


@pytest.mark.parametrize("fmi,interface", MATRIX)
def test_plant_matrix_vs_native(fmi, interface):
    """ME: FMPy CVode (1e-10) vs CasADi CVODES (1e-12), piecewise-constant torques: <= 1e-6
    relative. CS: = native RK4 at the internal step (1 ms) to 1e-9."""
    from fmpy import simulate_fmu

    from dmeda_ctrl.fmu.compare import plant_solution, relative_difference

    plant, step = _plant_rk4()
    names = plant.states.names
    x0 = np.array([0.1, -0.2, 0.3, 0.1, 0.0])
    start = dict(zip(names, x0))
    if interface == "me":
        edges = np.arange(0.0, 5.0 + 1e-9, 0.5)
        vals = np.column_stack([1.2 * np.sin(edges[:-1]), 0.8 * np.cos(0.7 * edges[:-1])])
        tab_t, tab_u = np.repeat(edges, 2)[1:-1], np.repeat(vals, 2, axis=0)
        columns = ["time", *plant.inputs.names, *plant.disturbances.names]
        sig = np.zeros(tab_t.size, dtype=[(n, float) for n in columns])  # disturbances stay 0
        sig["time"], sig["tau_r"], sig["tau_l"] = tab_t, tab_u[:, 0], tab_u[:, 1]
        res = simulate_fmu(
            str(cache.plant_fmu(fmi, "me")), stop_time=5.0, output_interval=0.01,
            relative_tolerance=1e-10, start_values=start, input=sig,
        )  # fmt: skip
        t, fmu = _columns(res, names)
        err = relative_difference(fmu, plant_solution(t, tab_t, tab_u, x0=x0))
        record(f"plant FMI{fmi} ME", cvode_vs_cvodes_rel=err)
        assert t.size == 501 and err <= 1e-6
        return
    tau = np.array([2.0, 1.5])
    res = simulate_fmu(
        str(cache.plant_fmu(fmi, "cs")), stop_time=2.0, output_interval=H,
        start_values={**start, "tau_r": tau[0], "tau_l": tau[1]},
    )  # fmt: skip
    t, fmu = _columns(res, names)
    ref = np.empty_like(fmu)
    ref[0] = xk = x0
    for k in range(1, t.size):
        xk = np.asarray(step(xk, t[k - 1], tau, plant.p0, np.zeros(5))).ravel()
        ref[k] = xk
    err = float(np.max(np.abs(fmu - ref)))
    record(f"plant FMI{fmi} CS", vs_native_rk4_abs=err)
    assert t.size == 2001 and err < 1e-9 and np.ptp(ref[:, 3]) > 0.5


@pytest.mark.parametrize("fmi,interface", MATRIX)
def test_closed_loop_matrix_vs_native(fmi, interface):
    """ME: FMPy CVode (1e-10) vs ``simulate(cvodes, 1e-11)``: position <= 1e-6 m.
    CS: = ``simulate(rk4, 1 ms)`` to 1e-9."""
    from fmpy import simulate_fmu

    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop("circle")
    path = str(cache.closed_loop_fmu("circle", fmi, interface))
    if interface == "me":
        res = simulate_fmu(path, stop_time=5.0, output_interval=0.01, relative_tolerance=1e-10)
        native = simulate(loop, 5.0, 0.01, method="cvodes", rtol=1e-11, atol=1e-12)
    else:
        res = simulate_fmu(path, stop_time=3.0, output_interval=H)
        native = simulate(loop, 3.0, H, method="rk4")
    t, fmu = _columns(res, loop.state_names)
    assert np.allclose(t, native.t)
    pos = float(np.max(np.hypot(fmu[:, 0] - native.states[:, 0], fmu[:, 1] - native.states[:, 1])))
    rel = float(np.max(np.abs(fmu - native.states) / (1 + np.abs(native.states))))
    perr = float(np.max(np.abs(res["position_error"][_keep(res)] - native.position_error)))
    record(
        f"closed-loop FMI{fmi} {interface.upper()}", position_m=pos, states_rel=rel, position_error_out=perr
    )
    if interface == "me":
        assert pos < 1e-6 and rel < 1e-5 and perr < 1e-6
    else:
        assert rel < 1e-9 and perr < 1e-9


@pytest.mark.parametrize("fmi,interface", MATRIX)
def test_controller_matrix_vs_native(fmi, interface):
    """Measurements held at an off-reference pose for 1 s. ME: FMPy CVode (1e-10) vs CasADi
    CVODES (1e-12) <= 1e-6 relative; CS: = native RK4 at 1 ms to 1e-9 relative."""
    from fmpy import simulate_fmu

    loop = cache.closed_loop("circle")
    rate, step, tau, dae = cache.controller_native(loop)
    meas = loop.x0()[:5] + np.array([0.05, -0.03, 0.02, 0.01, -0.02])
    names = loop.states.group("eso").names
    out = 0.01 if interface == "me" else H
    res = simulate_fmu(
        str(cache.controller_fmu("circle", fmi, interface)), stop_time=1.0, output_interval=out,
        relative_tolerance=1e-10, start_values=dict(zip(loop.states.group("plant").names, meas)),
    )  # fmt: skip
    t, fmu = _columns(res, names)
    z0, p0 = loop.x0()[5 : loop.n_core], loop.p0
    if interface == "me":
        opts = {"reltol": 1e-12, "abstol": 1e-12, "max_num_steps": 100000}
        integ = ca.integrator("ctrl_ref", "cvodes", dae, 0.0, list(t[1:]), opts)
        sol = np.asarray(integ(x0=z0, p=np.concatenate([meas, p0]))["xf"]).T
        ref = np.vstack([z0, sol])
    else:
        ref = np.empty_like(fmu)
        ref[0] = zk = z0
        for k in range(1, t.size):
            zk = np.asarray(step(zk, t[k - 1], meas, p0)).ravel()
            ref[k] = zk
    torque = np.array([np.asarray(tau(z, tk, meas, p0)).ravel() for z, tk in zip(ref, t)])
    rel = float(np.max(np.abs(fmu - ref) / (1 + np.abs(ref))))
    trel = float(np.max(np.abs(res["tau_r"][_keep(res)] - torque[:, 0]) / (1 + np.abs(torque[:, 0]))))
    record(f"controller FMI{fmi} {interface.upper()}", states_rel=rel, tau_r_rel=trel)
    tol = 1e-6 if interface == "me" else 1e-9
    assert rel < tol and trel < tol and np.ptp(ref[:, 2]) > 1.0  # z2_v really moved


# --------------------------------------------------------------------------- derivatives


def _operating_point(kind: str) -> dict[str, float]:
    """A generic point away from kinks (v != 0 for friction, robot off the reference)."""
    if kind == "plant":
        names = ["x", "y", "theta", "v", "omega", "tau_r", "tau_l", "force_x", "accel_omega"]
        return dict(zip(names, [0.3, -0.2, 0.4, 0.5, 0.3, 1.2, 0.8, 0.1, -0.05]))
    loop = cache.closed_loop("circle")
    x0 = loop.x0()
    offset = np.array([0.05, -0.04, 0.03, 0.02, -0.02, 0.01, 0.015, 0.3, -0.2])
    point = dict(zip(loop.state_names, x0 + offset[: x0.size]))
    point["kv"] = 1.1 * loop.parameters.signal("kv").default
    return point


@pytest.mark.parametrize("fmi,interface", MATRIX)
@pytest.mark.parametrize("kind", KINDS)
def test_directional_derivatives_match_finite_differences(kind, fmi, interface, tmp_path):
    """fmi*GetDirectionalDerivative (CasADi AD) vs central differences through the FMU:
    max |AD - FD| / (1 + |FD|) <= 1e-5 over every (unknown, known) pair."""
    fmu = cache.RawFMU(_fmu(kind, fmi, interface), interface, tmp_path, start=_operating_point(kind))
    try:
        states = fmu.names("output", "exact")
        knowns = states + fmu.names("input") + fmu.names("parameter")
        unknowns = fmu.names("output", "calculated") + states
        if interface == "me":
            unknowns += [f"der({n})" for n in states]
        ad = np.column_stack([fmu.directional(unknowns, [k], [1.0]) for k in knowns])
        fd = np.empty_like(ad)
        for j, name in enumerate(knowns):
            (value,) = fmu.get([name])
            h = 1e-6 * (1.0 + abs(value))
            fmu.set([name], [value + h])
            up = fmu.get(unknowns)
            fmu.set([name], [value - h])
            fd[:, j] = (up - fmu.get(unknowns)) / (2 * h)
            fmu.set([name], [value])
        seed = np.linspace(-1.0, 1.0, len(knowns))
        combined = fmu.directional(unknowns, knowns, seed)
    finally:
        fmu.close()
    err = float(np.max(np.abs(ad - fd) / (1.0 + np.abs(fd))))
    lin = float(np.max(np.abs(combined - ad @ seed) / (1.0 + np.abs(ad @ seed))))
    record(f"{kind} FMI{fmi} {interface.upper()} directional", ad_vs_fd=err, n_entries=ad.size)
    assert np.all(np.isfinite(ad)) and err <= 1e-5 and lin <= 1e-12
    if not (kind == "plant" and interface == "cs"):  # a CS plant's outputs are its states
        assert np.count_nonzero(ad) > len(states)  # more than the identity of the states


def test_directional_derivative_rejects_time_and_bad_knowns(tmp_path):
    from fmpy.fmi1 import FMICallException

    fmu = cache.RawFMU(cache.plant_fmu(2, "me"), "me", tmp_path)
    try:
        with pytest.raises(FMICallException):
            fmu.directional(["der(v)"], ["time"], [1.0])
        with pytest.raises(FMICallException):
            fmu.directional(["der(v)"], ["der(x)"], [1.0])
        assert fmu.directional(["der(v)"], ["tau_r"], [1.0])[0] > 0.0  # torque accelerates
    finally:
        fmu.close()
