"""Trajectories from planned paths (``planners/trajectory.py``): limits, format, densification."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dmeda_ctrl.errors import PlanningError
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.planners.trajectory import reference_table, save_reference_json, trajectory_from_path


def test_trajectory_respects_limits_and_format(tmp_path):
    from dmeda_ctrl.models.reference import load_reference

    rng = np.random.default_rng(4)
    blocked = rng.random((15, 15)) < 0.15
    blocked[0, 0] = blocked[-1, -1] = False
    g = grid_map(blocked)
    res = planner("de-mmaco").solve(PlanningProblem(g, (0, 0), (14, 14)), seed=0)
    assert res.found
    traj = trajectory_from_path(
        res.path, cell_size=0.5, v_max=0.4, a_max=0.3, omega_max=0.8, grid=g, waypoints=res.smoothed_path
    )
    assert traj.collision_free
    assert traj.v.max() <= 0.4 + 1e-9 and traj.v[0] == 0.0 and traj.v[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.abs(traj.omega).max() <= 0.8 * 1.02
    assert np.abs(traj.dv).max() <= 0.3 * 1.1
    assert np.all(np.diff(traj.t) > 0)
    assert traj.x[0] == pytest.approx(0.0) and traj.y[-1] == pytest.approx(14 * 0.5)
    # every sample lies in a free cell
    cells = np.rint(np.stack([traj.x, traj.y], axis=1) / 0.5).astype(int)
    assert not g.blocked[cells[:, 1], cells[:, 0]].any()
    # the curve's length is between the straight line and the raw grid path
    assert math.hypot(7, 7) <= traj.length <= res.length * 0.5 + 1e-6
    table = reference_table(traj).to_mapping()
    assert table["format"] == "dmeda-reference" and len(table["t"]) == len(table["domega"])
    path = save_reference_json(traj, tmp_path / "ref.json")
    ref = load_reference(path)
    assert ref.duration == pytest.approx(traj.duration)
    assert json.loads(path.read_text())["meta"]["cell_size"] == 0.5
    with pytest.raises(PlanningError, match="at least two distinct cells"):
        trajectory_from_path([(1, 1), (1, 1)])


def test_trajectory_densifies_on_collision():
    # a hairpin corridor: a spline through the four corner waypoints alone leaves the corridor
    blocked = np.ones((5, 8), dtype=bool)
    blocked[1, 1:7] = False
    blocked[3, 1:7] = False
    blocked[2, 6] = False
    g = grid_map(blocked)
    path = [(x, 1) for x in range(1, 7)] + [(6, 2)] + [(x, 3) for x in range(6, 0, -1)]
    corners = [(1, 1), (6, 1), (6, 3), (1, 3)]
    traj = trajectory_from_path(path, grid=g, waypoints=corners)
    assert traj.collision_free
    assert len(traj.meta["waypoints"]) > len(corners)
    cells = np.rint(np.stack([traj.x, traj.y], axis=1)).astype(int)
    assert not g.blocked[cells[:, 1], cells[:, 0]].any()
    loose = trajectory_from_path(path, waypoints=corners)  # no map: no check, no densification
    cells = np.rint(np.stack([loose.x, loose.y], axis=1)).astype(int)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < 8) & (cells[:, 1] >= 0) & (cells[:, 1] < 5)
    assert (~inside).any() or g.blocked[cells[inside, 1], cells[inside, 0]].any()
