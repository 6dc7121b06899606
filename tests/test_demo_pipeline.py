"""demo/pipeline.py: the demo runs its stages in a temporary folder that becomes the output only
when all succeeded; the configuration stage; the one-line headlines."""

from __future__ import annotations

import json

import pytest

from dmeda_ctrl.config import default_config
from dmeda_ctrl.demo.pipeline import STAGES, headline, run_demo
from dmeda_ctrl.errors import ConfigError, OutputPathError
from dmeda_ctrl.io.inputs import tomllib  # tomli on 3.10


def test_the_config_stage_alone_writes_the_configuration_and_the_summary(tmp_path):
    seen = []
    result = run_demo(tmp_path / "out", seed=4, stages=["config"], progress=seen.append)
    assert seen == ["config"] and result.stages == {"config": {"files": ["config.toml"]}}
    assert result.out == (tmp_path / "out").resolve()
    names = sorted(p.name for p in result.out.iterdir())
    assert names == [".dmeda-output.json", "config.toml", "summary.json"]
    summary = json.loads((result.out / "summary.json").read_text())
    assert summary["seed"] == 4 and summary["quick"] is False and summary["stages"] == result.stages
    saved = tomllib.loads((result.out / "config.toml").read_text())
    assert saved["eso"]["beta1"] == default_config().eso.beta1
    assert list(STAGES) == ["config", "plan", "track", "analysis", "fmu"]  # the pipeline order


def test_folders_it_may_not_write_are_refused_before_any_stage_runs(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(OutputPathError, match="is not empty and was not written by dmeda"):
        run_demo(mine, stages=["config"])
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    run_demo(tmp_path / "out", stages=["config"])
    with pytest.raises(OutputPathError, match="holds earlier dmeda output; pass --force to replace it"):
        run_demo(tmp_path / "out", stages=["config"])
    assert run_demo(tmp_path / "out", stages=["config"], force=True).stages["config"]
    with pytest.raises(ConfigError, match="unknown demo stage 'plann'; did you mean 'plan'"):
        run_demo(tmp_path / "new", stages=["plann"])
    assert not (tmp_path / "new").exists()


def test_headlines_format_a_stage_summary_or_say_nothing():
    plan = {
        "length": 12.3456,
        "astar_length": 12.0,
        "length_ratio": 1.0288,
        "time_ms": 41.7,
        "heuristic": "detour",
    }
    assert (
        headline("plan", plan) == "DE-MMACO path 12.35 cells, A* 12.00 (ratio 1.029), 42 ms, heuristic detour"
    )
    assert headline("plan", {"length": 1.0}) == ""  # a missing number: no line rather than a wrong one
    assert headline("config", {"files": []}) == ""
