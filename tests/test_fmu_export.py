"""FMU export: variable names and the paper's defaults, validation, FMPy vs native CasADi."""

from __future__ import annotations

import zipfile

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.config import RobotParameters
from dmeda_ctrl.errors import FMUError, FMUInputError

STATES = ("x", "y", "theta", "v", "omega")


def _md(path):
    from fmpy import read_model_description

    return read_model_description(str(path))


def _states(res, names=STATES):
    keep = np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]  # drop event duplicates
    return res["time"][keep], np.column_stack([res[n][keep] for n in names])


@pytest.mark.parametrize("fmi", [3, 2])
def test_plant_fmu_variables_and_defaults(fmi):
    md = _md(cache.plant_fmu(fmi))
    var = {v.name: v for v in md.modelVariables}
    p = RobotParameters()
    for name, value in zip(RobotParameters.PARAMETER_NAMES, p.as_vector()):
        assert var[name].causality == "parameter" and var[name].variability == "tunable"
        assert float(var[name].start) == pytest.approx(value, rel=0, abs=0)
    for name in STATES:
        assert var[name].initial == "exact" and float(var[name].start) == 0.0
    for name in ("tau_r", "tau_l", "force_x", "force_y", "force_theta", "accel_v", "accel_omega"):
        assert var[name].causality == "input" and float(var[name].start) == 0.0
    from dmeda_ctrl.models.plant import PLANT_DISTURBANCES, PLANT_INPUTS, PLANT_PARAMETERS, PLANT_STATES

    for lay in (PLANT_STATES, PLANT_INPUTS, PLANT_DISTURBANCES, PLANT_PARAMETERS):
        for sig in lay:
            assert var[sig.name].unit == (sig.unit or None), sig.name
            assert var[sig.name].description == sig.description
    assert {u.name for u in md.unitDefinitions} >= {"m", "rad", "m/s", "rad/s", "N.m", "kg", "kg.m2"}
    if fmi == 3:
        assert md.fmiVersion == "3.0" and md.modelExchange is not None and md.coSimulation is None
        assert [d.variable.name for d in md.derivatives] == [f"der({n})" for n in STATES]
        assert [d.variable.derivative.name for d in md.derivatives] == list(STATES)
    else:
        assert md.fmiVersion == "2.0" and md.coSimulation is not None and md.modelExchange is None


def test_every_written_fmu_validates():
    from fmpy.validation import validate_fmu

    paths = [cache.plant_fmu(3), cache.plant_fmu(2)] + [
        cache.closed_loop_fmu(r, f) for r in ("line", "circle") for f in (3, 2)
    ]
    for path in paths:
        assert validate_fmu(str(path)) == [], path.name
        with zipfile.ZipFile(path) as zf:
            assert zf.testzip() is None
            assert any(n.startswith("sources/") for n in zf.namelist())


def _torque_tables(t_end):
    const = (np.array([0.0, t_end]), np.array([[1.0, 0.9], [1.0, 0.9]]))
    edges = np.arange(0.0, t_end + 1e-9, 0.5)
    vals = np.column_stack([1.2 * np.sin(edges[:-1]), 0.8 * np.cos(0.7 * edges[:-1])])
    steps = (np.repeat(edges, 2)[1:-1], np.repeat(vals, 2, axis=0))
    return {"constant": const, "time-varying": steps}


@pytest.mark.parametrize("case", ["constant", "time-varying"])
def test_plant_me_fmpy_cvode_matches_casadi_cvodes(case):
    """FMPy CVode (rtol 1e-10) vs CasADi cvodes (1e-12) over 10 s: ≤ 1e-6 relative."""
    from dmeda_ctrl.fmu.compare import plant_solution, relative_difference
    from dmeda_ctrl.fmu.simulate import input_table, simulate_with_fmpy

    tab_t, tab_u = _torque_tables(10.0)[case]
    x0 = [0.1, -0.2, 0.3, 0.1, 0.0]
    res = simulate_with_fmpy(
        cache.plant_fmu(3),
        duration=10.0,
        step=0.01,
        tolerance=1e-10,
        start_values=dict(zip(STATES, x0)),
        input=input_table(tab_t, tau_r=tab_u[:, 0], tau_l=tab_u[:, 1]),
    )
    t, fmu = _states(res)
    assert t[-1] == pytest.approx(10.0) and t.size == 1001
    native = plant_solution(t, tab_t, tab_u, x0=x0)
    assert relative_difference(fmu, native) <= 1e-6
    assert np.ptp(native[:, 3]) > 0.5  # the robot really moved


