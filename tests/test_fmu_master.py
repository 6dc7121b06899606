"""Co-simulation master: DME-DA in Python driving plant FMUs (own and third-party)."""

from __future__ import annotations

from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError, ModelError


def _native(reference, duration, h, method="rk4"):
    from dmeda_ctrl.models.simulate import simulate

    loop = cache.closed_loop(reference)
    if method == "rk4":
        return simulate(loop, duration, h, method="rk4")
    return simulate(loop, duration, h, method="cvodes", rtol=1e-11, atol=1e-12)


def _pos_diff(a, b):
    n = min(a.t.size, b.t.size)
    return float(np.max(np.hypot(a.states[:n, 0] - b.states[:n, 0], a.states[:n, 1] - b.states[:n, 1])))


def test_stage_coupling_with_me_fmu_equals_native_rk4():
    """Controller evaluated at every RK4 stage: identical to the native RK4 closed loop."""
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("circle")
    res = cosimulate(cache.plant_fmu(3), loop, duration=5.0, step=1e-3, coupling="stage")
    native = _native("circle", 5.0, 1e-3)
    assert res.t.shape == native.t.shape and np.allclose(res.t, native.t)
    assert np.max(np.abs(res.states - native.states)) < 1e-10
    assert res.metrics.position_error_max == pytest.approx(native.metrics.position_error_max, rel=1e-9)
    assert res.meta["interface"] == "ME" and res.meta["coupling"] == "stage"
    assert np.allclose(res.torques, native.torque_commands, atol=1e-8)


@pytest.mark.parametrize("which", ["ME", "CS"])
def test_zoh_master_converges_to_native_with_the_communication_step(which):
    """Sampled-data coupling: difference to the continuous loop is O(h) (ratio ~2 per halving)."""
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("circle")
    fmu = cache.plant_fmu(3 if which == "ME" else 2)
    exact = _native("circle", 4.0, 1e-3, method="cvodes")
    diffs = {}
    for h in (2e-3, 1e-3):
        res = cosimulate(fmu, loop, duration=4.0, step=h)
        assert res.meta["interface"] == which
        stride = int(round(h / 1e-3))
        sub = exact.states[::stride][: res.t.size]
        diffs[h] = float(np.max(np.abs(res.states[:, :5] - sub[:, :5])))
    assert diffs[1e-3] < 5e-3
    assert 1.6 < diffs[2e-3] / diffs[1e-3] < 2.5
    assert res.metrics.position_error_max < 1e-3


def test_zoh_me_and_cs_agree():
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("line")
    me = cosimulate(cache.plant_fmu(3), loop, duration=3.0, step=1e-3)
    cs = cosimulate(cache.plant_fmu(2), loop, duration=3.0, step=1e-3)
    assert np.max(np.abs(me.states - cs.states)) < 1e-9


def test_master_drives_third_party_pythonfmu_plant():
    """A CS FMU built by PythonFMU (other names, own RK4 at 0.1 ms) via a name mapping."""
    from dmeda_ctrl.fmu.master import cosimulate

    fmu = cache.pythonfmu_plant()
    loop = cache.closed_loop("circle")
    res = cosimulate(fmu, loop, duration=2.0, step=1e-3, mapping=cache.PYTHONFMU_MAPPING)
    ours = cosimulate(cache.plant_fmu(2), loop, duration=2.0, step=1e-3)
    assert res.meta["interface"] == "CS" and res.meta["fmi_version"] == "2.0"
    assert set(res.meta["parameters_set"]) >= {"mass", "inertia", "friction_smoothing"}
    # same sampled-data loop; the plants differ only by their internal steps (RK4 1e-4 vs 1e-3)
    assert _pos_diff(res, ours) < 1e-6
    exact = _native("circle", 2.0, 1e-3, method="cvodes")
    assert _pos_diff(res, exact) < 1e-3


def test_parameters_are_passed_to_the_fmu():
    from dmeda_ctrl.fmu.master import cosimulate
    from dmeda_ctrl.models.simulate import simulate

    loop = cache.closed_loop("line")
    p = loop.parameter_vector(mass=30.0, disturbance_x=-3.0)
    res = cosimulate(cache.plant_fmu(3), loop, duration=2.0, step=1e-3, coupling="stage", p=p)
    native = simulate(loop, 2.0, 1e-3, method="rk4", p=p)
    assert np.max(np.abs(res.states - native.states)) < 1e-10
    default = simulate(loop, 2.0, 1e-3, method="rk4")
    assert np.max(np.abs(res.states - default.states)) > 1e-5


