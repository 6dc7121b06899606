"""``dmeda analyse observer|kinematic|loop``: JSON payloads and exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import analyse_json as _main_json

from dmeda_ctrl.cli import main
from dmeda_ctrl.config import ESOGains


def _json(proc):
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1  # exactly one JSON object on stdout
    return json.loads(proc.stdout)


def test_observer_paper_gains(cli):
    d = _json(cli("analyse", "observer", "--beta1", "160", "--beta2", "110", "--json"))
    np.testing.assert_allclose(sorted(p[0] for p in d["poles"]), [-159.30952, -0.69048], rtol=1e-5)
    assert d["stable"] is True
    assert d["disturbance_bandwidth_rad_s"] == pytest.approx(
        d["disturbance_bandwidth_analytic_rad_s"], rel=1e-8
    )
    assert d["noise_gain_peak"] == pytest.approx(110 / 160)
    assert d["square_wave_error_max_linear"] == pytest.approx(5.0486, rel=1e-3)


def test_observer_sweep_and_bandwidth(cli):
    d = _json(cli("analyse", "observer", "--sweep-bandwidth", "1:100:3", "--json"))
    assert d["bandwidths_rad_s"] == pytest.approx([1.0, 10.0, 100.0])
    assert [row["poles"][0][0] for row in d["sweep"]] == pytest.approx([-1.0, -10.0, -100.0], rel=1e-6)


def test_kinematic_straight_line_and_unstable_choice(cli):
    d = _json(cli("analyse", "kinematic", "--v-ref", "0.5", "--json"))
    assert d["stable"] is True
    np.testing.assert_allclose(
        sorted(p[0] for p in d["poles"]), sorted(p[0] for p in d["closed_form_poles"]), rtol=1e-9
    )
    bad = _json(cli("analyse", "kinematic", "--v-ref", "-0.5", "--json"))  # reported, not a crash
    assert bad["stable"] is False and bad["verdict"] == "unstable"


def test_loop_margins(cli):
    d = _json(cli("analyse", "loop", "--eso", "paper", "--json"))
    assert d["stable"] is True
    assert set(d["channels"]) == {"v", "omega"}
    assert 85 < d["channels"]["v"]["phase_margin_deg"] < 95
    assert d["channels"]["v"]["delay_margin_s"] == pytest.approx(0.0156, rel=0.02)


@pytest.mark.parametrize(
    "args,match",
    [
        (("observer", "--beta1", "-160", "--beta2", "110"), "argument --beta1: expected finite number > 0"),
        (("observer", "--sweep-bandwidth", "10:1:5"), "empty sweep range"),
        (("kinematic", "--kx", "-1"), "argument --kx: expected finite number > 0"),
    ],
)
def test_bad_input_exits_2(args, match, capsys):
    assert main(["analyse", *args]) == 2
    out, err = capsys.readouterr()
    assert match in err and err.count("\n") == 1
    assert out == ""


# ---------------------------------------------------------------- --model (issue 24)
from conftest import FIXTURES  # noqa: E402

PLANTS = FIXTURES / "models" / "plants.py"
MSD = ("--model", f"{PLANTS}:msd", "--output", "pos", "--b0", "1", "--controller-bandwidth", "2")


@pytest.mark.parametrize(
    ("extra", "kwargs"),
    [
        ((), {}),
        (("--eso", "paper"), {"eso": ESOGains.paper()}),
        (("--coordinates", "torque", "--outer-loop"), {"coordinates": "torque", "outer_loop": True}),
        (("--v-ref", "1.3", "--omega-ref", "0.3"), {"v_ref": 1.3, "omega_ref": 0.3}),
    ],
)
def test_robot_through_model_robot_is_bitwise_the_same(capsys, extra, kwargs):
    """``analyse loop`` = ``analyse loop --model robot`` (one path: analyse_model_loop on the
    robot's loop with its additions), and both print loop_analysis's numbers bitwise."""
    from dmeda_ctrl.analysis.loops import loop_analysis
    from dmeda_ctrl.io import dumps_json

    plain = _main_json(capsys, "loop", *extra)
    robot = _main_json(capsys, "loop", "--model", "robot", *extra)
    assert plain == robot
    lib = loop_analysis(**kwargs).to_dict()
    printed = json.loads(plain)
    printed.pop("schema"), printed.pop("versions")
    assert json.dumps(printed) == json.dumps(json.loads(dumps_json(lib)))
    for ch in json.loads(plain)["channels"].values():
        assert ch["gain_margin"] is None or isinstance(ch["gain_margin"], float)  # never "inf"
    assert json.loads(_main_json(capsys, "loop"))["channels"]["v"]["gain_margin"] is None


def test_robot_set_changes_the_robot(capsys):
    base = json.loads(_main_json(capsys, "loop"))
    more = json.loads(_main_json(capsys, "loop", "--set", "friction_theta=1.0"))
    # the smoothed yaw friction linearises to F_theta/(I v_s): half of it, a slower lateral pole
    assert "= 125 1/s" in more["notes"][0] and "= 250 1/s" in base["notes"][0]
    assert base["closed_loop_poles"] != more["closed_loop_poles"]


def test_robot_sweep_marks_the_recommendation_and_floors_tiny_errors(capsys):
    assert main(["analyse", "observer", "--sweep-bandwidth", "10:40:2"]) == 0
    out, _ = capsys.readouterr()
    rows = out.splitlines()
    marked = [r for r in rows if r.startswith("*")]
    assert len(marked) == 1 and marked[0].split()[1] == "40"
    assert "< 1e-12" in marked[0] and "e-2" not in out.replace("1e-12", "")
    assert any(r.startswith("recommended w_o = 40 rad/s") for r in rows)
    d = json.loads(_main_json(capsys, "observer", "--sweep-bandwidth", "10:40:2"))
    assert d["recommended_bandwidth_rad_s"] == 40.0


@pytest.mark.parametrize(
    "args, match",
    [
        (("loop", "--model", f"{PLANTS}:nothere"), "no function 'nothere'"),
        (("loop", "--model", f"{PLANTS}:raises"), "raises() failed: RuntimeError: no model today"),
        (("loop", "--model", f"{PLANTS}:exits"), "exits() failed: it called sys.exit(3)"),
        (("loop", "--model", f"{PLANTS}:wrong_type"), "must return a model with ode() and layouts"),
        (("loop", *MSD[:3], "posx", *MSD[4:]), "--output 'posx': the model has no state 'posx'"),
        (
            ("loop", "--model", f"{PLANTS}:msd_no_defaults", *MSD[2:]),
            "parameter(s) 'm', 'c', 'k' have no default",
        ),
        (("loop", *MSD, "--x0", "pos=0.5"), "not an equilibrium: dvel/dt = -1; pass --trim"),
        (("loop", *MSD, "--set", "kk=1"), "unknown parameter 'kk'; did you mean 'k'?"),
        (("loop", *MSD, "--set", "m=-1"), "m = -1 lies outside its bounds"),
        (("loop", *MSD, "--set", "m"), "--set must be NAME=VALUE"),
        (("loop", *MSD, "--v-ref", "1"), "--v-ref is an option of the robot model"),
        (("observer", *MSD, "--beta1", "10"), "--beta1 is an option of the robot model"),
        (("loop", "--model", "cartpol"), "did you mean 'cartpole'?"),
        (("loop", "--x0", "x=1"), "--x0/--u0/--trim are for a user model"),
        (("loop", "--model", f"{PLANTS}:msd_loop", "--b0", "2"), "returned a closed loop"),
    ],
)
def test_model_bad_input_exits_2_with_one_line(args, match, capsys):
    assert main(["analyse", *args]) == 2
    out, err = capsys.readouterr()
    assert match in err and err.count("\n") == 1
    assert out == ""


def _console_blocks(text: str) -> list[tuple[list[str], list[str]]]:
    """``(commands, expected lines)`` of every ``.. code-block:: console`` of an rst page."""
    blocks, current = [], None
    for line in text.splitlines():
        if line.startswith(".. code-block:: console"):
            current = ([], [])
            blocks.append(current)
        elif current is not None and line.startswith("   ") and line.strip():
            body = line[3:]
            (current[0] if body.startswith("$ ") else current[1]).append(body)
        elif current is not None and line.strip() and not line.startswith(" "):
            current = None
    return blocks


def _docs():
    """The checkout's docs/: beside these tests, else under ``$DMEDA_SOURCE_ROOT`` (``.ci/test``
    runs a copy of tests/ and examples/ outside the checkout)."""
    import os
    from pathlib import Path

    for root in (Path(__file__).resolve().parents[1], os.environ.get("DMEDA_SOURCE_ROOT")):
        if root and (Path(root) / "docs").is_dir():
            return Path(root) / "docs"
    if os.environ.get("CI"):
        pytest.fail("docs/ not found: set DMEDA_SOURCE_ROOT to the checkout")
    pytest.skip("no source checkout (docs/) beside the tests")


def test_your_system_page_commands_run_and_print_what_it_shows(capsys, tmp_path, monkeypatch):
    """docs/your_system.rst: every ``$ dmeda`` command exits 0 (run from a scratch folder,
    example paths made absolute) and prints every line the page shows under it."""
    import shlex
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    blocks = _console_blocks((_docs() / "your_system.rst").read_text(encoding="utf-8"))
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    for commands, expected in blocks:
        printed = []
        for command in commands:
            argv = shlex.split(command[2:])
            assert argv[0] == "dmeda"
            argv = [a.replace("examples/", f"{root}/examples/") for a in argv[1:]]
            assert main(argv) == 0, command
            out, _err = capsys.readouterr()
            printed.append(out.replace(f"{root}/", ""))
        for line in expected:
            assert line in "".join(printed), line


def test_deployment_page_analysis_commands_run_and_print_what_it_shows(capsys, tmp_path, monkeypatch):
    """docs/deployment.rst: every ``$ dmeda analyse`` command of a console block exits 0 and
    prints the lines the page shows under it."""
    import shlex

    blocks = _console_blocks((_docs() / "deployment.rst").read_text(encoding="utf-8"))
    blocks = [b for b in blocks if b[0] and all(c.startswith("$ dmeda analyse ") for c in b[0])]
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    for commands, expected in blocks:
        printed = []
        for command in commands:
            assert main(shlex.split(command[2:])[1:]) == 0, command
            printed.append(capsys.readouterr().out)
        for line in expected:
            assert line in "".join(printed), line
