"""The model entry point: ``resolve_model`` (models/entry.py), its loader and operating point."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIXTURES

from dmeda_ctrl.errors import FMUInputError, ModelError
from dmeda_ctrl.fmu.export import load_model
from dmeda_ctrl.models.adrc import ADRCLoop
from dmeda_ctrl.models.entry import model_names, resolve_model, with_observer_bandwidth
from dmeda_ctrl.models.model_file import run_model_file
from dmeda_ctrl.models.user_model import ControllerSpec, load_model_config

PLANTS = FIXTURES / "models" / "plants.py"
ADRC = ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0)


def _ref(func: str) -> str:
    return f"{PLANTS}:{func}"


def test_a_model_is_closed_by_adrc_at_an_equilibrium():
    ml = resolve_model(_ref("msd"), controller=ADRC)
    assert isinstance(ml.loop, ADRCLoop) and ml.model is not None
    assert ml.loop.states.names == ("pos", "vel", "eso_z1", "eso_z2", "eso_z3")
    assert ml.loop.inputs.names == ("pos_ref",) and ml.control_inputs == ("F",)
    np.testing.assert_array_equal(ml.p0, [1.0, 0.4, 2.0])
    assert ml.residual == 0.0
    assert np.abs(np.asarray(ml.loop.f(ml.x0, ml.u0, ml.p0))).max() == 0.0


def test_a_tuple_and_a_returned_loop_give_the_same_loop():
    direct = resolve_model(_ref("msd"), controller=ADRC)
    as_tuple = resolve_model(_ref("msd_tuple"), controller=ADRC)
    returned = resolve_model(_ref("msd_loop"))
    assert returned.model is None and returned.controller is None
    for ml in (as_tuple, returned):
        x = np.linspace(0.1, 0.5, 5)
        np.testing.assert_allclose(
            np.asarray(ml.loop.f(x, [0.3], ml.p0)), np.asarray(direct.loop.f(x, [0.3], direct.p0)), rtol=1e-14
        )


def test_trim_solves_the_static_force_of_the_spring():
    """At pos = 0.5 the spring needs F = k·pos = 1 N: the ESO's disturbance estimate is −b0·F."""
    with pytest.raises(ModelError, match=r"not an equilibrium: dvel/dt = -1; pass --trim to solve F"):
        resolve_model(_ref("msd"), controller=ADRC, x0={"pos": 0.5})
    ml = resolve_model(_ref("msd"), controller=ADRC, x0={"pos": 0.5}, trim=True)
    assert ml.trimmed and ml.u0[0] == 0.5  # the set-point is the output's value
    assert ml.x0[-1] == pytest.approx(-1.0, rel=1e-12)
    force = float(np.asarray(ml.loop.control(ml.x0, ml.u0, ml.p0)).ravel()[0])
    assert force == pytest.approx(2.0 * 0.5, rel=1e-12)
    # the same point given explicitly needs no trim
    same = resolve_model(_ref("msd"), controller=ADRC, x0={"pos": 0.5}, u0={"F": 1.0})
    np.testing.assert_allclose(same.x0, ml.x0, rtol=1e-12, atol=1e-15)


def test_trim_reports_a_state_no_constant_input_holds():
    spec = ControllerSpec(output="omega", b0=2.0, controller_bandwidth=5.0)
    with pytest.raises(ModelError, match=r"dtheta/dt = 1; no constant V holds this state \(--trim\)"):
        resolve_model(_ref("motor"), controller=spec, x0={"omega": 1.0}, trim=True)


