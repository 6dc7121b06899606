"""Co-simulation master: DME-DA in Python driving plant FMUs (own and third-party)."""

from __future__ import annotations

from pathlib import Path

import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py  # registered by tests/conftest.py
import numpy as np
import pytest

from dmeda_ctrl.errors import DivergenceError, FMUInputError, ModelError
from dmeda_ctrl.fmu.master import CANONICAL_NAMES, check_divergence, cosimulate, resolve_mapping
from dmeda_ctrl.models.simulation import simulate


def _native(reference, duration, h, method="rk4"):
    from dmeda_ctrl.models.simulation import simulate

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
    from dmeda_ctrl.models.simulation import simulate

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
    from dmeda_ctrl.models.simulation import simulate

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
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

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
    from dmeda_ctrl.models.simulation import simulate
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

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


# -- From the mutation run of dmeda_ctrl/fmu/master.py ---------------------------------------------
# Co-simulation master (``dmeda_ctrl/fmu/master.py``): cross-checks found by mutation testing.
#
# The name mapping and input checks are exact unit tests; :func:`check_divergence` is fed
# native runs with one sample corrupted; explicit start states and the documented defaults
# (duration, step, CVODE tolerance) are cross-checked against the native closed loop.


@pytest.fixture(scope="module")
def line_run():
    """Native RK4 run of the line loop (6 s: the reference travels 3 m)."""
    loop = cache.closed_loop("line")
    return loop, simulate(loop, 6.0, 2e-3, method="rk4")


def test_resolve_mapping_is_identity_plus_overrides():
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py."""
    full = resolve_mapping(None)
    assert list(full) == list(CANONICAL_NAMES) and len(full) == 23
    assert all(k == v for k, v in full.items())
    mapped = resolve_mapping({"x": "pos_x", "mass": "m"})
    assert mapped["x"] == "pos_x" and mapped["mass"] == "m"
    assert {k: v for k, v in mapped.items() if k not in ("x", "mass")} == {
        k: k for k in CANONICAL_NAMES if k not in ("x", "mass")
    }
    for bad in ("", 5, None):
        with pytest.raises(FMUInputError, match="mapping for 'theta' must be a non-empty string"):
            resolve_mapping({"theta": bad})


def test_x0_and_p_sizes_are_checked_before_the_fmu_is_opened(tmp_path):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py."""
    loop = cache.closed_loop("line")
    missing = tmp_path / "none.fmu"  # never opened: the size check comes first
    with pytest.raises(ModelError, match=f"x0 needs {loop.n_states} and p {loop.p0.size} values"):
        cosimulate(missing, loop, duration=0.1, x0=np.zeros(loop.n_states + 1))
    with pytest.raises(ModelError, match="x0 needs"):
        cosimulate(missing, loop, duration=0.1, p=np.r_[loop.p0, 1.0])
    with pytest.raises(FMUInputError, match=r"step \(0.5 s\) must not exceed the duration \(0.1 s\)"):
        cosimulate(missing, loop, duration=0.1, step=0.5)
    with pytest.raises(FMUInputError, match="coupling must be one of"):
        cosimulate(missing, loop, duration=0.1, coupling="euler")
    from dmeda_ctrl.models.tracking_loop import ClosedLoopOptions, closed_loop

    delayed = closed_loop(reference="line", options=ClosedLoopOptions(delay=0.05))
    with pytest.raises(ModelError, match="does not model actuation delay"):
        cosimulate(missing, delayed, duration=0.1)


