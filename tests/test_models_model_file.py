"""models/model_file.py: running a user's FILE.py:FUNC and classifying what it returned; every
failure is one line naming the file and the problem."""

from __future__ import annotations

import sys

import casadi as ca
import pytest

from dmeda_ctrl.errors import ConfigError, ModelError
from dmeda_ctrl.models.model_file import (
    identifier_from,
    load_model_arguments,
    model_arguments,
    run_model_file,
)


def _ode() -> ca.Function:
    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    return ca.Function("ode", [x, u, p], [-p * x + u], ["x", "u", "p"], ["xdot"])


@pytest.mark.parametrize(
    ("name", "identifier"), [("my-model.py", "my_model"), ("2nd.py", "m_2nd"), ("plant.v2.py", "plant_v2")]
)
def test_identifier_from_a_file_name(name, identifier):
    assert identifier_from(name) == identifier and identifier.isidentifier()


def test_the_function_runs_in_a_fresh_module_and_its_value_comes_back(tmp_path):
    f = tmp_path / "lag.py"
    f.write_text(
        "import casadi as ca\nCALLS = []\ndef model():\n    CALLS.append(1)\n    return {'ode': 3}\n"
    )
    value, where = run_model_file(f"{f}:model")
    assert value == {"ode": 3} and where == "--model lag.py:model()"
    again, _ = run_model_file(f"{f}:model")
    assert again == {"ode": 3} and "dmeda_user_model_lag" not in sys.modules  # not left behind


@pytest.mark.parametrize(
    ("source", "reference", "message"),
    [
        ("def model():\n    return 1\n", "{f}", r"--model must be FILE.py:FUNC, got"),
        ("def model():\n    return 1\n", "{f}:1x", r"--model must be FILE.py:FUNC"),
        ("def modle():\n    return 1\n", "{f}:model", r"m.py: no function 'model'; did you mean 'modle'\?"),
        ("def a():\n    return 1\n", "{f}:zzz", r"m.py: no function 'zzz'; functions: a"),
        ("raise KeyError('k')\n", "{f}:model", r"m.py: running the file failed: KeyError: 'k'"),
        (
            "def model():\n    raise SystemExit(3)\n",
            "{f}:model",
            r"m.py:model\(\) failed: it called sys.exit\(3\)",
        ),
    ],
)
def test_failures_are_one_line_naming_the_file(tmp_path, source, reference, message):
    f = tmp_path / "m.py"
    f.write_text(source)
    with pytest.raises(ModelError, match=message):
        run_model_file(reference.format(f=f))


def test_a_missing_or_non_python_file_raises_the_callers_error(tmp_path):
    with pytest.raises(ConfigError, match="--model file must be a .py file, got 'm.txt'"):
        run_model_file(f"{tmp_path / 'm.txt'}:model", error=ConfigError)
    with pytest.raises(ConfigError, match="nope.py"):
        run_model_file(f"{tmp_path / 'nope.py'}:model", error=ConfigError)


def test_model_arguments_from_each_accepted_shape():
    ode = _ode()
    assert model_arguments(ode, "w") == {"ode": ode}
    assert model_arguments((ode, ["x"], ["u"], ["p"]), "w") == {
        "ode": ode,
        "states": ["x"],
        "inputs": ["u"],
        "parameters": ["p"],
    }
    assert model_arguments({"ode": ode, "states": ["x"]}, "w") == {"ode": ode, "states": ["x"]}
    with pytest.raises(ModelError, match="w returned an unknown key 'state'; did you mean 'states'"):
        model_arguments({"ode": ode, "state": ["x"]}, "w")
    with pytest.raises(ModelError, match="w returned a dict without 'ode'"):
        model_arguments({"states": ["x"]}, "w")
    with pytest.raises(
        ModelError, match=r"w must return \(ode, states, inputs, parameters\[, outputs\]\), got 2 items"
    ):
        model_arguments((ode, ["x"]), "w")
    with pytest.raises(ModelError, match="w must return a model with ode.*got int"):
        model_arguments(3, "w")


def test_load_model_arguments_runs_and_classifies(tmp_path):
    f = tmp_path / "decay.py"
    f.write_text(
        "import casadi as ca\n"
        "def model():\n"
        "    x, u, p = ca.SX.sym('x'), ca.SX.sym('u'), ca.SX.sym('p')\n"
        "    return ca.Function('ode', [x, u, p], [-p * x + u]), ['x'], ['u'], ['k']\n"
    )
    args = load_model_arguments(f"{f}:model")
    assert sorted(args) == ["inputs", "ode", "parameters", "states"] and args["parameters"] == ["k"]
    assert float(args["ode"](2.0, 1.0, 0.5)) == 0.0  # −0.5·2 + 1
