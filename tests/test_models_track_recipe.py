"""models/track_recipe.py: the track result, and a --model loop's recipe against the functions it runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models.entry import resolve_model
from dmeda_ctrl.models.loop_run import InputDisturbance, simulate_loop
from dmeda_ctrl.models.track_recipe import LOOP_DURATION, LoopTrack, loop_track


def _same_columns(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_loop_track_is_simulate_loop_and_its_report():
    ml = resolve_model("dcmotor")
    recipe = loop_track(ml, duration=1.0, setpoint=1.0, disturbance="V:step:0.5")
    assert isinstance(recipe, LoopTrack)
    result = recipe.run()
    direct = simulate_loop(ml, 1.0, 1e-3, setpoint=1.0, disturbance=InputDisturbance.parse("V:step:0.5"))
    _same_columns(result.columns(), direct.columns())
    assert result.to_dict() == dict(direct.to_dict(), diverged=False)
    assert result.metrics == direct.metrics and result.metrics.iae == result.to_dict()["iae"]
    text = result.text(dict(result.to_dict(), csv="run.csv"))
    assert text.startswith("dcmotor: theta to set-point 1 for 1 s (disturbance V:step:0.5)")
    assert text.endswith("csv: run.csv")
    json.dumps(result.to_dict())  # JSON-ready as it is
    assert loop_track(ml, disturbance="none").settings["duration"] == LOOP_DURATION


def test_loop_track_diverged_and_refused():
    ml = resolve_model("cartpole")
    failed = loop_track(ml, setpoint=1.0, dt=0.5).run()
    assert failed.diverged and "RK4 is unstable" in failed.to_dict()["reason"] and failed.metrics is None
    assert failed.to_dict()["model"] == "cartpole" and failed.to_dict()["setpoint"] == 1.0
    sampled = loop_track(ml, duration=2.0, dt=0.01, setpoint=0.5, period=0.3, discretisation="euler").run()
    assert sampled.diverged and "the discrete observer is unstable" in sampled.to_dict()["error"]
    assert sampled.to_dict()["period"] == 0.3
    with pytest.raises(ModelError, match="no input 'Fx'; did you mean 'F'"):
        loop_track(ml, duration=1.0, disturbance="Fx:step:1")
    with pytest.raises(ModelError, match="unknown kind 'ramp'"):
        loop_track(ml, duration=1.0, disturbance="F:ramp:1")
