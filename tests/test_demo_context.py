"""demo/context.py: the state handed between the demo's stages and the demo's result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dmeda_ctrl.config import default_config
from dmeda_ctrl.demo.context import DemoContext, DemoResult


def test_each_context_has_its_own_results():
    """Two runs never share the stage summaries (no mutable default shared between instances)."""
    a = DemoContext(out=Path("a"), config=default_config(), seed=1, rng=np.random.default_rng(1))
    b = DemoContext(out=Path("b"), config=default_config(), seed=1, rng=np.random.default_rng(1))
    a.results["plan"] = {"length": 3.0}
    assert b.results == {} and a.quick is False


def test_the_result_as_json():
    result = DemoResult(out=Path("/tmp/demo"), stages={"config": {"files": ["config.toml"]}}, seconds=1.5)
    assert json.loads(json.dumps(result.to_dict())) == {
        "out": "/tmp/demo",
        "seconds": 1.5,
        "stages": {"config": {"files": ["config.toml"]}},
    }
