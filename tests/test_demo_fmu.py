"""demo/fmu.py: the FMU stage co-simulates the reference an earlier stage wrote, else the circle.

The stage itself (export, validation, co-simulation) runs in ``test_commands_fmu.py``'s quick
demo test; here is how it finds its reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dmeda_ctrl.config import default_config
from dmeda_ctrl.demo.context import DemoContext
from dmeda_ctrl.demo.fmu import planned_reference


def _ctx(out: Path, results: dict) -> DemoContext:
    return DemoContext(
        out=out, config=default_config(), seed=0, rng=np.random.default_rng(0), results=results
    )


def test_the_planned_reference_file_is_found_relative_to_the_output(tmp_path):
    (tmp_path / "reference.json").write_text("{}")
    ctx = _ctx(tmp_path, {"config": {"files": ["config.toml"]}, "plan": {"reference": "reference.json"}})
    assert planned_reference(ctx) == str(tmp_path / "reference.json")
    absolute = tmp_path / "elsewhere.json"
    absolute.write_text("{}")
    assert planned_reference(_ctx(tmp_path / "out", {"plan": {"trajectory_file": str(absolute)}})) == str(
        absolute
    )


def test_without_an_existing_json_reference_it_is_the_circle(tmp_path):
    assert planned_reference(_ctx(tmp_path, {})) == "circle"
    assert planned_reference(_ctx(tmp_path, {"plan": {"reference": "missing.json"}})) == "circle"
    assert (
        planned_reference(_ctx(tmp_path, {"plan": {"reference": "path.csv"}, "x": "not a dict"})) == "circle"
    )
