"""``dmeda analyse loop --period`` of the robot (commands/analyse_sampled_robot.py)."""

from __future__ import annotations

import json

from conftest import analyse_json as _main_json

from dmeda_ctrl.cli import main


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
