"""models/user_model.py: a user's model with names (undefined parameters, start values), the
parameter setter's checks, the ADRC settings and the model's ``--config`` file."""

from __future__ import annotations

import casadi as ca
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.layouts import layout
from dmeda_ctrl.models.user_model import ControllerSpec, load_model_config, named_model, set_parameters


def _msd() -> ca.Function:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 3)
    xdot = ca.vertcat(x[1], (u - p[1] * x[1] - p[2] * x[0]) / p[0])
    return ca.Function("msd", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"])


def test_named_model_names_defaults_and_undefined_parameters():
    model = named_model(
        {
            "ode": _msd(),
            "states": [("pos", "m"), ("vel", "m/s")],
            "inputs": ["F"],
            "parameters": [("m", "kg", "mass", 2.0), "c", ("k", "N/m", "stiffness", 5.0)],
            "start": {"pos": 0.1},
            "units": {"F": "N"},
        },
        "--model msd.py:model()",
    )
    assert model.states.names == ("pos", "vel") and model.inputs.signal("F").unit == "N"
    assert model.undefined == ("c",)  # a bare name has no value: it must be set before use
    assert model.states.defaults[0] == 0.1
    with pytest.raises(ModelError, match=r"--model m.py: start: unknown variable 'poss'; did you mean 'pos'"):
        named_model(
            {
                "ode": _msd(),
                "states": ["pos", "vel"],
                "inputs": ["F"],
                "parameters": ["m", "c", "k"],
                "start": {"poss": 1.0},
            },
            "--model m.py",
        )


def test_set_parameters_checks_names_values_and_bounds():
    lay = layout("p", [("m", "kg", "mass", 1.0, 1e-9), ("c", "N.s/m", "damping", 0.5, 0.0, 10.0)])
    new = set_parameters(lay, {"m": "2.5", "c": 3})
    assert new.defaults.tolist() == [2.5, 3.0] and lay.defaults.tolist() == [1.0, 0.5]  # a copy
    assert set_parameters(lay, {}) is lay
    bad = [
        ({"mass": 1.0}, r"--set: unknown parameter 'mass'"),
        ({"m": "heavy"}, r"--set: m must be a number, got 'heavy'"),
        ({"m": float("nan")}, r"--set: m must be finite"),
        ({"m": 0.0}, r"--set: m = 0 lies outside its bounds \[1e-09, inf\]"),
        ({"c": 11.0}, r"--set: c = 11 lies outside its bounds \[0, 10\]"),
    ]
    for values, message in bad:
        with pytest.raises(ModelError, match=message):
            set_parameters(lay, values)


def test_controller_spec_checks_merges_and_reads_tables():
    base = ControllerSpec(output="pos", b0=2.0, controller_bandwidth=3.0)
    merged = base.merged(ControllerSpec(b0=4.0))
    assert (merged.output, merged.b0, merged.controller_bandwidth) == ("pos", 4.0, 3.0)
    assert base.merged(None) is base and base.given and not ControllerSpec().given
    assert ControllerSpec.from_mapping({"output": "vel"}).output == "vel"
    with pytest.raises(ModelError, match=r"\[controller\]: unknown key 'outpt'; did you mean 'output'"):
        ControllerSpec.from_mapping({"outpt": "pos"})
    with pytest.raises(ModelError, match="b0 must be non-zero"):
        ControllerSpec(b0=0.0)
    with pytest.raises(ModelError, match="controller_bandwidth must be a finite number > 0, got -1"):
        ControllerSpec(controller_bandwidth=-1)
    with pytest.raises(ModelError, match="controller kind must be 'adrc', got 'pid'"):
        ControllerSpec(kind="pid")


def test_load_model_config_reads_its_four_tables(tmp_path):
    f = tmp_path / "msd.toml"
    f.write_text(
        '[controller]\noutput = "pos"\nb0 = 0.5\n[parameters]\nk = 4.0\n[x0]\npos = 0.2\n[u0]\nF = 1.0\n'
    )
    cfg = load_model_config(f)
    assert (cfg.controller.output, cfg.controller.b0) == ("pos", 0.5)
    assert (cfg.parameters, cfg.x0, cfg.u0, cfg.path) == ({"k": 4.0}, {"pos": 0.2}, {"F": 1.0}, str(f))
    for text, message in [
        ("[paramters]\nk = 1\n", r"unknown section \[paramters\]; did you mean 'parameters'"),
        ("x0 = 3\n", r"\[x0\] must be a table, got int"),
        ("[controller\n", "invalid TOML"),
        ("[controller]\nomega = 1\n", r"msd.toml: \[controller\]: unknown key 'omega'"),
    ]:
        f.write_text(text)
        with pytest.raises(ModelError, match=message):
            load_model_config(f)
