"""models/loop_simulation.py: the result of a loop's run (names, the old import names)."""

from __future__ import annotations

from dmeda_ctrl.models import loop_run, loop_simulation
from dmeda_ctrl.models.loop_simulation import unique_names


def test_unique_names():
    assert unique_names(["x", "x_output"], ["x", "y", "y"], "output") == ["x_output2", "y", "y_output"]


def test_the_old_import_names_are_the_same_objects():
    for name in ("LoopSimulation", "loop_result", "unique_names", "output_names"):
        assert getattr(loop_run, name) is getattr(loop_simulation, name), name
