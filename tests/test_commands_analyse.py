"""``dmeda analyse observer|kinematic|loop``: JSON payloads and exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest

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


def _main_json(capsys, *args):
    assert main(["analyse", *args, "--json"]) == 0
    out, _err = capsys.readouterr()
    assert out.count("\n") == 1
    return out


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


def test_loop_of_a_user_model(capsys):
    d = json.loads(_main_json(capsys, "loop", *MSD))
    assert d["model"] == f"{PLANTS}:msd" and d["stable"] is True
    assert d["reason"].startswith("stable: slowest pole")
    assert set(d["channels"]) == {"F"}
    ch = d["channels"]["F"]
    assert isinstance(ch["gain_margin"], float) and ch["gain_margin"] > 1 and 0 < ch["phase_margin_deg"] < 180
    assert ch["delay_margin_s"] == pytest.approx(
        np.radians(ch["phase_margin_deg"]) / ch["gain_crossover_rad_s"]
    )


def test_loop_of_the_motor_names_its_uncontrolled_integrator(capsys):
    args = ("--model", f"{PLANTS}:motor", "--output", "omega", "--b0", "2", "--controller-bandwidth", "5")
    assert main(["analyse", "loop", *args]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines()[0].endswith("marginally stable: pole 0 from theta (not fed back)")


def test_trim_and_config_file(capsys, tmp_path):
    d = json.loads(_main_json(capsys, "loop", *MSD, "--x0", "pos=0.5", "--trim"))
    assert d["trimmed"] is True and d["operating_point"]["x"]["eso_z3"] == pytest.approx(-1.0)
    cfg = tmp_path / "msd.toml"
    cfg.write_text(
        '[controller]\noutput = "pos"\nb0 = 1.0\ncontroller_bandwidth = 2.0\n[parameters]\nk = 4.0\n'
    )
    e = json.loads(_main_json(capsys, "loop", "--model", f"{PLANTS}:msd", "--config", str(cfg)))
    assert e["operating_point"]["p"]["k"] == 4.0
    f = json.loads(
        _main_json(capsys, "loop", "--model", f"{PLANTS}:msd", "--config", str(cfg), "--set", "k=2")
    )
    assert f == {**f, "channels": json.loads(_main_json(capsys, "loop", *MSD))["channels"]}  # CLI wins


def test_observer_of_a_user_model(capsys):
    d = json.loads(_main_json(capsys, "observer", *MSD))
    assert d["order"] == 3 and d["stable"] is True
    np.testing.assert_allclose([p[0] for p in d["poles"]], [-10.0] * 3, rtol=1e-4)  # omega_o = 5 omega_c
    s = json.loads(_main_json(capsys, "observer", *MSD, "--sweep-bandwidth", "5:20:2"))
    assert [r["bandwidth_rad_s"] for r in s["sweep"]] == pytest.approx([5.0, 20.0])
    assert all(r["loop_stable"] for r in s["sweep"])
    b = json.loads(_main_json(capsys, "observer", *MSD, "--bandwidth", "20"))
    assert b["beta"] == pytest.approx([60.0, 1200.0, 8000.0])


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


# ---------------------------------------------------------------- --period, analyse sampling (issue 28)
def test_loop_period_gives_the_sampled_margins(capsys):
    """--period: the continuous JSON keys, z-plane poles, the sampling block; the loss beside."""
    cont = json.loads(_main_json(capsys, "loop", "--model", "cartpole"))
    d = json.loads(_main_json(capsys, "loop", "--model", "cartpole", "--period", "0.01", "--form", "current"))
    assert set(cont["channels"]["F"]) <= set(d["channels"]["F"])
    assert d["sampling"]["form"] == "current" and d["sampling"]["period_s"] == 0.01
    assert d["stable"] is True and len(d["closed_loop_poles_z"]) == len(d["closed_loop_poles"])
    ch = d["channels"]["F"]
    assert ch["continuous_phase_margin_deg"] == cont["channels"]["F"]["phase_margin_deg"]
    assert 0 < ch["phase_margin_loss_deg"] < 2
    # the sampled loop's phase crossover lies just below the continuous one (a small phase loss)
    gm_c, w_c = cont["channels"]["F"]["gain_margin"], cont["channels"]["F"]["phase_crossover_rad_s"]
    assert 0.95 * gm_c < ch["gain_margin"] < gm_c and 0.95 * w_c < ch["phase_crossover_rad_s"] < w_c


def test_loop_period_of_the_robot_has_the_continuous_keys_and_converges(capsys):
    """The robot (default model) with --period: every key of its continuous ``analyse loop``
    JSON (each channel's too), the sampling block and z-plane poles; at T = 1e-5 s each channel's
    PM within 0.05 deg of the continuous one beside it; the text names both."""
    cont = json.loads(_main_json(capsys, "loop", "--coordinates", "torque"))
    d = json.loads(_main_json(capsys, "loop", "--coordinates", "torque", "--period", "1e-5"))
    assert set(cont) <= set(d) and list(d["channels"]) == list(cont["channels"]) == ["tau_r", "tau_l"]
    assert d["sampling"]["period_s"] == 1e-5 and d["sampling"]["method"] == "zoh"
    assert d["coordinates"] == "torque" and d["eso"] == cont["eso"] and d["notes"] == cont["notes"]
    assert len(d["closed_loop_poles_z"]) == len(d["closed_loop_poles"]) == len(cont["closed_loop_poles"])
    for name, c in cont["channels"].items():
        ch = d["channels"][name]
        assert set(c) <= set(ch) and ch["continuous_phase_margin_deg"] == c["phase_margin_deg"]
        assert 0 < ch["phase_margin_loss_deg"] <= 0.05
    assert main(["analyse", "loop", "--period", "1e-3", "--delay-samples", "1", "--outer-loop"]) == 0
    out, _ = capsys.readouterr()
    lines = out.splitlines()
    assert lines[0].startswith("robot: sampled at T = 0.001 s (zoh predictive ESO, delay 1 samples")
    assert "(kinematic loop closed)" in lines[0] and lines[1].startswith("stable: slowest pole z = ")
    assert [row.split()[0] for row in lines[4:6]] == ["v", "omega"]


def test_sampling_sweep_of_the_robot(capsys):
    """The robot (default model): its v channel's rows, the 5-deg rule at 1 ms (2.6 deg lost;
    5.2 at 2 ms), the channel named in the JSON and the text."""
    args = ("sampling", "--periods", "5e-4:2e-3:3", "--method", "zoh")
    d = json.loads(_main_json(capsys, *args))
    assert d["model"] == "robot" and d["channel"] == "v" and d["continuous"]["observer_bandwidth_rad_s"] == 40
    rows = d["methods"]["zoh"]["rows"]
    assert [r["period_s"] for r in rows] == pytest.approx([5e-4, 1e-3, 2e-3])
    assert rows[1]["phase_loss_deg"] < 5.0 < rows[2]["phase_loss_deg"]
    assert d["recommended"]["period_s"] == pytest.approx(1e-3)
    assert main(["analyse", *args]) == 0
    out, _ = capsys.readouterr()
    assert out.startswith("robot (channel v): continuous PM 79.8 deg at w_gc 99.61 rad/s, w_o 40 rad/s")


def test_loop_period_unstable_euler_is_a_result(capsys):
    assert main(["analyse", "loop", "--model", "cartpole", "--period", "0.3", "--method", "euler"]) == 0
    out, _ = capsys.readouterr()
    assert out.splitlines()[1].startswith("unstable: pole z = ") and "observer UNSTABLE" in out


def test_sampling_sweep_writes_its_figure(capsys, tmp_path):
    fig = tmp_path / "pm.png"
    args = ("sampling", "--model", "cartpole", "--periods", "0.005:0.05:2", "--method", "zoh")
    d = json.loads(_main_json(capsys, *args, "--figure", str(fig)))
    assert list(d["methods"]) == ["zoh"] and d["figure"] == str(fig)
    assert fig.read_bytes()[:4] == b"\x89PNG"
    assert d["recommended"] == {
        "method": "zoh",
        "period_s": 0.05,
        "rate_hz": pytest.approx(20.0),
        "omega_o_T": pytest.approx(0.4),
    }
    assert main(["analyse", *args]) == 0
    out, _ = capsys.readouterr()
    assert "recommended: zoh at T = 0.05 s (20 Hz, w_o T = 0.4)" in out and out.rstrip().splitlines()[
        -1
    ].startswith("rule: the largest swept period T")


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("loop", "--period", "0.01", "--coordinates", "wheel"), "invalid choice"),
        (("loop", "--method", "euler"), "--method needs --period"),
        (("loop", "--model", "cartpole", "--method", "euler"), "--method needs --period"),
        (("loop", "--model", "cartpole", "--delay-samples", "1"), "--delay-samples needs --period"),
        (("loop", "--model", "cartpole", "--period", "0"), "expected finite number > 0"),
        (("loop", "--model", "cartpole", "--period", "0.01", "--delay-samples", "65"), "delay_samples"),
        (
            ("loop", "--model", f"{PLANTS}:p_controlled_msd", "--period", "0.01"),
            "discretise needs an ADRCLoop",
        ),
        (("sampling", "--periods", "0:1:3"), "LO"),
        (("sampling", "--model", "cartpole", "--periods", "1:0.1:3"), "LO > HI"),
        (("sampling", "--model", "cartpole", "--figure", "f.xyz"), "--figure: unsupported format 'xyz'"),
        (("sampling", "--model", "cartpole", "--max-phase-loss", "-1"), "expected finite number > 0"),
    ],
)
def test_sampled_bad_input_exits_2(args, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["analyse", *args]) == 2
    out, err = capsys.readouterr()
    assert match in err and err.count("\n") == 1
    assert out == "" and not any(tmp_path.iterdir())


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
