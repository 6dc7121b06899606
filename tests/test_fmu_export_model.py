"""``export_model``: any CasADi ode(x, u, p) as an FMU, each FMI version x interface vs solve_ivp.

The user model is a damped, driven pendulum (``fmu_cache.pendulum``); the independent
reference is ``scipy.integrate.solve_ivp`` (DOP853, rtol = atol = 1e-12) on the same
equations written in NumPy, so neither CasADi nor the FMU is on the reference path.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import casadi as ca
import dmeda_fmu_test_cache as cache  # registered by tests/conftest.py
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dmeda_ctrl.errors import FMUInputError
from dmeda_ctrl.layouts import Layout

DEFAULTS = {"mass": 1.5, "length": 0.7, "damping": 0.3, "gravity": 9.81}


def _pendulum_ivp(t_eval, x0, torque, mass, length, damping, gravity):
    def rhs(_t, x):
        return [x[1], (torque - damping * x[1] - mass * gravity * length * np.sin(x[0])) / (mass * length**2)]

    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), x0, method="DOP853", t_eval=t_eval, rtol=1e-12, atol=1e-12)
    assert sol.success
    phi, om = sol.y
    energy = 0.5 * mass * (length * om) ** 2 + mass * gravity * length * (1 - np.cos(phi))
    return sol.y.T, np.column_stack([length * np.sin(phi), -length * np.cos(phi), energy])


@pytest.mark.parametrize("fmi,interface", cache.MATRIX)
def test_exported_pendulum_matches_solve_ivp(fmi, interface):
    """ME: FMPy CVode (rtol 1e-12) vs solve_ivp <= 1e-7; CS: RK4 at 1 ms inside, 10 ms
    communication steps, vs solve_ivp <= 1e-7 (O(h^4)); outputs likewise; a tuned
    parameter (mass) acts."""
    from fmpy import simulate_fmu

    path = str(cache.pendulum_fmu(fmi, interface))
    start = {"torque": 0.2, "mass": 2.0}
    res = simulate_fmu(
        path, stop_time=5.0, output_interval=0.01, relative_tolerance=1e-12, start_values=start
    )
    keep = np.r_[0, np.flatnonzero(np.diff(res["time"]) > 0) + 1]
    t = res["time"][keep]
    states = np.column_stack([res[n][keep] for n in ("phi", "omega")])
    outputs = np.column_stack([res[n][keep] for n in ("bob_x", "bob_y", "energy")])
    ref_x, ref_y = _pendulum_ivp(t, [0.8, 0.0], 0.2, **{**DEFAULTS, "mass": 2.0})
    err_x, err_y = float(np.max(np.abs(states - ref_x))), float(np.max(np.abs(outputs - ref_y)))
    print(f"MATRIX model FMI{fmi} {interface.upper()} vs_solve_ivp states={err_x:.3g} outputs={err_y:.3g}")
    assert t.size == 501 and err_x < 1e-7 and err_y < 1e-7
    other, _ = _pendulum_ivp(t, [0.8, 0.0], 0.2, **DEFAULTS)
    assert np.max(np.abs(states - other)) > 1e-2  # the mass start value was used


def test_model_description_of_the_user_model():
    from fmpy import read_model_description

    md = read_model_description(str(cache.pendulum_fmu(3, "me")))
    var = {v.name: v for v in md.modelVariables}
    assert var["phi"].unit == "rad" and var["omega"].unit == "rad/s" and var["torque"].unit == "N.m"
    assert var["der(omega)"].unit == "rad/s2" and var["energy"].unit == "J"
    assert var["mass"].causality == "parameter" and float(var["mass"].start) == 1.5
    assert var["phi"].description == "pendulum angle from the downward vertical"
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (units["J"].kg, units["J"].m, units["J"].s) == (1, 2, -2)
    assert (units["N.m.s"].kg, units["N.m.s"].m, units["N.m.s"].s) == (1, 2, -1)


@dataclass(frozen=True)
class _Mechanical:
    """What export_model needs from a MechanicalModel: ode() and three layouts."""

    states: Layout
    inputs: Layout
    parameters: Layout
    _ode: ca.Function

    def ode(self) -> ca.Function:
        return self._ode


def test_mechanical_model_like_object_exports_with_its_layouts(tmp_path):
    from fmpy import read_model_description, simulate_fmu

    from dmeda_ctrl.fmu import export_model

    ode, _y, names = cache.pendulum()
    model = _Mechanical(names["states"], names["inputs"], names["parameters"], ode)
    res = export_model(model, tmp_path / "mech.fmu", fmi="2.0", interface="cs", step=1e-3)
    assert res.problems == () and res.identifier == "mech" and res.interface == "cs"
    md = read_model_description(str(res.path))
    assert [v.name for v in md.modelVariables][:3] == ["time", "phi", "omega"]
    sim = simulate_fmu(str(res.path), stop_time=1.0, output_interval=0.01, start_values={"torque": 0.2})
    ref, _ = _pendulum_ivp(sim["time"], [0.8, 0.0], 0.2, **DEFAULTS)
    assert np.max(np.abs(np.column_stack([sim["phi"], sim["omega"]]) - ref)) < 1e-8


def test_casadi_daebuilder_is_not_used(tmp_path, monkeypatch):
    from dmeda_ctrl.fmu import export_model

    def refuse(*_a, **_k):
        raise AssertionError("DaeBuilder must not be used by the exporter")

    monkeypatch.setattr(ca, "DaeBuilder", refuse)
    ode, y, names = cache.pendulum()
    assert export_model(ode, tmp_path / "p.fmu", outputs=y, **names).problems == ()


_X, _X3, _U, _P = ca.SX.sym("x", 2), ca.SX.sym("x", 3), ca.SX.sym("u", 1), ca.SX.sym("p", 4)
_TWO_INPUT_ODE = ca.Function("f", [_X, _P], [_X])
_VECTOR_OUTPUT = ca.Function("y", [_X, _U, _P], [_X])
_WRONG_SIZES = ca.Function("y", [_X3, _U, _P], [_X3[0]])


@pytest.mark.parametrize(
    "change, message",
    [
        ({"states": ["x y", "w"]}, r"states: .*identifier"),
        ({"states": ["phi", "phi"]}, r"states: .*duplicate signal names phi"),
        ({"states": ["time", "w"]}, r"states: the name 'time' is reserved"),
        ({"inputs": ["phi"]}, r"inputs: variable name 'phi' is used also in states"),
        ({"parameters": [("m", "kg", "", 1.0), ("L", "m", "", 1.0), ("c", "", "", 1.0), ("omega", "", "", 1.0)]},
         r"parameters: variable name 'omega' is used also in states"),
        ({"states": ["phi"]}, r"states: 1 names given for a model vector of 2 entries"),
        ({"states": "phi"}, r"states: give a list of names"),
        ({"parameters": ["m", "L", "c", "g"]}, r"parameters: no default value for 'm'"),
        ({"start": {"mas": 1.0}}, r"start: unknown variable 'mas'; did you mean 'mass'\?"),
        ({"start": {"phi": float("nan")}}, r"states: start value of 'phi' is not finite"),
        ({"units": {"phi": "furlong"}}, r"states entry 'phi': bad unit 'furlong'"),
        ({"units": {"phi": "m//s"}}, r"bad unit 'm//s'"),
        ({"interface": "fmu"}, r"interface must be 'me'"),
        ({"fmi": "4.0"}, r"fmi must be 3 or 2"),
        ({"identifier": "1abc"}, r"identifier: .*C identifier"),
        ({"step": 0.0}, r"fixed_step must be a positive"),
        ({"ode": "f"}, r"ode: expected a casadi.Function"),
        ({"ode": _TWO_INPUT_ODE}, r"ode: must take \(x, u, p\)"),
        ({"outputs": _VECTOR_OUTPUT}, r"outputs: output 'o0' has 2 entries"),
        ({"outputs": (_WRONG_SIZES, ["a"])}, r"outputs: takes \(x, u, p\) of sizes \[3, 1, 4\]"),
    ],
)  # fmt: skip
def test_export_model_bad_input_is_one_line_naming_the_argument(tmp_path, change, message):
    from dmeda_ctrl.fmu import export_model

    ode, _y, names = cache.pendulum()
    kwargs = {**names, **change}
    with pytest.raises(FMUInputError, match=message) as info:
        export_model(kwargs.pop("ode", ode), tmp_path / "bad.fmu", **kwargs)
    assert "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_ode_output_size_must_match_states(tmp_path):
    from dmeda_ctrl.fmu import export_model

    ode = ca.Function("ode", [_X, _U, _P], [_X[0]])
    with pytest.raises(FMUInputError, match=r"ode: must return one output xdot with 2 entries"):
        export_model(ode, tmp_path / "a.fmu", states=["a", "b"], inputs=["c"], parameters=list("defg"))


_MODEL_FILE = """
import casadi as ca