def test_parameters_by_name_with_did_you_mean_and_bounds():
    ml = resolve_model(_ref("msd"), controller=ADRC, parameters={"k": 3.5})
    assert ml.p0[2] == 3.5 and ml.loop.parameters.defaults[2] == 3.5
    with pytest.raises(ModelError, match=r"--set: unknown parameter 'kk'; did you mean 'k'\?"):
        resolve_model(_ref("msd"), controller=ADRC, parameters={"kk": 1.0})
    with pytest.raises(ModelError, match=r"--set: m = -1 lies outside its bounds \[1e-09, inf\]"):
        resolve_model(_ref("msd"), controller=ADRC, parameters={"m": -1.0})
    with pytest.raises(ModelError, match=r"--set: c must be a number, got 'x'"):
        resolve_model(_ref("msd"), controller=ADRC, parameters={"c": "x"})
    with pytest.raises(ModelError, match=r"--set: unknown parameter 'mas'; did you mean 'mass'\?"):
        resolve_model("robot", parameters={"mas": 3.0})
    assert resolve_model("robot", parameters={"mass": 30.0}).config.robot.mass == 30.0


def test_parameters_without_defaults_are_named_and_settable():
    with pytest.raises(ModelError, match=r"parameter\(s\) 'm', 'c', 'k' have no default value; set them"):
        resolve_model(_ref("msd_no_defaults"), controller=ADRC)
    with pytest.raises(ModelError, match=r"parameter\(s\) 'k' have no default"):
        resolve_model(_ref("msd_no_defaults"), controller=ADRC, parameters={"m": 1.0, "c": 0.1})
    ml = resolve_model(_ref("msd_no_defaults"), controller=ADRC, parameters={"m": 1.0, "c": 0.1, "k": 2.0})
    np.testing.assert_array_equal(ml.p0, [1.0, 0.1, 2.0])


@pytest.mark.parametrize(
    "func, match",
    [
        ("nothere", r"--model plants.py: no function 'nothere'; did you mean|functions:"),
        ("raises", r"plants.py:raises\(\) failed: RuntimeError: no model today"),
        ("exits", r"plants.py:exits\(\) failed: it called sys.exit\(3\)"),
        ("wrong_type", r"plants.py:wrong_type\(\) must return a model with ode\(\).*got int"),
    ],
)
def test_a_bad_model_file_is_one_model_error(func, match):
    with pytest.raises(ModelError, match=match):
        resolve_model(_ref(func), controller=ADRC)


def test_sys_exit_at_import_is_a_failed_model_file(tmp_path):
    f = tmp_path / "bye.py"
    f.write_text("import sys\nsys.exit('bye')\n")
    with pytest.raises(ModelError, match=r"bye.py: running the file failed: it called sys.exit\('bye'\)"):
        run_model_file(f"{f}:model")
    with pytest.raises(FMUInputError, match=r"running the file failed: it called sys.exit"):
        load_model(f"{f}:model")  # fmu's loader is the same one


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            {"controller": ControllerSpec(output="poss", b0=1.0, controller_bandwidth=2.0)},
            r"--output 'poss': the model has no state 'poss'; did you mean 'pos'\?",
        ),
        (
            {"controller": ControllerSpec(output="pos", control_input="G", b0=1.0, controller_bandwidth=2.0)},
            r"--control-input 'G': the model has no input 'G'",
        ),
        (
            {"controller": ControllerSpec(output="pos")},
            r"returned a model, not a closed loop: .*--b0, --controller-bandwidth",
        ),
        ({"controller": ADRC, "x0": {"eso_z1": 1.0}}, r"--x0 eso_z1: an observer state"),
        (
            {"controller": ADRC, "x0": {"posx": 1.0}},
            r"--x0: unknown plant state 'posx'; did you mean 'pos'\?",
        ),
        (
            {"controller": ADRC, "u0": {"pos_ref": 1.0}},
            r"--u0 pos_ref: the set-point is the value of pos at x0",
        ),
    ],
)
def test_bad_channels_and_points(kwargs, match):
    with pytest.raises(ModelError, match=match):
        resolve_model(_ref("msd"), **kwargs)


def test_controller_options_are_refused_for_a_loop_and_the_robot():
    with pytest.raises(ModelError, match=r"returned a closed loop: --output/--b0/... apply to models only"):
        resolve_model(_ref("msd_loop"), controller=ADRC)
    with pytest.raises(ModelError, match=r"for a user model, not the robot"):
        resolve_model("robot", controller=ADRC)
    with pytest.raises(
        ModelError,
        match=r"neither a built-in \(robot, cartpole, dcmotor\) nor FILE.py:FUNC; did you mean 'cartpole'",
    ):
        resolve_model("cartpol")


