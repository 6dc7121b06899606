"""The HTML report: self-contained, states the verdict, margins, observer speed."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import re

import pytest
from PIL import Image

from dmeda_ctrl.analysis.report import eso_choice
from dmeda_ctrl.config import ESOGains, default_config
from dmeda_ctrl.errors import AnalysisError


def test_report_is_self_contained_and_says_what_matters(paper_analysis_stage):
    out, _ = paper_analysis_stage
    html_path = out / "report" / "report.html"
    html = html_path.read_text(encoding="utf-8")
    assert "<html" in html and html.rstrip().endswith("</html>")
    assert not re.search(r'(src|href)="(?!data:)', html)  # no external files or URLs
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(images) >= 6
    img = Image.open(io.BytesIO(base64.b64decode(images[0])))
    assert img.size[0] >= 500
    for needle in (
        "Why the paper's ESO gains estimate the disturbance slowly",
        "phase margin",
        "delay margin",
        "Recommended choice",
        "Nyquist",
        "−0.6905"[1:],
    ):
        assert needle in html, needle
    s = json.loads((out / "report" / "summary.json").read_text())
    assert s["verdict"] == "stable" and s["stable"] is True
    assert s["eso"]["beta1"] == 160.0 and s["eso"]["beta2"] == 110.0
    assert 85 < s["margins"]["v"]["phase_margin_deg"] < 95
    paper = s["observer"]["paper (β1=160, β2=110)"]
    assert paper["slowest_time_constant_s"] == pytest.approx(1.44827, rel=1e-4)
    # nonlinear square-wave error (120 s quick run) matches the exact linear value
    assert paper["square_wave_error_max_simulated"] == pytest.approx(
        paper["square_wave_error_max_linear"], rel=0.01
    )
    assert s["recommendation"]["bandwidth_rad_s"] == 40.0


def test_eso_choice():
    assert eso_choice("paper") == ESOGains.paper()
    assert eso_choice("config", default_config()) == default_config().eso
    with pytest.raises(AnalysisError, match="eso must be"):
        eso_choice("fast")


@pytest.fixture(scope="module")
def robot_data():
    """The robot's report data (paper ESO, quick, no simulations): the common pipeline plus the robot's."""
    from dmeda_ctrl.analysis.report import build_report_data

    cfg = dataclasses.replace(default_config(), eso=ESOGains.paper())
    return cfg, build_report_data(cfg, eso="paper", quick=True, simulate_square=False)


def _plain(value):
    """*value* as summary.json holds it."""
    from dmeda_ctrl.io import dumps_json

    return json.loads(dumps_json(value))


def test_robot_summary_numbers_equal_the_functions_they_come_from(robot_data):
    """Every section of the robot's summary.json, recomputed independently, exactly (no tolerance)."""
    from dmeda_ctrl.analysis.error_models import kinematic_error_model, tracking_error_model
    from dmeda_ctrl.analysis.loops import loop_analysis
    from dmeda_ctrl.analysis.observer import analyse_observer, recommend_bandwidth
    from dmeda_ctrl.analysis.stability_analysis import stability

    cfg, data = robot_data
    s = _plain(data.summary)
    paper = ESOGains.paper()
    loops = {
        "velocity_acceleration": loop_analysis(cfg, eso=paper),
        "velocity_torque": loop_analysis(cfg, eso=paper, coordinates="torque"),
        "tracking_acceleration": loop_analysis(cfg, eso=paper, outer_loop=True),
    }
    assert s["loops"] == {k: _plain(v.to_dict()) for k, v in loops.items()}
    vel = loops["velocity_acceleration"]
    keys = ("gain_margin", "phase_margin_deg", "delay_margin_s", "Ms", "Mt", "bandwidth_rad_s")
    assert s["margins"] == {c.channel: {k: _plain(c.to_dict())[k] for k in keys} for c in vel.channels}
    tracking = stability(tracking_error_model(cfg, eso=paper))
    assert s["tracking_loop"]["analysed ESO"] == _plain(tracking.to_dict())
    assert s["verdict"] == tracking.verdict and s["stable"] is tracking.stable
    assert s["kinematic_line_poles"] == _plain(kinematic_error_model(cfg.kinematic, 0.5).eigenvalues)
    rec = recommend_bandwidth(cfg, v_ref=0.5).to_dict()
    assert s["recommendation"] == _plain({k: v for k, v in rec.items() if k != "candidates"})
    obs = analyse_observer(paper, sample_time=1e-3)
    row = s["observer"]["paper (β1=160, β2=110)"]
    for key in ("disturbance_bandwidth_rad_s", "slowest_time_constant_s", "noise_gain_peak", "noise_gain_h2"):
        assert row[key] == _plain(getattr(obs, key)), key
    assert (
        row["tracking_loop_min_damping"]
        == stability(tracking_error_model(cfg, eso=paper), lyapunov=False).min_damping
    )
    # the common pipeline's sections: the velocity loops' analysis (acceleration cut) and the other cuts
    common = _plain(vel.common.to_dict())
    for key in ("channels", "closed_loop_poles", "A", "B", "C", "D", "operating_point", "states"):
        assert s[key] == common[key], key
    # the first line and the reason state the verdict of `stable`: the tracking loop's
    assert s["model"] == "robot" and s["velocity_loops_first_line"].startswith("Stable closed loop (robot)")
    a = s["tracking_loop"]["analysed ESO"]["spectral_abscissa"]
    assert (
        s["first_line"]
        == f"Stable closed tracking loop (robot): slowest pole {a:.4g} (time constant {-1 / a:.4g} s)"
    )
    assert s["reason"] == "stable: " + s["first_line"].split(": ", 1)[1]
    assert s["cuts"] == {
        "velocity, torque cut": _plain(loops["velocity_torque"].common.to_dict()),
        "full loop, acceleration cut": _plain(loops["tracking_acceleration"].common.to_dict()),
    }
    assert [p["name"] for p in s["model_summary"]["parameters"]] == list(cfg.robot.layout().names)
    assert s["responses"] == [] and s["quick"] is True