def pendulum():
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 2)
    xdot = ca.vertcat(x[1], u - p[1] * x[1] - p[0] * ca.sin(x[0]))
    return {
        "ode": ca.Function("ode", [x, u, p], [xdot]),
        "states": ["phi", "omega"],
        "inputs": ["torque"],
        "parameters": ["g_over_l", "damping"],
        "start": {"g_over_l": 9.81, "damping": 0.1, "phi": 0.5},
        "units": {"phi": "rad", "omega": "rad/s", "g_over_l": "1/s2", "damping": "1/s"},
    }

def as_tuple():
    d = pendulum()
    return (d["ode"], d["states"], d["inputs"], ["a", "b"])

def broken():
    raise RuntimeError("boom")


def exits():
    import sys

    sys.exit(0)
"""


def test_cli_exports_a_model_file(cli, tmp_path):
    src = tmp_path / "my_model.py"
    src.write_text(_MODEL_FILE)
    out = tmp_path / "out" / "pend.fmu"
    out.parent.mkdir()
    proc = cli(
        "fmu",
        "export",
        "--model",
        f"{src}:pendulum",
        "--fmi",
        "2",
        "--interface",
        "me",
        "--out",
        str(out),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["interface"] == "ModelExchange" and info["fmi_version"] == "2.0" and info["problems"] == []
    assert info["kind"] == "model" and info["variables"][:2] == ["phi", "omega"]
    proc = cli("fmu", "validate", str(out), "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout)["valid"] is True


@pytest.mark.parametrize(
    "model, message",
    [
        ("{dir}/missing.py:pendulum", "--model file"),
        ("{dir}/my_model.py:pendulm", "no function 'pendulm'; did you mean 'pendulum'"),
        ("{dir}/my_model.py:broken", r"broken\(\) failed: RuntimeError: boom"),
        ("{dir}/my_model.py:as_tuple", "parameters: no default value for 'a'"),
        ("{dir}/my_model.py", "--model must be FILE.py:FUNC"),
        ("{dir}/my_model.txt:pendulum", "must be a .py file"),
        # sys.exit() in user code is a failed model file, not a successful run without an FMU
        ("{dir}/my_model.py:exits", r"my_model.py:exits\(\) failed: it called sys.exit\(0\)"),
        (
            "{dir}/exits_at_import.py:pendulum",
            r"exits_at_import.py: running the file failed: it called sys.exit\(0\)",
        ),
    ],
)
def test_cli_model_bad_input_exits_2(cli, tmp_path, model, message):
    import re

    (tmp_path / "my_model.py").write_text(_MODEL_FILE)
    (tmp_path / "my_model.txt").write_text(_MODEL_FILE)
    (tmp_path / "exits_at_import.py").write_text("import sys\n\nsys.exit(0)\n" + _MODEL_FILE)
    out = tmp_path / "x.fmu"
    proc = cli("fmu", "export", "--model", model.format(dir=tmp_path), "--out", str(out))
    assert proc.returncode == 2, proc.stderr
    assert re.search(message, proc.stderr) and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_model_whose_derivative_is_nan_fails_in_one_plain_line(tmp_path, capfd):
    """CVode on a NaN derivative: one line naming the solver's reason, without SUNDIALS' own
    '[ERROR][rank 0][<FMPy's build path>]' line on file descriptor 2 or the path in the error."""
    from dmeda_ctrl.cli import main
    from dmeda_ctrl.fmu import export_model

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u"), ca.SX.sym("p")
    ode = ca.Function("ode", [x, u, p], [ca.sqrt(p - 2) * x + u])  # sqrt(-1): NaN
    names = {"states": ["x"], "inputs": ["u"], "parameters": ["a"], "start": {"a": 1.0, "x": 1.0}}
    fmu = tmp_path / "nan.fmu"
    assert export_model(ode, fmu, **names).problems == ()
    capfd.readouterr()
    for timeout in ("0", "60"):  # in this process, and in the wall-limited child
        assert main(["fmu", "simulate", str(fmu), "--duration", "1", "--timeout", timeout]) == 1
        err = capfd.readouterr().err
        assert len(err.splitlines()) == 1, err
        assert err.startswith(
            "dmeda fmu simulate: error: nan.fmu: FMPy simulation failed (CVode error (code -4): At t = 0"
        )
        assert "[ERROR]" not in err and "cvode.c" not in err and "corrector convergence test failed" in err
    # the co-simulation master's CVODE (a system of this one FMU): the same, one line
    system = tmp_path / "nan.toml"
    system.write_text('[fmus]\nm = "nan.fmu"\n\n[simulation]\nstep = 1e-2\nduration = 0.5\n')
    assert main(["fmu", "cosim", "--system", str(system), "--solver", "cvode"]) == 1
    err = capfd.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("dmeda fmu cosim: error: CVODE failed at t = 0 s (CVode error (code -4): At t = 0")
    assert "[ERROR]" not in err and "cvode.c" not in err
