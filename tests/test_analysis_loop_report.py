"""The HTML report of any closed loop (analysis/loop_report.py)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from dmeda_ctrl.analysis.loop_report import build_loop_report, write_loop_report
from dmeda_ctrl.analysis.model_loop import analyse_model_loop
from dmeda_ctrl.io import dumps_json
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.user_model import ControllerSpec

PLANTS = Path(__file__).parent / "fixtures" / "models" / "plants.py"


def _motor(**kw):
    spec = ControllerSpec(output="omega", b0=2.0, controller_bandwidth=5.0, **kw)
    return resolve_model(f"{PLANTS}:motor", controller=spec)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "motor"
    ml = _motor()
    return ml, out, write_loop_report(out, ml, quick=True)


def test_self_contained_html_with_every_section(written):
    ml, out, res = written
    html = res.html.read_text(encoding="utf-8")
    assert not re.search(r'(src|href)="(?!data:)', html)  # no external files or URLs
    assert not re.search(r"https?://", html)
    images = re.findall(r'src="data:image/png;base64,[^"]+"', html)
    assert len(images) == 7  # bode, nyquist, S/T, poles, observer sweep, two responses
    for needle in ("Model", "Operating point", "Loops broken", "Observer gain study", "Recommendation rule",
                   "Nonlinear responses", "J", "kg.m2", "Nyquist"):  # fmt: skip
        assert needle in html, needle
    body = html.split("<body>", 1)[1].lstrip()
    assert body.startswith('<p id="verdict"') and res.summary["first_line"] in body.splitlines()[0]
    verdict = res.summary["verdict"]
    assert re.search(rf">{verdict}</span>: (?!{verdict})", html)  # the verdict said once, then its reason
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "report.html",
        "summary.json",
    ]


def test_summary_json_has_the_analyse_loop_numbers(written):
    """The report's numbers are analyse_model_loop's (what ``analyse loop --model`` prints)."""
    ml, out, res = written
    s = json.loads((out / "summary.json").read_text())
    ref = json.loads(dumps_json(analyse_model_loop(ml).to_dict()))
    for key in ("stable", "verdict", "reason", "closed_loop_poles", "channels", "A", "B", "C", "D",
                "operating_point"):  # fmt: skip
        assert s[key] == ref[key], key
    assert s["first_line"].startswith("MARGINALLY STABLE")  # theta is not fed back
    assert "theta (not fed back)" in s["first_line"]
    assert s["observer"]["available"] and s["observer"]["recommended_bandwidth_rad_s"] is not None
    assert [r["status"] for r in s["responses"]] == ["ok", "ok"]
    names = [p["name"] for p in s["model_summary"]["parameters"]]
    assert names == ["J", "b", "K", "R", "L"] and s["model_summary"]["parameters"][0]["unit"] == "kg.m2"


def test_unstable_loop_first_line_and_nothing_plotted_from_the_simulations(tmp_path):
    ml = resolve_model(
        f"{PLANTS}:msd", controller=ControllerSpec(output="pos", b0=-1.0, controller_bandwidth=2.0)
    )
    res = write_loop_report(tmp_path / "u", ml, quick=True)
    html = res.html.read_text(encoding="utf-8")
    first = html.split("<body>", 1)[1].strip().splitlines()[0]
    assert "UNSTABLE closed loop" in first and "simulation sections marked diverged" in first
    assert html.count('— <span class="bad">diverged</span>') == 2
    assert len(re.findall(r'src="data:image/png', html)) == 5  # no response figures
    assert res.summary["stable"] is False


def test_no_simulation(tmp_path):
    rep = build_loop_report(_motor(), quick=True, simulate=False)
    assert rep.responses == () and not any(k.startswith("response") for k in rep.figures)


def test_the_robot_through_the_common_report_by_its_loop_s_own_rules():
    """The robot's loop: margins at its cut channels, no observer study (used as given), no set-point step."""
    ml = resolve_model("robot")
    rep = build_loop_report(ml, quick=True)
    plain = json.loads(dumps_json(rep.summary))
    assert plain["channels"] == json.loads(dumps_json(analyse_model_loop(ml).to_dict()))["channels"]
    assert list(plain["channels"]) == ["tau_r", "tau_l"] and "cuts" not in rep.summary
    assert not rep.observer.available and "used as given" in rep.observer.reason
    assert [r.name for r in rep.responses] == ["disturbance tau_r", "disturbance tau_l"]
    assert rep.context["step_input"] == "" and all(r.status == "ok" for r in rep.responses)


