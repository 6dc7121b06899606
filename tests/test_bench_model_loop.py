"""Tests of dmeda_ctrl/bench/model_loop.py (``dmeda bench model``)."""

from __future__ import annotations


def test_model_targets_are_met():
    """``dmeda bench model``: poles/margins vs python-control, A/B vs central differences,
    the robot's JSON through --model robot (issue 24's targets)."""
    from dmeda_ctrl.bench.model_loop import FD_RTOL, POLE_MARGIN_RTOL, model_loop_targets

    data = model_loop_targets(quick=True)
    assert data["robot_bitwise"] is True and len(data["cases"]) == 3
    for case in data["cases"].values():
        assert case["poles_rel_diff"] <= POLE_MARGIN_RTOL and case["margins_rel_diff"] <= POLE_MARGIN_RTOL
        assert case["fd_rel_diff"] <= FD_RTOL and case["verdict"] == "stable"
