"""``dmeda report --out DIR``."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from dmeda_ctrl.cli import main


@pytest.fixture(scope="module")
def robot_report(tmp_path_factory):
    """The default (robot) report, quick and without simulations, by the real CLI process."""
    from conftest import run_cli

    out = tmp_path_factory.mktemp("robot") / "rep"
    proc = run_cli("report", "--out", str(out), "--quick", "--no-simulation", "--png", "--json")
    return out, proc


def test_report_cli_writes_html_and_pngs(robot_report):
    out, proc = robot_report
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["stable"] is True and d["verdict"] == "stable"
    assert d["eso"]["beta1"] == 160.0
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in html and "Why the paper's ESO gains" in html
    assert len(list(out.glob("*.png"))) >= 6
    assert not list(out.glob("*.svg"))  # only with --svg
    # the common report's keys too (the same as report --model prints), from the same summary
    s = json.loads((out / "summary.json").read_text())
    assert d["model"] == "robot" and d["first_line"] == s["first_line"] and d["reason"] == s["reason"]
    assert d["channels"] == s["loops"]["velocity_acceleration"]["channels"] == s["channels"]
    assert d["responses"] == {} and d["recommended_eso_bandwidth_rad_s"] == 40.0
    assert {p.stem for p in out.glob("*.png")} >= {
        "bode",
        "nyquist",
        "sensitivity",
        "poles",
        "observer_sweep",
    }


def test_report_robot_disturbance_is_checked_before_any_work(capsys, tmp_path):
    """--disturbance is the robot's too (its loop's wheel-torque steps): a zero height exits 2, nothing written;
    --step is refused by the loop's own rule: the robot's loop has no set-point input."""
    assert main(["report", "--out", str(tmp_path / "z"), "--quick", "--disturbance", "0"]) == 2
    assert "disturbance amplitude" in capsys.readouterr().err and not (tmp_path / "z").exists()
    assert main(["report", "--out", str(tmp_path / "z"), "--quick", "--step", "0.2"]) == 2
    err = capsys.readouterr().err
    assert "--step: the loop of robot has no set-point input" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "z").exists()


def test_svg_figures_are_svg_documents():
    """--svg writes each report figure through figure_svg (checked on one small figure:
    rendering all six costs more than the CLI mapping it would test)."""
    import xml.etree.ElementTree as ET

    from dmeda_ctrl.analysis.frequency import figure_svg, pole_map_figure

    svg = figure_svg(pole_map_figure({"a": [complex(-1.0, 2.0), complex(-1.0, -2.0)]}, title="poles"))
    root = ET.fromstring(svg)
    assert root.tag.endswith("svg") and svg.lstrip().startswith(b"<?xml")


def test_report_cli_bad_config(cli, tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[eso]\nbeta1 = -3.0\n")
    proc = cli("report", "--out", str(tmp_path / "x"), "--config", str(cfg))
    assert proc.returncode == 2 and "beta1" in proc.stderr
    assert not (tmp_path / "x" / "report.html").exists()


MSD = ("--model", f"{Path(__file__).parent / 'fixtures' / 'models' / 'plants.py'}:msd")
MSD_ADRC = (*MSD, "--output", "pos", "--b0", "1", "--controller-bandwidth", "2")


def _main(capsys, *argv):
    """``dmeda ARGV`` in this process (the imports are shared): (status, stdout)."""
    status = main(list(argv))
    return status, capsys.readouterr().out


def test_report_model_summary_equals_analyse_loop(capsys, tmp_path):
    """``report --model`` (mass-spring-damper, --quick): self-contained HTML, summary.json with
    the numbers of ``analyse loop --model`` for the same loop."""
    out = tmp_path / "msd"
    status, stdout = _main(capsys, "report", "--out", str(out), "--quick", *MSD_ADRC, "--json")
    assert status == 0
    d = json.loads(stdout)
    assert d["stable"] is True and d["first_line"].startswith("Stable closed loop")
    assert d["responses"] == {"step": "ok", "disturbance F": "ok"}
    html = (out / "report.html").read_text(encoding="utf-8")
    assert not re.search(r'(src|href)="(?!data:)', html)
    s = json.loads((out / "summary.json").read_text())
    status, stdout = _main(capsys, "analyse", "loop", *MSD_ADRC, "--json")
    a = json.loads(stdout)
    for key in ("stable", "verdict", "reason", "closed_loop_poles", "channels", "A", "B", "C", "D"):
        assert s[key] == a[key], key
    gm = s["channels"]["F"]["gain_margin"]  # a number (null would be infinite), never a string
    assert isinstance(gm, float) and gm > 1


def test_report_model_unstable_loop_is_a_result(capsys, tmp_path):
    out = tmp_path / "bad"
    args = (*MSD, "--output", "pos", "--b0", "-1", "--controller-bandwidth", "2")
    status, stdout = _main(capsys, "report", "--out", str(out), "--quick", "--no-simulation", *args)
    assert status == 0 and stdout.startswith("UNSTABLE closed loop")
    s = json.loads((out / "summary.json").read_text())
    assert s["stable"] is False and s["responses"] == []  # --no-simulation; the module test simulates


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ((*MSD, "--output", "nope", "--b0", "1", "--controller-bandwidth", "2"), "nope"),
        ((*MSD_ADRC, "--eso", "paper"), "--eso is an option of the robot model"),
        (("--model", "cartpol"), "did you mean 'cartpole'"),
        ((*MSD,), "--output"),
        (("--model", "cartpole", "--set", "M=-1"), "M"),
        (("--model", "cartpole", "--step", "0"), "step amplitude"),
        (("--model", "cartpole", "--disturbance", "nan"), "disturbance"),
    ],
)
def test_report_model_bad_input_exits_2_and_writes_nothing(args, needle, tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["report", "--out", str(out), "--quick", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_report_model_robot_is_the_default_report(robot_report, capsys, tmp_path):
    """``--model robot`` is the robot's report: the same summary.json, byte for byte."""
    default, _ = robot_report
    out = tmp_path / "robot"
    argv = ("report", "--out", str(out), "--quick", "--no-simulation", "--model", "robot")
    assert _main(capsys, *argv)[0] == 0
    assert (out / "summary.json").read_bytes() == (default / "summary.json").read_bytes()