def test_plant_parameters_are_tunable():
    from dmeda_ctrl.fmu.compare import plant_solution, relative_difference
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy

    heavy = RobotParameters(mass=35.0, disturbance=(0.0, 1.0, -2.0))
    starts = {
        "mass": 35.0,
        "disturbance_x": 0.0,
        "disturbance_y": 1.0,
        "disturbance_theta": -2.0,
        "tau_r": 1.5,
        "tau_l": 1.2,
    }
    res = simulate_with_fmpy(
        cache.plant_fmu(3), duration=3.0, step=0.01, tolerance=1e-10, start_values=starts
    )
    t, fmu = _states(res)
    native = plant_solution(t, [0.0, 3.0], [[1.5, 1.2], [1.5, 1.2]], heavy)
    assert relative_difference(fmu, native) <= 1e-6
    default = plant_solution(t, [0.0, 3.0], [[1.5, 1.2], [1.5, 1.2]])
    assert relative_difference(fmu, default) > 1e-2


@pytest.mark.parametrize("fmi", [3, 2])
def test_plant_me_runs_with_fmpy_euler(fmi):
    """No event indicators: fmi3/fmi2GetEventIndicators(n=0) return OK, so Euler works."""
    from dmeda_ctrl.fmu.compare import plant_solution
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy

    res = simulate_with_fmpy(
        cache.plant_fmu(fmi, "me"),
        duration=1.0,
        step=1e-4,
        solver="Euler",
        start_values={"tau_r": 1.0, "tau_l": 0.9, "v": 0.1},
    )
    t, fmu = _states(res)
    native = plant_solution(t, [0, 1.0], [[1.0, 0.9], [1.0, 0.9]], x0=[0, 0, 0, 0.1, 0])
    err = np.max(np.abs(fmu - native))
    assert 1e-7 < err < 2e-2  # first-order method at h = 1e-4


