"""``dmeda codegen``: writes and verifies the C of a --model loop; folder rules; bad input exits 2
with one line and writes nothing; an unstable observer is refused."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from dmeda_ctrl.cli import main

MODEL = Path(__file__).resolve().parent / "fixtures" / "codegen" / "msd_model.py"
PLANTS = Path(__file__).resolve().parent / "fixtures" / "models" / "plants.py"


def test_writes_verified_code_and_json(cli, tmp_path):
    out = tmp_path / "gen"
    proc = cli(
        "codegen", "--model", f"{MODEL}:msd_loop", "--period", "1e-3", "--form", "current",
        "--u-min", "-5", "--u-max", "5", "--delay-samples", "1", "--verify", "--out", str(out), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["files"] == ["Makefile", "README.md", "ctrl.c", "ctrl.h"] and info["n_state"] == 4
    assert info["verification"]["bitwise"] is True and info["verification"]["steps"] == 10_000
    assert info["observer_polynomial_error"] <= 1e-12 and info["form"] == "current"
    assert sorted(p.name for p in out.iterdir()) == [".dmeda-output.json", *info["files"]]
    marker = json.loads((out / ".dmeda-output.json").read_text())
    assert marker["command"] == "dmeda codegen" and marker["period"] == 1e-3
    subprocess.run(["make", "-s"], cwd=out, check=True)  # the written folder builds as shipped


def test_float_prefix_and_force(cli, tmp_path):
    out = tmp_path / "gen"
    args = ("codegen", "--model", f"{MODEL}:msd_loop", "--period", "2e-3", "--precision", "float",
            "--prefix", "motor", "--out", str(out))  # fmt: skip
    assert cli(*args).returncode == 0
    assert "void motor_step(void *state, const float *y" in (out / "motor.h").read_text()
    again = cli(*args)
    assert again.returncode == 2 and "pass --force" in again.stderr and len(again.stderr.splitlines()) == 1
    assert cli(*args, "--force").returncode == 0


def test_the_robot_by_default(tmp_path, capsys):
    """No --model: the robot's DME-DA controller (5 measurements, 7 reference entries, 2 torques)."""
    out = tmp_path / "robot"
    argv = ["codegen", "--period", "1e-3", "--torque-limit", "5", "--verify", "--out", str(out), "--json"]
    assert main(argv) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["ny"], info["nr"], info["nu"], info["n_state"]) == (5, 7, 2, 4) and info["libm"]
    assert info["verification"]["bitwise"] is True
    assert "#define CTRL_NR 7" in (out / "ctrl.h").read_text()
    assert "LDLIBS = -lm" in (out / "Makefile").read_text()


def test_the_robot_set_parameters_reach_the_code(tmp_path, capsys):
    """--set mass=40 on the robot gives the C of a --config whose [robot] mass is 40 (it was ignored)."""
    cfg = tmp_path / "heavy.toml"
    cfg.write_text("[robot]\nmass = 40.0\n")
    runs = {"default": [], "set": ["--set", "mass=40"], "config": ["--config", str(cfg)]}
    code = {}
    for name, extra in runs.items():
        assert main(["codegen", "--period", "1e-3", "--out", str(tmp_path / name), *extra]) == 0
        code[name] = (tmp_path / name / "ctrl.c").read_text()
    capsys.readouterr()
    assert code["set"] == code["config"] and code["set"] != code["default"]


def test_a_model_closed_by_the_shared_options(tmp_path, capsys):
    """--model FILE.py:FUNC returning a model, closed by --output/--b0/--controller-bandwidth (the
    shared loader), gives the same C as the same loop returned by the file."""
    a, b = tmp_path / "a", tmp_path / "b"
    closed = ["--model", f"{PLANTS}:msd", "--output", "pos", "--b0", "1", "--controller-bandwidth", "2"]
    assert main(["codegen", "--period", "1e-3", "--out", str(a), *closed]) == 0
    assert main(["codegen", "--period", "1e-3", "--out", str(b), "--model", f"{PLANTS}:msd_loop"]) == 0
    capsys.readouterr()
    assert (a / "ctrl.c").read_text() == (b / "ctrl.c").read_text()
    assert (
        main(["codegen", "--period", "1e-2", "--out", str(tmp_path / "c"), "--model", "cartpole", "--json"])
        == 0
    )
    assert json.loads(capsys.readouterr().out)["nu"] == 1


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        # the shared model loader's messages (dmeda_ctrl.commands.model_options), as every command's
        (["--model", "nowhere.py:msd_loop"], "--model file 'nowhere.py' does not exist"),
        (["--model", f"{MODEL}"], "is neither a built-in (robot, cartpole, dcmotor) nor FILE.py:FUNC"),
        (["--model", f"{MODEL}:missing"], "no function 'missing'"),
        (["--model", f"{MODEL}:not_a_loop"], "must return a model with ode() and layouts"),
        (["--model", str(PLANTS) + ":p_controlled_msd"], "discretise needs an ADRCLoop, got PLoop"),
        (["--model", "cartpol"], "did you mean 'cartpole'?"),
        (["--model", f"{MODEL}:msd_loop", "--u-min", "3", "--u-max", "1"], "must be below u_max"),
        (["--model", f"{MODEL}:msd_loop", "--prefix", "9x"], "prefix must be a C identifier"),
        (["--model", f"{MODEL}:msd_loop", "--method", "euler", "--period", "0.12"], "observer is unstable"),
        (["--model", f"{MODEL}:msd_loop", "--torque-limit", "3"], "--torque-limit is for the robot"),
        (["--u-max", "3"], "--u-max needs --model"),
        (["--model", "robot", "--u-max", "3"], "--u-max needs --model"),
        (["--set", "nosuch=1"], "unknown parameter 'nosuch'"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "gen"
    argv = ["codegen", "--period", "1e-3", "--out", str(out), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_refuses_a_folder_of_other_files(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "keep.c").write_text("int x;\n")
    assert (
        main(["codegen", "--model", f"{MODEL}:msd_loop", "--period", "1e-3", "--out", str(out), "--force"])
        == 2
    )
    assert [p.name for p in out.iterdir()] == ["keep.c"]
    assert "codegen" in capsys.readouterr().err