def test_time_varying_disturbance_is_fed_through_fmu_inputs():
    """The square-wave acceleration disturbance reaches the FMU via its accel_v input."""
    from dmeda_ctrl.fmu.export import build_closed_loop
    from dmeda_ctrl.fmu.master import cosimulate
    from dmeda_ctrl.models.disturbance import square_wave
    from dmeda_ctrl.models.simulate import simulate

    loop = build_closed_loop("line", disturbance=square_wave(amplitude=5.0, period=1.0, start=0.25))
    res = cosimulate(cache.plant_fmu(3), loop, duration=2.0, step=1e-3, coupling="stage")
    native = simulate(loop, 2.0, 1e-3, method="rk4")
    assert np.max(np.abs(res.states - native.states)) < 1e-8
    with pytest.raises(FMUInputError, match="time-varying disturbance needs"):
        cosimulate(cache.pythonfmu_plant(), loop, duration=0.1, step=1e-3, mapping=cache.PYTHONFMU_MAPPING)


def test_master_input_errors(tmp_path):
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("line")
    with pytest.raises(FMUInputError, match=r"missing expected variable\(s\) x, y, theta, v, omega"):
        cosimulate(cache.pythonfmu_plant(), loop, duration=0.1)
    with pytest.raises(FMUInputError, match="unknown name 'thetta' .*did you mean 'theta'"):
        cosimulate(cache.plant_fmu(3), loop, duration=0.1, mapping={"thetta": "theta"})
    with pytest.raises(FMUInputError, match=r"mapped parameter\(s\) not in the FMU: mass->weight"):
        cosimulate(cache.plant_fmu(3), loop, duration=0.1, mapping={"mass": "weight"})
    with pytest.raises(FMUInputError, match="coupling 'stage' needs a Model Exchange FMU"):
        cosimulate(cache.plant_fmu(2), loop, duration=0.1, coupling="stage")
    with pytest.raises(FMUInputError, match="coupling must be one of"):
        cosimulate(cache.plant_fmu(2), loop, duration=0.1, coupling="euler")
    with pytest.raises(FMUInputError, match="must not exceed the duration"):
        cosimulate(cache.plant_fmu(2), loop, duration=0.1, step=0.5)
    with pytest.raises(ValueError, match="step"):
        cosimulate(cache.plant_fmu(2), loop, duration=1.0, step=-1.0)
    with pytest.raises(FMUInputError, match="FMU file not found"):
        cosimulate(tmp_path / "none.fmu", loop, duration=0.1)


def test_delay_is_rejected():
    from dmeda_ctrl.fmu.master import controller_function
    from dmeda_ctrl.models.closed_loop import ClosedLoopOptions, closed_loop

    loop = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.05))
    with pytest.raises(ModelError, match="does not model actuation delay"):
        controller_function(loop)


def _container(plant: Path, target: Path) -> Path:
    """FMPy container FMU (FMI 3.0 container) around the FMI 2.0 CS plant FMU."""
    import tempfile
    import uuid

    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration
    from fmpy.model_description import CoSimulation, ModelDescription, ModelVariable

    pmd = read_model_description(str(plant))
    md = ModelDescription()
    md.fmiVersion = "3.0"
    md.modelName = "container"
    md.guid = md.instantiationToken = "{" + str(uuid.uuid4()) + "}"
    md.coSimulation = CoSimulation()
    md.coSimulation.modelIdentifier = "container_fmu"
    md.coSimulation.fixedInternalStepSize = 1e-3
    comp = Component(name="plant", filename=plant, modelDescription=pmd)
    pv = {v.name: v for v in pmd.modelVariables}
    tv = ModelVariable(name="time", causality="independent", variability="continuous")
    tv.type = "Float64"
    md.modelVariables.append(tv)
    mappings = {}
    for name, causality in (("tau_r", "input"), ("tau_l", "input"), ("x", "output"), ("v", "output")):
        v = ModelVariable(name=name, causality=causality, variability="continuous")
        v.type = "Float64"
        if causality == "input":
            v.start = "0.0"
        mappings[v] = [(comp, pv[name])]
        md.modelVariables.append(v)
    cfg = Configuration(
        parallelDoStep=False,
        modelDescription=md,
        components=[comp],
        connections=[],
        variableMappings=mappings,
    )
    create_container_fmu(cfg, Path(tempfile.mkdtemp(dir=cache.ROOT)), target)
    return target