def test_plant_cs_matches_rk4_at_same_step_and_cvodes_to_h4():
    """FMI 2.0 CS (RK4 inside): = CasADi RK4 at the same step (1e-9); O(h^4) to cvodes."""

    from dmeda_ctrl.fmu.build import rk4_step_function
    from dmeda_ctrl.fmu.compare import plant_solution, rk4_fixed
    from dmeda_ctrl.fmu.robot import plant_spec
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy

    spec = plant_spec()
    step = rk4_step_function(spec)
    u = np.array([2.0, 1.5, 0, 0, 0, 0, 0])
    x0 = np.array([0, 0, 0.3, 0.5, 0.2])
    p = np.array(RobotParameters().as_vector())
    res = simulate_with_fmpy(
        cache.plant_fmu(2),
        duration=1.0,
        step=1e-3,
        start_values={"tau_r": 2.0, "tau_l": 1.5, "theta": 0.3, "v": 0.5, "omega": 0.2},
    )
    t, fmu = _states(res)
    assert np.max(np.abs(fmu - rk4_fixed(step, x0, 0.0, 1e-3, t.size - 1, u, p))) < 1e-9
    exact = plant_solution(t, [0, 1.0], [[2.0, 1.5], [2.0, 1.5]], x0=x0)
    err_fmu = np.max(np.abs(fmu - exact))
    assert err_fmu < 1e-6
    # the compiled step is fourth order: doubling h multiplies the error by ~16
    coarse = rk4_fixed(step, x0, 0.0, 2e-3, (t.size - 1) // 2, u, p)
    err_coarse = np.max(np.abs(coarse - exact[::2]))
    assert 8.0 < err_coarse / err_fmu < 24.0
    # the compiled step is the toolbox's one RK4 (models.integrators) on the spec's rate
    from dmeda_ctrl.models.integrators import rk4_numeric

    xn = np.array([0.1, -0.2, 0.4, 0.6, -0.3])
    un = np.array([1.0, -0.5, 0.3, 0.0, 0.2, 0.1, 0.0])

    def rate(tt, xx):
        return np.asarray(spec.function(tt, xx, un, p)[0], dtype=float).ravel()

    got = np.asarray(step(0.25, xn, un, p, 1e-2), dtype=float).ravel()
    np.testing.assert_allclose(got, rk4_numeric(rate, 0.25, xn, 1e-2), rtol=1e-12, atol=1e-14)


def test_cs_internal_substeps_split_the_communication_step():
    """A 10 ms communication step runs ten 1 ms RK4 steps inside the FMU."""
    from dmeda_ctrl.fmu.build import rk4_step_function
    from dmeda_ctrl.fmu.compare import rk4_fixed
    from dmeda_ctrl.fmu.robot import plant_spec
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy

    res = simulate_with_fmpy(
        cache.plant_fmu(2), duration=1.0, step=1e-2, start_values={"tau_r": 1.0, "tau_l": 0.9, "v": 0.5}
    )
    t, fmu = _states(res)
    ref = rk4_fixed(
        rk4_step_function(plant_spec()),
        [0, 0, 0, 0.5, 0],
        0.0,
        1e-3,
        1000,
        np.array([1.0, 0.9, 0, 0, 0, 0, 0]),
        np.array(RobotParameters().as_vector()),
    )
    assert np.max(np.abs(fmu - ref[::10])) < 1e-9


@pytest.mark.parametrize("fmi", [3, 2])
def test_cs_substeps_advance_time_in_a_time_varying_model(fmi):
    """Closed-loop CS FMU (RK4 at 1 ms inside) at a 10 ms communication step = native RK4 at
    1 ms, sampled every 10th step, to 1e-9: each of the ten sub-steps runs at its own time
    (the reference is time-varying; the mutant ``tk = t0`` in ``c/dmeda_core.h``, all
    sub-steps at the step's start time, differs by 4.6e-3 relative — the autonomous plant
    of the test above cannot see it)."""
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy
    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop("circle")
    res = simulate_with_fmpy(cache.closed_loop_fmu("circle", fmi, "cs"), duration=2.0, step=1e-2)
    t, fmu = _states(res, loop.state_names)
    native = simulate(loop, 2.0, 1e-3, method="rk4")
    assert t.size == 201 and np.allclose(t, native.t[::10])
    assert np.max(np.abs(fmu - native.states[::10]) / (1 + np.abs(native.states[::10]))) < 1e-9


@pytest.mark.parametrize("reference", ["line", "circle"])
def test_closed_loop_me_fmu_matches_native_cvodes(reference):
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy
    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop(reference)
    res = simulate_with_fmpy(cache.closed_loop_fmu(reference, 3), duration=8.0, step=0.01, tolerance=1e-10)
    t, fmu = _states(res, loop.state_names)
    native = simulate(loop, 8.0, 0.01, method="cvodes", rtol=1e-11, atol=1e-12)
    assert np.allclose(t, native.t)
    pos = np.hypot(fmu[:, 0] - native.states[:, 0], fmu[:, 1] - native.states[:, 1])
    assert pos.max() < 1e-6
    assert np.max(np.abs(fmu - native.states) / (1 + np.abs(native.states))) < 1e-5
    # calculated outputs agree with the native signals
    keep = np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]
    assert np.allclose(res["position_error"][keep], native.position_error, atol=1e-6)
    assert np.allclose(
        res["tau_r"][keep], native.torques[:, 0], atol=1e-3 * (1 + np.abs(native.torques).max())
    )
    assert np.allclose(res["xt_v"][keep], native.xt[:, 0], atol=1e-5)


@pytest.mark.parametrize("reference", ["line", "circle"])
def test_closed_loop_cs_fmu_matches_native_rk4(reference):
    """CS FMU (RK4, 1 ms inside) = native RK4 at 1 ms to round-off."""
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy
    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop(reference)
    res = simulate_with_fmpy(cache.closed_loop_fmu(reference, 2), duration=5.0, step=1e-3)
    t, fmu = _states(res, loop.state_names)
    native = simulate(loop, 5.0, 1e-3, method="rk4")
    assert np.allclose(t, native.t)
    assert np.max(np.abs(fmu - native.states)) < 1e-9
    assert np.max(res["position_error"]) == pytest.approx(native.metrics.position_error_max, abs=1e-9)