def test_builtin_cartpole_and_its_parameter_dependent_b0():
    assert model_names() == ("robot", "cartpole", "dcmotor")
    ml = resolve_model("cartpole", parameters={"M": 2.0})
    assert ml.controller.b0 == 0.5 and ml.loop.b0 == 0.5
    assert ml.controller.controller_bandwidth == 1.5 and ml.controller.observer_bandwidth == 8.0
    mine = resolve_model("cartpole", controller=ControllerSpec(b0=0.7))
    assert mine.loop.b0 == 0.7


def test_with_observer_bandwidth_keeps_the_plant_point():
    ml = resolve_model(_ref("msd"), controller=ADRC, x0={"pos": 0.5}, trim=True)
    fast = with_observer_bandwidth(ml, 30.0)
    assert fast.loop.eso.bandwidth == 30.0
    np.testing.assert_allclose(fast.x0, ml.x0, rtol=1e-12)
    assert fast.residual <= 1e-12
    with pytest.raises(ModelError, match="only a model closed by ADRC here"):
        with_observer_bandwidth(resolve_model(_ref("msd_loop")), 30.0)


def test_model_config_file(tmp_path):
    f = tmp_path / "msd.toml"
    f.write_text(
        '[controller]\nkind = "adrc"\noutput = "pos"\nb0 = 1.0\ncontroller_bandwidth = 2.0\n'
        "[parameters]\nk = 4.0\n[x0]\npos = 0.25\n[u0]\nF = 1.0\n"
    )
    cfg = load_model_config(f)
    assert cfg.controller == ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0)
    ml = resolve_model(
        _ref("msd"), controller=cfg.controller, parameters=cfg.parameters, x0=cfg.x0, u0=cfg.u0
    )
    assert ml.x0[0] == 0.25 and ml.p0[2] == 4.0  # k·pos = 1 N: an equilibrium
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\noutputs = "pos"\n')
    with pytest.raises(ModelError, match=r"\[controller\]: unknown key 'outputs'; did you mean 'output'\?"):
        load_model_config(bad)
    bad.write_text("[controler]\n")
    with pytest.raises(ModelError, match=r"unknown section \[controler\]; did you mean 'controller'\?"):
        load_model_config(bad)
    bad.write_text('[controller]\nkind = "pid"\n')
    with pytest.raises(ModelError, match="controller kind must be 'adrc', got 'pid'"):
        load_model_config(bad)


def test_a_time_varying_ode_and_a_broken_loop_are_refused():
    with pytest.raises(ModelError, match=r"time-varying ode\(t, x, u, p\) has no operating point"):
        resolve_model(
            _ref("time_varying"), controller=ControllerSpec(output="y", b0=1.0, controller_bandwidth=1.0)
        )
    with pytest.raises(ModelError, match=r"broken_loop\(\): the loop's 'cut' must be a casadi.Function"):
        resolve_model(_ref("broken_loop"))


def test_the_dc_motor_built_in_is_the_example_closed_on_its_angle():
    """``--model dcmotor`` = examples/dc_motor.py:motor closed by ADRC on θ with b0 = K/(J L)
    = 2 and ω_c = 5 (the docs page's angle loop): the same closed-loop Jacobian (exactly)."""
    from dmeda_ctrl.analysis.linearisation import linearise
    from examples import dc_motor

    spec = ControllerSpec(output="theta", b0=2.0, controller_bandwidth=5.0)
    builtin = resolve_model("dcmotor")
    assert builtin.controller.b0 == 2.0 and builtin.controller.output == "theta"
    example = resolve_model(f"{dc_motor.__file__}:motor", controller=spec)
    a = linearise(builtin.loop, builtin.x0, builtin.u0, builtin.p0).A
    b = linearise(example.loop, example.x0, example.u0, example.p0).A
    assert a.shape == (7, 7) and np.array_equal(a, b)