def test_cs_fmu_runs_inside_fmpy_container_fmu():
    """FMPy's container FMU takes Co-Simulation FMUs only: our FMI 2.0 CS plant works in it."""
    pytest.importorskip("fmpy.container_fmu", reason="FMPy's container FMU needs a newer FMPy than 0.3.20")
    from fmpy import simulate_fmu

    path = cache.ROOT / "container.fmu"
    if not path.exists():
        _container(cache.plant_fmu(2), path)
    starts = {"tau_r": 1.0, "tau_l": 0.9}
    inside = simulate_fmu(str(path), stop_time=2.0, output_interval=1e-3, start_values=starts)
    alone = simulate_fmu(str(cache.plant_fmu(2)), stop_time=2.0, output_interval=1e-3, start_values=starts)
    assert inside["x"][-1] == pytest.approx(alone["x"][-1], abs=1e-12)
    assert np.max(np.abs(inside["v"] - alone["v"])) < 1e-12
    assert abs(alone["v"][-1]) > 1.0


def test_controller_function_with_command_delay_signal_at_zero_delay():
    """delay_signal="command" without delay: the master's controller equals the loop's."""
    from dmeda_ctrl.fmu.master import controller_function, cosimulate
    from dmeda_ctrl.models.closed_loop import ClosedLoopOptions, closed_loop
    from dmeda_ctrl.models.simulate import simulate

    loop = closed_loop(reference="circle", options=ClosedLoopOptions(delay_signal="command"))
    assert controller_function(loop).numel_out(0) == 2
    res = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-3, coupling="stage")
    native = simulate(loop, 1.0, 1e-3, method="rk4")
    assert np.max(np.abs(res.states - native.states)) < 1e-10


def test_torques_mapped_onto_parameters_are_refused():
    """Driving a foreign FMU's parameters (here mass/inertia) is a connection error, not a 5748 m run."""
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("line")
    with pytest.raises(
        FMUInputError, match=r"connection ctrl.tau_r -> plant.mass: target plant.mass is a parameter"
    ):
        cosimulate(cache.plant_fmu(2), loop, duration=0.1, mapping={"tau_r": "mass", "tau_l": "inertia"})


def test_start_values_are_not_forced_onto_calculated_outputs(tmp_path):
    """An output that is not a settable state (initial=calculated) keeps the FMU's own start."""
    import re
    import zipfile

    from dmeda_ctrl.fmu.master import cosimulate

    src, dst = cache.plant_fmu(2), tmp_path / "calc.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                old = rb'causality="output" variability="continuous" initial="exact"><Real unit="([^"]+)" start="0.0"/>'
                new = rb'causality="output" variability="continuous" initial="calculated"><Real unit="\1"/>'
                assert len(re.findall(old, data)) == 5
                data = re.sub(old, new, data, count=1)  # only x
            zout.writestr(info.filename, data)
    loop = cache.closed_loop("line")
    res = cosimulate(dst, loop, duration=0.5, step=1e-3)
    assert res.meta["start_values_skipped"] == ["x"]
    ref = cosimulate(cache.plant_fmu(2), loop, duration=0.5, step=1e-3)
    assert np.max(np.abs(res.states - ref.states)) < 1e-12  # x0 of the line reference is 0: same run


def test_a_diverged_cosimulation_is_an_error():
    """h = 0.5 s is far outside the loop's sampled-data stability: DivergenceError, not 1850 m with exit 0."""
    from dmeda_ctrl.errors import DivergenceError
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("circle")
    with pytest.raises(
        DivergenceError,
        match=r"diverged at t = .* s: position .* from the reference .*smaller communication step",
    ) as err:
        cosimulate(cache.plant_fmu(2), loop, duration=2.0, step=0.5)
    assert err.value.t is not None and err.value.t <= 2.0
    ok = cosimulate(cache.plant_fmu(2), loop, duration=1.0, step=1e-3)
    assert ok.metrics.position_error_max < 0.05  # m: the same loop tracks the circle


def test_me_plant_with_cvode_agrees_with_rk4():
    from dmeda_ctrl.fmu.master import cosimulate

    loop = cache.closed_loop("circle")
    a = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-3, solver="rk4")
    b = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-3, solver="cvode", tolerance=1e-10)
    assert b.meta["solver"] == "cvode"
    # RK4 at 1 ms vs CVODE at rtol 1e-10 on the same held torques: 4e-10 after one step,
    # 3e-6 after 1 s (RK4's O(h^5) local error, carried on by the feedback loop)
    d = np.abs(a.states[:, :5] - b.states[:, :5])
    assert np.max(d[1]) < 1e-8 and np.max(d) < 1e-5