def test_the_plant_fmu_is_closed_after_the_run():
    """No extraction folder of the plant FMU is left behind (without waiting for the GC).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    import gc
    import os
    import tempfile
    from pathlib import Path

    from dmeda_ctrl.fmu.reader import TEMP_PREFIX

    def folders():
        return set(Path(tempfile.gettempdir()).glob(f"{TEMP_PREFIX}{os.getpid()}_*"))

    loop = cache.closed_loop("line")
    before = folders()
    gc.disable()
    try:
        res = cosimulate(cache.plant_fmu(2), loop, duration=0.01, step=1e-3)
        assert folders() == before
    finally:
        gc.enable()
    assert res.t.size == 11


def test_one_step_run_with_step_equal_to_the_duration():
    """step == duration is allowed: one communication step, equal to the native RK4 step (stage).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    loop = cache.closed_loop("line")
    res = cosimulate(cache.plant_fmu(3), loop, duration=2e-3, step=2e-3, coupling="stage")
    native = simulate(loop, 4e-3, 2e-3, method="rk4")  # the native path needs dt < duration
    assert res.t.tolist() == [0.0, 2e-3] and res.meta["steps"] == 1
    assert np.max(np.abs(res.states - native.states[:2])) < 1e-12


def test_check_divergence_accepts_a_native_run_and_uses_its_whole_duration(line_run):
    """A run that tracks the line for 6 s (3 m) passes; the box spans the whole run, not one step.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    loop, res = line_run
    check_divergence(loop, res.t, res.states, loop.p0)
    assert res.states[-1, 0] > 2.9  # m: far beyond a one-step box plus the 1 m margin


def test_check_divergence_checks_the_first_and_the_second_sample(line_run):
    """Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py."""
    loop, res = line_run
    t, states = res.t[:2], res.states[:2].copy()
    other = loop.n_core - 1  # a controller/observer state (not pose or velocity)
    assert loop.states.names[other] not in ("x", "y", "theta", "v", "omega")
    check_divergence(loop, t, states, loop.p0)
    for k in (0, 1):
        bad = states.copy()
        bad[k, other] = np.nan
        with pytest.raises(DivergenceError, match="non-finite") as err:
            check_divergence(loop, t, bad, loop.p0)
        assert err.value.t == pytest.approx(t[k], abs=0)


def test_check_divergence_speed_bound_comes_from_the_first_sample(line_run):
    """The speed bound is 10 x max(|v_r|, |v(t0)|) + margin with v(t0) of the *first* sample.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    loop, res = line_run
    t, states = res.t[:2], res.states[:2].copy()
    states[1, loop.states.index("v")] = 1e3  # m/s
    with pytest.raises(DivergenceError, match=r"speed \|v\|") as err:
        check_divergence(loop, t, states, loop.p0)
    assert err.value.t == pytest.approx(t[1], abs=0)


def test_explicit_x0_is_the_start_of_plant_and_controller():
    """An off-reference start: stage coupling equals the native RK4 run from the same x0 (1e-10).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    loop = cache.closed_loop("line")
    x0 = loop.x0().copy()
    x0[1] += 0.05  # y [m]
    x0[2] += 0.1  # theta [rad]
    x0[loop.n_core - 1] += 0.01  # a controller/observer state
    res = cosimulate(cache.plant_fmu(3), loop, duration=0.3, step=1e-3, coupling="stage", x0=x0)
    native = simulate(loop, 0.3, 1e-3, method="rk4", x0=x0)
    assert np.array_equal(res.states[0], x0)
    assert np.max(np.abs(res.states - native.states)) < 1e-10
    assert res.meta["start_values_skipped"] == [] and res.meta["mapping"] == {}
    assert res.meta["duration"] == pytest.approx(0.3, rel=1e-12)


def test_defaults_duration_10_s_at_1_ms():
    """Defaults: 10 s at h = 1 ms (10 001 samples), tracking the circle like the native loop.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    loop = cache.closed_loop("circle")
    res = cosimulate(cache.plant_fmu(2), loop)
    assert res.t.size == 10001 and res.t[-1] == pytest.approx(10.0, rel=1e-12)
    assert res.meta["step"] == 1e-3 and res.meta["duration"] == pytest.approx(10.0, rel=1e-12)
    assert res.metrics.position_error_max < 1e-3


