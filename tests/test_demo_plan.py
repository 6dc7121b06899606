"""The demo's plan stage (``dmeda_ctrl/demo/plan.py``)."""

from __future__ import annotations

import numpy as np


def test_demo_stage_writes_plan_and_reference(tmp_path):
    from dmeda_ctrl.config import default_config
    from dmeda_ctrl.demo import DemoContext
    from dmeda_ctrl.demo.plan import plan_stage
    from dmeda_ctrl.models.reference import load_reference

    ctx = DemoContext(out=tmp_path, config=default_config(), seed=0, rng=np.random.default_rng(0), quick=True)
    out = plan_stage(ctx)
    assert set(out["files"]) == {"map_paths.png", "plan.json", "reference.json"}
    assert all((tmp_path / f).exists() for f in out["files"])
    assert out["length"] >= out["astar_length"] - 1e-9
    load_reference(tmp_path / out["reference"])
