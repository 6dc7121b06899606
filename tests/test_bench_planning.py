"""The planning bench tables (``dmeda_ctrl/bench/planning.py``)."""

from __future__ import annotations

import pytest

from dmeda_ctrl.bench.planning import checkpoints, configurations


def test_configurations_share_information_per_family_and_end_with_astar():
    """``own``: the detour heuristic and the window search for every colony (PSO-RRT: the same
    search, no heuristic); ``paper``: η = 1/d without search; A* last, as the anchor."""
    rows = configurations()
    assert [r["label"] for r in rows] == [
        "de-mmaco [detour + window LS]",
        "mmas [detour + window LS]",
        "iaco [detour + window LS]",
        "pso-rrt [window LS]",
        "de-mmaco [local, paper's η = 1/d]",
        "mmas [local, paper's η = 1/d]",
        "iaco [local, paper's η = 1/d]",
        "astar (optimum)",
    ]
    own = [r for r in rows if r["family"] == "own" and r["algorithm"] != "pso-rrt"]
    assert all(r["options"] == {"heuristic": "detour", "local_search": "window"} for r in own)
    assert (
        rows[-1]["family"] == "anchor"
        and configurations(("oracle",))[0]["options"]["heuristic"] == "cost-to-go"
    )
    with pytest.raises(ValueError, match="unknown configuration family 'mine'"):
        configurations(("mine",))


def test_checkpoints_end_at_the_budget():
    assert checkpoints(400) == [6, 10, 20, 50, 100, 150, 200, 300, 400]
    assert checkpoints(18) == [6, 10, 18] and checkpoints(5) == [5]
