"""fmu/loop_export.py export_loop_fmu: one entry point for every resolved model, the robot included.

The entry point must write the same FMU as the exporter it dispatches to: the same
modelDescription.xml but for the generation date and the GUID / instantiation token, and
the same FMPy run bit for bit.  Three pairs of compilations (the robot's plant, a model's
plant, a model's discrete controller); the option checks compile nothing.
"""

from __future__ import annotations

import dataclasses
import re
import zipfile

import fmpy
import numpy as np
import pytest

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.fmu.discrete_controller import export_discrete_controller_fmu
from dmeda_ctrl.fmu.export import export_model, export_plant_fmu, resolve_plant
from dmeda_ctrl.fmu.loop_export import check_export_options, export_loop_fmu
from dmeda_ctrl.models.discrete_control import discretise
from dmeda_ctrl.models.entry import resolve_model


def _description(path):
    text = zipfile.ZipFile(path).read("modelDescription.xml").decode()
    return re.sub(r'(generationDateAndTime|guid|instantiationToken)="[^"]*"', r'\1=""', text)


def _folders(tmp_path):
    for name in ("a", "b"):  # the same file name in each: the same model identifier
        (tmp_path / name).mkdir()


def _assert_same_fmu(a, b, **run):
    """Same modelDescription (dates and GUIDs masked) and bitwise-equal FMPy runs of *a* and *b*."""
    assert _description(a) == _description(b)
    ra, rb = fmpy.simulate_fmu(str(a), **run), fmpy.simulate_fmu(str(b), **run)
    assert ra.dtype.names == rb.dtype.names and len(ra) == len(rb) > 10
    for name in ra.dtype.names:
        assert np.array_equal(ra[name], rb[name]), name  # bitwise: tolerance 0


def test_robot_plant_is_the_robot_exporters_fmu(tmp_path):
    """--model robot --kind plant, with a --set mass: export_plant_fmu of the resolved configuration."""
    _folders(tmp_path)
    ml = resolve_model("robot", parameters={"mass": 12.0})
    a = export_loop_fmu(ml, "plant", tmp_path / "a" / "plant.fmu", fmi=2).path
    b = export_plant_fmu(tmp_path / "b" / "plant.fmu", ml.config.robot, fmi=2).path
    assert ml.config.robot.mass == 12.0 and "mass" in _description(a)
    _assert_same_fmu(a, b, stop_time=0.2, output_interval=0.01, start_values={"tau_r": 0.5})


def test_model_plant_of_the_resolved_loop_is_the_unclosed_models(tmp_path):
    """The plant of the closed cart-pole loop = the plant of resolve_plant = export_model of the model."""
    _folders(tmp_path)
    ml = resolve_model("cartpole", parameters={"M": 2.0})
    a = export_loop_fmu(ml, "plant", tmp_path / "a" / "cp.fmu").path
    open_ml = resolve_plant("cartpole", {"M": 2.0})
    assert open_ml.loop is None and np.array_equal(open_ml.p0, ml.model.p0)
    m = ml.model
    kw = dict(states=m.states, inputs=m.inputs, parameters=m.parameters, description="cartpole (plant)")
    b = export_model(m.f, tmp_path / "b" / "cp.fmu", outputs=m.output_function, **kw).path
    _assert_same_fmu(a, b, stop_time=0.2, output_interval=0.01, start_values={"theta": 0.1, "F": 0.2})


def test_model_discrete_controller_is_the_discretised_loops(tmp_path):
    """--model cartpole --kind controller --period 0.01: discretise(...) started at the operating point."""
    _folders(tmp_path)
    ml = resolve_model("cartpole")
    a = export_loop_fmu(ml, "controller", tmp_path / "a" / "c.fmu", fmi=2, period=0.01, form="current").path
    ctrl = discretise(ml.loop, 0.01, "zoh", "current")
    n = ml.loop.states.group("plant").size
    ctrl = dataclasses.replace(ctrl, initial_state=ctrl.state_from_observer(np.asarray(ml.x0)[n:]))
    b = export_discrete_controller_fmu(ctrl, tmp_path / "b" / "c.fmu", fmi=2, identifier="c").path
    _assert_same_fmu(a, b, stop_time=0.3, output_interval=0.01, start_values={ctrl.output: 0.05})


@pytest.mark.parametrize(
    ("kind", "options", "message"),
    [
        ("model", {}, r"--kind 'model': a --model exports as plant, closed-loop, controller"),
        ("plant", {"period": 0.01}, r"--period applies to --kind controller .*not plant"),
        ("controller", {"period": 0.01, "interface": "ModelExchange"}, r"drop --interface me"),
        ("controller", {"period": 0.01, "fixed_step": 1e-3}, r"--fixed-step does not apply with --period"),
        (
            "plant",
            {"reference": "line"},
            r"--reference applies to --kind closed-loop or controller, not plant",
        ),
        (
            "controller",
            {"disturbance": "none"},
            r"--disturbance applies to --kind closed-loop; the controller",
        ),
        (
            "closed-loop",
            {"reference": "line"},
            r"--reference is an option of the robot model .*not of cartpole",
        ),
    ],
)
def test_options_the_kind_would_ignore_are_refused_before_any_build(tmp_path, kind, options, message):
    out = tmp_path / "x.fmu"
    with pytest.raises(FMUInputError, match=message):
        export_loop_fmu(resolve_model("cartpole"), kind, out, **options)
    assert not out.exists()


def test_check_export_options_accepts_what_each_kind_uses():
    check_export_options("closed-loop", reference="line", disturbance="none")
    check_export_options("controller", reference="circle", period=0.01, interface="cs")
    with pytest.raises(FMUInputError, match="not model"):
        check_export_options("model", reference="line")


def test_unstable_discrete_observer_and_the_robot_plant_name_are_refused(tmp_path):
    with pytest.raises(FMUInputError, match=r"the euler observer is unstable at --period 0.5 \(pole modulus"):
        export_loop_fmu(
            resolve_model("cartpole"), "controller", tmp_path / "c.fmu", period=0.5, method="euler"
        )
    with pytest.raises(FMUInputError, match=r"the robot's plant is resolve_model\('robot'\)'s"):
        resolve_plant("robot")
    with pytest.raises(FMUInputError, match=r"unknown parameter 'MM'; did you mean 'M'"):
        resolve_plant("cartpole", {"MM": 1.0})
    assert not (tmp_path / "c.fmu").exists()
