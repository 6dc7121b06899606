"""The demo's track stage, through the pipeline (planned reference) and alone (circle)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dmeda_ctrl.config import Config, default_config
from dmeda_ctrl.demo import DemoContext, run_demo
from dmeda_ctrl.demo.track import track_stage
from dmeda_ctrl.reference_table import ReferenceTable


def test_track_stage_tracks_the_planned_reference(tmp_path):
    out = tmp_path / "demo"
    result = run_demo(out, seed=3, quick=True, stages=["plan", "track"])
    plan, track = result.stages["plan"], result.stages["track"]
    table = ReferenceTable.load(out / plan["reference"])
    # the stage tracked the file the planner wrote, for its whole length (+2 s to settle)
    assert track["duration"] == pytest.approx(table.duration + 2.0, abs=1e-12)
    assert sorted(track["files"]) == ["tracking.csv", "tracking.json", "tracking.png"]
    assert all((out / f).is_file() for f in track["files"])
    saved = json.loads((out / "tracking.json").read_text())
    assert saved["reference_file"] == plan["reference"]
    assert np.isfinite(track["position_error_max"]) and track["steady_position_error_max"] < 0.05


def test_track_stage_without_a_plan_tracks_the_circle(tmp_path):
    ctx = DemoContext(out=tmp_path, config=default_config(), seed=0, rng=np.random.default_rng(0), quick=True)
    summary = track_stage(ctx)
    assert summary["reference"] == "circle" and summary["duration"] == 10.0
    assert summary["steady_position_error_max"] < 1e-2


def test_demo_track_stage_tracks_the_planned_reference(tmp_path):
    from dmeda_ctrl.demo import DemoContext
    from dmeda_ctrl.demo.track import track_stage
    from dmeda_ctrl.models.reference import circle_reference, save_reference

    save_reference(circle_reference(), tmp_path / "reference.json", times=np.linspace(0.0, 4.0, 41))
    ctx = DemoContext(
        out=tmp_path,
        config=Config(),
        seed=1,
        rng=np.random.default_rng(1),
        quick=True,
        results={"plan": {"reference": "reference.json"}},
    )
    summary = track_stage(ctx)
    assert summary["files"] == ["tracking.png", "tracking.csv", "tracking.json"]
    assert all((tmp_path / f).is_file() for f in summary["files"])
    assert summary["reference"] == "reference" and summary["duration"] == pytest.approx(6.0)
    assert summary["position_error_max"] < 0.05
    saved = json.loads((tmp_path / "tracking.json").read_text())
    assert saved["position_error_max"] == pytest.approx(summary["position_error_max"])