def test_closed_loop_gains_are_tunable():
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy
    from dmeda_ctrl.models.simulation import simulate

    loop = cache.closed_loop("circle")
    res = simulate_with_fmpy(
        cache.closed_loop_fmu("circle", 2),
        duration=3.0,
        step=1e-3,
        start_values={"kv": 40.0, "eso_beta1": 30.0, "eso_beta2": 225.0, "mass": 24.0},
    )
    _, fmu = _states(res, loop.state_names)
    native = simulate(
        loop,
        3.0,
        1e-3,
        method="rk4",
        p=loop.parameter_vector(kv=40.0, eso_beta1=30.0, eso_beta2=225.0, mass=24.0),
    )
    assert np.max(np.abs(fmu - native.states)) < 1e-9


def test_closed_loop_fmu_with_planned_reference_file(tmp_path):
    """A table reference (dmeda-reference JSON) is compiled into the FMU."""
    from dmeda_ctrl.fmu.export import build_closed_loop, export_closed_loop_fmu
    from dmeda_ctrl.fmu.simulate import simulate_with_fmpy
    from dmeda_ctrl.models.reference import circle_reference, load_reference, save_reference
    from dmeda_ctrl.models.simulation import simulate

    ref_file = tmp_path / "planned.json"
    save_reference(circle_reference(radius=1.5, speed=0.4), ref_file, times=np.linspace(0.0, 6.0, 121))
    loop = build_closed_loop(load_reference(ref_file))
    res_x = export_closed_loop_fmu(tmp_path / "planned.fmu", reference=str(ref_file), fmi=2)
    md = _md(res_x.path)
    assert float(md.defaultExperiment.stopTime) == pytest.approx(6.0)
    res = simulate_with_fmpy(res_x.path, duration=6.0, step=1e-3)
    _, fmu = _states(res, loop.state_names)
    native = simulate(loop, 6.0, 1e-3, method="rk4")
    assert np.max(np.abs(fmu - native.states)) < 1e-9


def test_export_rejects_bad_arguments(tmp_path):
    from dmeda_ctrl.fmu.export import export_plant_fmu

    with pytest.raises(FMUInputError, match="fmi must be 3"):
        export_plant_fmu(tmp_path / "a.fmu", fmi=1)
    with pytest.raises(FMUInputError, match="end in .fmu"):
        export_plant_fmu(tmp_path / "a.zip")
    with pytest.raises(FMUInputError, match="fixed_step must be a positive"):
        export_plant_fmu(tmp_path / "a.fmu", fmi=2, fixed_step=0.0)
    assert not list(tmp_path.iterdir())


def test_export_compiler_failure_is_fmuerror_and_leaves_nothing(tmp_path, monkeypatch):
    from dmeda_ctrl.fmu.export import export_plant_fmu

    monkeypatch.setenv("CC", "false")
    # a compiler that fails silently is said so, not "failed (exit 1):" and nothing
    with pytest.raises(
        FMUError, match=r"^C compiler false failed \(exit 1\): it printed nothing \(CC=.*false\); set CC to"
    ):
        export_plant_fmu(tmp_path / "a.fmu")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("fmi", [3, 2])
def test_sources_rebuild_with_fmpy_cmake(tmp_path, fmi):
    """The shipped sources (buildDescription / SourceFiles) rebuild an equivalent binary."""
    import shutil

    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    from fmpy import simulate_fmu
    from fmpy.build import build_platform_binary

    src = cache.plant_fmu(fmi)
    folder = tmp_path / "unzipped"
    with zipfile.ZipFile(src) as zf:
        zf.extractall(folder)
    shutil.rmtree(folder / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(folder, build_dir=tmp_path / "build")
    starts = {"tau_r": 1.0, "tau_l": 0.9, "v": 0.2}
    rebuilt = simulate_fmu(str(folder), stop_time=1.0, output_interval=0.01, start_values=starts)
    shipped = simulate_fmu(str(src), stop_time=1.0, output_interval=0.01, start_values=starts)
    for name in STATES:
        assert np.allclose(rebuilt[name], shipped[name], rtol=0, atol=1e-12)