def test_further_cuts_are_tabulated_and_kept_in_the_summary():
    ml = _motor()
    a = analyse_model_loop(ml)
    rep = build_loop_report(ml, quick=True, simulate=False, cuts={"main": a, "again": a})
    assert rep.analysis is a and list(rep.cuts) == ["main", "again"]
    assert [r["loop"] for r in rep.context["loop"]["channels"]] == ["main", "again"]
    assert rep.context["loop"]["labelled"] is True
    assert rep.summary["cuts"] == {"again": a.to_dict()}
    assert "L_V (again)" in [t.get_text() for t in rep.figures["bode"].axes[0].get_legend().get_texts()]


def test_a_returned_loop_has_no_observer_study_and_says_why():
    rep = build_loop_report(resolve_model(f"{PLANTS}:p_controlled_msd"), quick=True, simulate=False)
    assert rep.context["observer"] == {"available": False, "reason": rep.observer.reason}
    assert "no ESO" in rep.observer.reason and "observer_sweep" not in rep.figures
    assert rep.summary["observer"]["available"] is False and rep.context["model"]["controller"] is None
    assert rep.summary["channels"]["F"]["gain_margin"] is None  # P-controlled MSD: no phase crossover


def test_model_tables_show_the_operating_point_analysed_not_the_layout_defaults(tmp_path):
    """The plant tables hold the values the loop was linearised at: the state given, the trimmed
    command on the control input (static balance F = k·pos, closed form), the parameter set."""
    spec = ControllerSpec(output="pos", b0=1.0, controller_bandwidth=2.0)
    ml = resolve_model(f"{PLANTS}:msd", controller=spec, parameters={"k": 3.0}, x0={"pos": 0.5}, trim=True)
    rep = build_loop_report(ml, quick=True, simulate=False)
    tables = rep.context["model"]["tables"]
    assert [(r["name"], r["value"]) for r in tables["states"]] == [("pos", "0.5"), ("vel", "0")]
    assert [(r["name"], r["value"]) for r in tables["inputs"]] == [("F", "1.5")]
    assert [(r["name"], r["value"]) for r in tables["parameters"]] == [("m", "1"), ("c", "0.4"), ("k", "3")]
    s = rep.summary["model_summary"]
    # the layouts' defaults stay in summary.json under their old key; the point is added beside them
    assert [(r["default"], r["operating_point"]) for r in s["states"]] == [(0.0, 0.5), (0.0, 0.0)]
    assert s["inputs"][0]["default"] == 0.0
    assert s["inputs"][0]["operating_point"] == pytest.approx(3.0 * 0.5, rel=1e-12)  # k·pos
    assert s["states"][0]["operating_point"] == rep.summary["operating_point"]["x"]["pos"]
    html = write_loop_report(tmp_path / "r", ml, quick=True, simulate=False).html.read_text(encoding="utf-8")
    model = html.split("<h2>1. Model</h2>", 1)[1].split("<h2>2.", 1)[0]
    assert model.count("<th>operating point</th>") == 3 and "<th>default</th>" not in model
    assert '<td class="l">pos</td><td class="l">m</td><td>0.5</td>' in model
    assert '<td class="l">F</td><td class="l">N</td><td>1.5</td>' in model
    assert "the control input F the controller's command there" in model
