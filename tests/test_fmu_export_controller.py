"""The controller FMU: plant FMU + controller FMU stepped together reproduce the native loop.

A test-local fixed-step loop (the general co-simulation ``System`` lives elsewhere): at each
communication point t_k the plant FMU's states go to the controller FMU's inputs, the
controller's torques (direct feedthrough) to the plant's inputs, then both FMUs advance by
h with their inputs held (zero-order hold).  Three paths are compared over 4 s on the
circle with the paper's constant disturbance:

1. the two FMUs (CS, RK4 at 1 ms inside);
2. the same zero-order-hold loop built natively from CasADi (``plant_model`` +
   ``ClosedLoop.core`` + ``rk4_step``): equal to 1 to 1e-9 m, so what remains is the hold;
3. the native continuous closed loop ``simulate(loop, rk4)``: differs from 1 by the hold
   alone — a zero-order hold delays on average by h/2, so the robot trails by about
   v_r h / 2 along the path — first order in h (halving h halves the difference).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.models.plant import PLANT_DISTURBANCES

DURATION = 4.0
TAU = ("tau_r", "tau_l")


def _fmu_loop(loop, fmi: int, h: float, tmp_path, duration: float = DURATION) -> np.ndarray:
    """Plant states at every communication point from the two CS FMUs."""
    meas = loop.states.group("plant").names
    pp = loop.parameters.group("plant")
    x0 = loop.x0()
    plant = cache.RawFMU(
        cache.plant_fmu(fmi, "cs"),
        "cs",
        tmp_path,
        start={**dict(zip(meas, x0[:5])), **pp.as_dict(pp.defaults)},
    )
    ctrl = cache.RawFMU(cache.controller_fmu("circle", fmi, "cs"), "cs", tmp_path)
    w_names = [v for v in plant.names("input") if v not in TAU]
    w_fn = _disturbance(loop)
    n = int(round(duration / h))
    out = np.empty((n + 1, len(meas)))
    out[0] = plant.get(meas)
    try:
        for k in range(n):
            t = loop.t0 + k * h
            ctrl.set(meas, out[k])
            plant.set(TAU, ctrl.get(TAU))
            plant.set(w_names, w_fn(t))
            plant.step(t, h)
            ctrl.step(t, h)
            out[k + 1] = plant.get(meas)
    finally:
        plant.close()
        ctrl.close()
    return out


def _disturbance(loop):
    t = ca.SX.sym("t")
    f = ca.Function("w", [t], [loop.disturbance.profile.function(t)])
    return lambda tk: np.asarray(f(tk), dtype=float).ravel()


def _native_zoh_loop(loop, h: float) -> np.ndarray:
    """The same zero-order-hold loop from the native CasADi model (no FMU involved)."""
    from dmeda_ctrl.models.integrators import rk4_step
    from dmeda_ctrl.models.plant import plant_model

    plant = plant_model(loop.config.robot)
    x, t, u, p, w = (
        plant.states.sym(),
        ca.SX.sym("t"),
        plant.inputs.sym(),
        plant.parameters.sym(),
        ca.SX.sym("w", 5),
    )
    plant_step = rk4_step(ca.Function("rate", [x, t, u, p, w], [plant.f(x, u, p, w)]), h)
    _rate, ctrl_step, tau, _dae = cache.controller_native(loop, h)
    z, tk = ca.SX.sym("z", loop.n_core), ca.SX.sym("t")
    xp, xc, p_all = z[:5], z[5:], ca.DM(loop.p0)
    torque = tau(xc, tk, xp, p_all)
    w_k = loop.disturbance.profile.function(tk)  # held over the step, as the FMU loop does
    p_plant = ca.DM(loop.parameters.group("plant").defaults)
    z_next = ca.vertcat(plant_step(xp, tk, torque, p_plant, w_k), ctrl_step(xc, tk, xp, p_all))
    n = int(round(DURATION / h))
    run = ca.Function("zoh_step", [z, tk], [z_next]).mapaccum("zoh_loop", n)
    x0 = loop.x0()[: loop.n_core]
    traj = np.asarray(run(x0, loop.t0 + h * np.arange(n)[None, :]), dtype=float)
    return np.vstack([x0[:5], traj[:5].T])


def _position_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])))


@pytest.mark.parametrize("fmi", [3, 2])
def test_plant_and_controller_fmus_reproduce_the_native_closed_loop(fmi, tmp_path):
    """At h = 1 ms the FMU loop trails the native loop by at most v_r h / 2 (the mean delay
    of a zero-order hold; 2.5e-4 m at v_r = 0.5 m/s), + 5 %; the native ZOH loop equals
    the FMU loop to 1e-9 m, and the difference is first order in h."""
    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop("circle")
    v_r = float(np.max(np.abs([loop.reference.evaluate(t)[3] for t in np.linspace(0.0, DURATION, 201)])))
    diffs = {}
    for h in (1e-3, 2e-3):
        fmus = _fmu_loop(loop, fmi, h, tmp_path)
        native = simulate(loop, DURATION, h, method="rk4").states[:, :5]
        assert fmus.shape == native.shape
        diffs[h] = _position_difference(fmus, native)
        if h == 1e-3:
            same = _position_difference(fmus, _native_zoh_loop(loop, h))
    bound, ratio = v_r * 1e-3 / 2, diffs[2e-3] / diffs[1e-3]
    print(
        f"MATRIX controller+plant FMI{fmi} CS ZOH: vs_native_1ms={diffs[1e-3]:.4g} m "
        f"(v_r h/2 = {bound:.4g} m) vs_native_2ms={diffs[2e-3]:.4g} m ratio={ratio:.3g} "
        f"vs_native_zoh_loop={same:.3g} m"
    )
    assert same < 1e-9
    assert 0.5 * bound < diffs[1e-3] <= 1.05 * bound
    assert 1.8 < ratio < 2.2  # first order: the hold, not a modelling difference


def test_cli_exports_the_controller_fmu(cli, tmp_path):
    import json

    from fmpy import read_model_description

    out = tmp_path / "ctrl.fmu"
    proc = cli(
        "fmu", "export", "--kind", "controller", "--fmi", "3", "--interface", "cs",
        "--reference", "line", "--out", str(out), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["kind"] == "controller" and info["interface"] == "CoSimulation" and info["problems"] == []
    md = read_model_description(str(out))
    causality = {v.name: v.causality for v in md.modelVariables}
    assert all(causality[n] == "input" for n in ("x", "y", "theta", "v", "omega"))
    assert all(causality[n] == "output" for n in ("tau_r", "tau_l", "z2_v", "z2_omega", "position_error"))
    assert all(
        causality[n] == "parameter" for n in ("kx", "ky", "ktheta", "eso_beta1", "eso_beta2", "kv", "komega")
    )
    assert "line" in md.description


def test_controller_fmu_refuses_a_loop_with_delay(tmp_path):
    from dmeda_ctrl.errors import FMUInputError
    from dmeda_ctrl.fmu import export_controller_fmu
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

    loop = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.01))
    with pytest.raises(FMUInputError, match="no actuation-delay model"):
        export_controller_fmu(tmp_path / "c.fmu", loop=loop)
    assert list(tmp_path.iterdir()) == []


def test_cli_model_and_kind_conflict_exits_2(cli, tmp_path):
    proc = cli("fmu", "export", "--kind", "model", "--out", str(tmp_path / "m.fmu"))
    assert proc.returncode == 2 and "--kind model exports what --model FILE.py:FUNC returns" in proc.stderr
    assert "the robot is exported with --kind plant, closed-loop or controller" in proc.stderr
    proc = cli("fmu", "export", "--kind", "plant", "--model", "x.py:f", "--out", str(tmp_path / "m.fmu"))
    assert proc.returncode == 2 and not list(tmp_path.iterdir())


def _two_fmu_system(tmp_path, fmi: int, h: float, duration: float, loop) -> Path:
    """A TOML system file: the plant FMU and the controller FMU, nothing native."""
    plant, ctrl = tmp_path / "robot.fmu", tmp_path / "controller.fmu"
    plant.write_bytes(cache.plant_fmu(fmi, "cs").read_bytes())
    ctrl.write_bytes(cache.controller_fmu("circle", fmi, "cs").read_bytes())
    meas = loop.states.group("plant").names
    w = _disturbance(loop)(0.0)
    lines = ["[fmus]", f'plant = "{plant.name}"', f'ctrl = "{ctrl.name}"', "", "[start]"]
    lines += [f'"plant.{n}" = {float(v)!r}' for n, v in zip(meas, loop.x0()[:5])]
    lines += [f'"plant.{n}" = {float(v)!r}' for n, v in zip(PLANT_DISTURBANCES.names, w)]
    lines += ["", "[simulation]", f"step = {h!r}", f"duration = {duration!r}", 'order = "jacobi"']
    for n in meas:
        lines += ["", "[[connections]]", f'from = "plant.{n}"', f'to = "ctrl.{n}"']
    for n in TAU:
        lines += ["", "[[connections]]", f'from = "ctrl.{n}"', f'to = "plant.{n}"']
    path = tmp_path / "two_fmus.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("fmi", [3, 2])
def test_two_fmu_system_file_reproduces_the_native_closed_loop(fmi, cli, tmp_path):
    """``dmeda fmu cosim --system`` on plant FMU + controller FMU (a TOML file, no native
    block): equal to the hand-written loop over the same FMUs (1e-9 m) and within the
    zero-order hold's v_r h / 2 (+ 5 %) of the native continuous loop at h = 1 ms."""
    import csv

    from dmeda_ctrl.models.simulation import simulate

    loop, h, duration = cache.closed_loop("circle"), 1e-3, 1.0
    w = _disturbance(loop)
    assert np.allclose(w(0.0), w(0.73)), "the start-value disturbance below assumes a constant one"
    out = tmp_path / "run.csv"
    proc = cli("fmu", "cosim", "--system", str(_two_fmu_system(tmp_path, fmi, h, duration, loop)),
               "--csv", str(out), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with out.open() as f:
        rows = list(csv.DictReader(f))
    meas = loop.states.group("plant").names
    system = np.array([[float(r[f"plant.{n}"]) for n in meas] for r in rows])
    hand = _fmu_loop(loop, fmi, h, tmp_path, duration)
    native = simulate(loop, duration, h, method="rk4").states[:, :5]
    v_r = float(np.max(np.abs([loop.reference.evaluate(t)[3] for t in np.linspace(0.0, duration, 101)])))
    assert system.shape == hand.shape == native.shape
    same = _position_difference(system, hand)
    zoh = _position_difference(system, native)
    print(
        f"SYSTEM plant+controller FMI{fmi}: vs hand loop {same:.3g} m, vs native {zoh:.4g} m (v_r h/2 = {v_r * h / 2:.4g})"
    )
    assert same < 1e-9
    assert zoh <= 1.05 * v_r * h / 2