def test_robot_report_is_the_common_report_with_the_robot_sections(robot_data):
    """The common figures and sections, the robot's added; its observer study in place of the common one."""
    from dmeda_ctrl.analysis.report_html import render

    _, data = robot_data
    assert {"bode", "nyquist", "sensitivity", "poles"} <= set(data.figures)  # the common figures
    assert {"loop_poles", "observer_sweep", "eso_poles"} <= set(data.figures)  # the robot's
    labels = {r["loop"] for r in data.context["loop"]["channels"]}
    assert labels == {"velocity, acceleration cut", "velocity, torque cut", "full loop, acceleration cut"}
    assert data.context["observer"]["available"] is False  # the robot's loop is used as given
    images = dict.fromkeys(data.figures, "data:image/png;base64,")
    html = render("report.html.j2", dict(data.context, images=images, generated="now", quick=True))
    heads = re.findall(r"<h2>([^<]*)", html)
    assert heads[:6] == [
        "Summary",
        "1. Model",
        "2. Operating point and linearisation",
        "3. Loops broken at the control inputs",
        "4. Observer gain study",
        "5. Nonlinear responses against the linear prediction",
    ]
    assert [h.split(" ")[0] for h in heads[6:]] == ["6.", "7.", "8."]
    assert "Recommended choice" in html and "Not available" not in html
    assert html.split("<body>", 1)[1].strip().startswith('<p id="verdict"')


def test_robot_model_tables_show_the_straight_line_point_not_the_layout_defaults(robot_data):
    """The robot's state table: v = v_ref = 0.5 m/s and the ESO at its steady estimate, the values
    linearised at (the layouts' defaults are 0; summary.json keeps them under "default")."""
    from dmeda_ctrl.analysis.report_html import fmt

    _, data = robot_data
    point = data.summary["operating_point"]
    states = {r["name"]: r["value"] for r in data.context["model"]["tables"]["states"]}
    assert states["v"] == "0.5" and states["z1_v"] == "0.5" and states["omega"] == "0"
    assert states == {k: fmt(v, 6) for k, v in point["x"].items()}
    rows = data.summary["model_summary"]["states"]
    assert [r["operating_point"] for r in rows] == list(point["x"].values())
    assert all(r["default"] == 0.0 for r in rows) and rows[0]["operating_point"] == 0.5
    params = data.summary["model_summary"]["parameters"]
    assert [r["operating_point"] for r in params] == list(point["p"].values())


def test_the_robot_first_line_follows_the_tracking_loop_verdict():
    """An unstable or marginal tracking loop says so on the first line, whatever the velocity loops say."""
    from dmeda_ctrl.analysis.report import _tracking_verdict

    reason, line = _tracking_verdict("unstable", 0.25)
    assert line.startswith("UNSTABLE closed tracking loop (robot)") and reason.startswith("unstable: ")
    reason, line = _tracking_verdict("marginal", 0.0)
    assert line.startswith("MARGINALLY STABLE closed tracking loop (robot)") and reason.startswith(
        "marginally"
    )