def test_cvode_default_tolerance():
    """CVODE at its default rtol 1e-6 vs RK4 on the same held torques (h = 10 ms, 1 s).

    RK4 at 10 ms is within 3e-8 of CVODE at rtol 1e-11 here; CVODE restarts at every
    communication step, so at rtol 1e-6 it is 1.1e-3 away (at rtol 1: 2.6e-3).

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    loop = cache.closed_loop("circle")
    a = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-2, solver="rk4")
    b = cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=1e-2, solver="cvode")
    assert b.meta["solver"] == "cvode"
    assert np.max(np.abs(a.states[:, :5] - b.states[:, :5])) < 1.5e-3


def test_check_divergence_box_spans_the_run_from_a_late_start():
    """A planned reference starting at t0 = 5 s (20 m in 40 s): a 2 s run may roam its first 1 m.

    The box covers the reference over [t0, t0 + 2 s] (x in [0, 1] m, bound 5 x 1 + 1 = 6 m):
    a jump to x = 10 m (on the reference's later part, 9 m outside the box) is a divergence.

    Written against a mutation-run survivor of dmeda_ctrl/fmu/master.py.
    """
    from dmeda_ctrl.models.reference import table_reference
    from dmeda_ctrl.models.tracking_loop import closed_loop

    tt = np.linspace(5.0, 45.0, 401)
    n = tt.size
    ref = table_reference(tt, 0.5 * (tt - 5.0), np.zeros(n), np.zeros(n), np.full(n, 0.5), np.zeros(n))
    loop = closed_loop(reference=ref)
    assert loop.t0 == 5.0
    t = 5.0 + np.arange(201) * 1e-2
    states = np.tile(loop.x0(), (t.size, 1))
    states[:, 0] = 0.5 * (t - 5.0)  # on the reference
    check_divergence(loop, t, states, loop.p0)
    states[-1, 0] = 10.0
    with pytest.raises(DivergenceError, match=r"position 9 m away from the reference \(bound 6 m\)"):
        check_divergence(loop, t, states, loop.p0)


def test_a_centre_of_mass_offset_the_fmu_would_ignore_is_refused():
    """The master does not set com_offset on the plant FMU: a loop with d ≠ 0 would be
    co-simulated against a plant with d = 0 without a word; it is refused before any FMU
    is opened (the path need not exist)."""
    import dataclasses

    from dmeda_ctrl.config import Config
    from dmeda_ctrl.errors import FMUInputError
    from dmeda_ctrl.fmu.export import build_closed_loop
    from dmeda_ctrl.fmu.master import cosimulate

    cfg = Config()
    cfg = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, com_offset=0.05))
    loop = build_closed_loop("line", cfg)
    with pytest.raises(FMUInputError, match=r"com_offset = 0.05: the master does not set it"):
        cosimulate("no-such-plant.fmu", loop, duration=0.1, step=0.01)


# --------------------------------------------------------------------------- the discrete controller
@pytest.mark.parametrize("fmi, substeps", [(3, 4), (2, 4), (3, 1)])
def test_a_discrete_controller_cosimulated_equals_the_sampled_robot_run(fmi, substeps):
    """``controller=`` a discrete DME-DA (T = 4 ms, Tustin, current form, one sample of delay):
    at every sample the co-simulated plant, observer and torques equal
    :func:`simulate_sampled_robot` (``track --period``'s run) with its plant RK4 at T / substeps.
    ME plant: the master's RK4 at ``me_step`` = T / substeps; CS plant (FMI 2): its own RK4 at
    1 ms (so substeps 4).  The same arithmetic in C and in CasADi: 1e-11 (measured 5e-14 in
    the states, 2e-13 N·m in the torques); the metrics to 1e-9 relative."""
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da
    from dmeda_ctrl.models.sampled_robot import sampled_robot_result, simulate_sampled_robot

    loop = cache.closed_loop("circle")
    T = 4e-3
    ctrl = discretise_dme_da(T, "tustin", "current", config=loop.config, delay_samples=1)
    res = cosimulate(cache.plant_fmu(fmi), loop, duration=1.0, step=T, controller=ctrl, me_step=T / substeps)
    run = simulate_sampled_robot(loop, ctrl, 1.0, substeps=substeps)
    nat = sampled_robot_result(loop, ctrl, run, {})
    assert res.t.shape == nat.t.shape and np.allclose(res.t, nat.t, rtol=0, atol=1e-12)
    assert np.max(np.abs(res.states - nat.states)) < 1e-11
    assert np.max(np.abs(res.torques - nat.torques)) < 1e-11
    assert res.metrics.position_error_max == pytest.approx(nat.metrics.position_error_max, rel=1e-9)
    m = res.meta
    assert (m["period"], m["discretisation"], m["form"], m["delay_samples"], m["steps_per_sample"]) == (
        T,
        "tustin",
        "current",
        1,
        1,
    )


def test_a_discrete_controller_samples_every_t_over_step_points_and_holds():
    """Communication step T / 4: the torques change only at the samples, between them held; at
    the samples the run is the one at step T (ME plant at the same 1 ms RK4): 1e-11."""
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da

    loop = cache.closed_loop("line")
    T = 4e-3
    ctrl = discretise_dme_da(T, config=loop.config)
    fine = cosimulate(cache.plant_fmu(3), loop, duration=0.4, step=T / 4, controller=ctrl, me_step=1e-3)
    coarse = cosimulate(cache.plant_fmu(3), loop, duration=0.4, step=T, controller=ctrl, me_step=1e-3)
    assert fine.meta["steps_per_sample"] == 4 and fine.t.size == 4 * (coarse.t.size - 1) + 1
    tau = fine.torques[:-1].reshape(-1, 4, 2)
    assert np.array_equal(tau, np.repeat(tau[:, :1], 4, axis=1))  # held between samples
    assert not np.array_equal(tau[0, 0], tau[1, 0])  # and they change at the samples
    assert np.max(np.abs(fine.states[::4] - coarse.states)) < 1e-11
    assert np.max(np.abs(fine.torques[::4] - coarse.torques)) < 1e-11


def test_a_discrete_controller_is_refused_where_it_cannot_run():
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da

    loop = cache.closed_loop("line")
    ctrl = discretise_dme_da(4e-3, config=loop.config)
    fmu = cache.plant_fmu(3)
    with pytest.raises(FMUInputError, match=r"the communication step 0\.003 s must divide --period 0\.004 s"):
        cosimulate(fmu, loop, duration=0.1, step=3e-3, controller=ctrl)
    with pytest.raises(FMUInputError, match="must divide"):
        cosimulate(fmu, loop, duration=0.1, step=8e-3, controller=ctrl)
    with pytest.raises(FMUInputError, match="coupling 'zoh', not 'stage'"):
        cosimulate(fmu, loop, duration=0.1, step=4e-3, coupling="stage", controller=ctrl)
    with pytest.raises(FMUInputError, match="controller must be a DiscreteDmeDa"):
        cosimulate(fmu, loop, duration=0.1, step=4e-3, controller="zoh")


def test_a_discrete_controller_that_destabilises_the_loop_is_a_divergence_error():
    """A forward-Euler ESO at T = 0.1 s (|pole| > 1): DivergenceError, not a result."""
    from dmeda_ctrl.errors import DivergenceError
    from dmeda_ctrl.models.discrete_robot import discretise_dme_da

    loop = cache.closed_loop("line")
    ctrl = discretise_dme_da(0.1, "euler", config=loop.config)
    assert not ctrl.observer.is_stable
    with pytest.raises(DivergenceError, match="diverged at t = "):
        cosimulate(cache.plant_fmu(3), loop, duration=1.0, step=0.1, controller=ctrl, me_step=1e-3)
