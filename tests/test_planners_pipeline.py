"""Post-processing, trajectories, replanning, plots, benchmarks and the demo stage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dmeda_ctrl.errors import PlanningError
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.postprocess import line_of_sight, rasterize, remove_loops, shortcut
from dmeda_ctrl.planners.trajectory import reference_table, save_reference_json, trajectory_from_path


def test_remove_loops():
    assert remove_loops([1, 2, 3, 2, 4, 5, 4, 6]).tolist() == [1, 2, 4, 6]
    assert remove_loops([7]).tolist() == [7]


def test_line_of_sight_follows_move_model():
    g = grid_map(np.array([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]]))
    assert line_of_sight(g, (0, 0), (3, 0))
    assert not line_of_sight(g, (0, 0), (2, 2))  # passes the blocked cell (1,1)
    # the diagonal (0,0)->(1,1) is blocked; (2,0)->(3,1) is legal
    assert not line_of_sight(g, (0, 0), (1, 1))
    assert line_of_sight(g, (2, 0), (3, 1))


def test_shortcut_and_rasterize_never_lengthen_2d_paths():
    rng = np.random.default_rng(0)
    solved = 0
    for k in range(10):
        blocked = rng.random((15, 15)) < 0.2
        blocked[0, 0] = blocked[-1, -1] = False
        g = grid_map(blocked)
        problem = PlanningProblem(g, (0, 0), (14, 14))
        res = planner("mmas", heuristic="local").solve(problem, seed=k)
        # a map is skipped only when it is disconnected (A* decides), never because MMAS failed
        assert res.found == planner("astar").solve(problem, seed=0).found, k
        if not res.found:
            continue
        solved += 1
        idx = g.indices(res.path)
        way = shortcut(g, idx)
        cells = rasterize(g, way)
        assert cells is not None
        assert g.is_valid_path(g.cells(cells))
        assert g.path_length(g.cells(cells)) <= res.length + 1e-9
        # each shortcut segment's grid length is the octile distance of its ends
        wc = g.cells(way)
        assert g.path_length(g.cells(cells)) == pytest.approx(
            sum(octile_distance(a, b) for a, b in zip(wc[:-1], wc[1:]))
        )
    assert solved >= 8  # the property was checked on most of the maps (9 of 10 are connected)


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


def test_replanning_success_and_determinism():
    from dmeda_ctrl.planners.replanning import replan_dynamic, step_cells

    assert set(step_cells((0, 0), (1, 1))) == {(1, 1), (1, 0), (0, 1)}
    rng = np.random.default_rng(2)
    blocked = rng.random((15, 15)) < 0.15
    blocked[0, 0] = blocked[-1, -1] = False
    g = grid_map(blocked)
    for algo in ("astar", "de-mmaco", "mmas"):
        a = replan_dynamic(g, (0, 0), (14, 14), algorithm=algo, n_obstacles=8, seed=3)
        b = replan_dynamic(g, (0, 0), (14, 14), algorithm=algo, n_obstacles=8, seed=3)
        assert a.path == b.path and a.replans == b.replans
        assert a.success and a.path[-1] == (14, 14)
        assert g.is_valid_path(a.path)
        assert a.length >= planner("astar").solve(PlanningProblem(g, (0, 0), (14, 14))).length - 1e-9


def test_plot_paths_2d_and_3d(tmp_path):
    from dmeda_ctrl.planners.plot import plot_paths, save_figure

    g = grid_map(np.zeros((6, 6)))
    res = planner("astar").solve(PlanningProblem(g, (0, 0), (5, 5)))
    fig = plot_paths(g, {"A*": res}, (0, 0), (5, 5), smoothed=True)
    assert save_figure(fig, tmp_path / "p.png").stat().st_size > 1000
    g3 = grid_map(np.zeros((3, 6, 6)))
    res3 = planner("astar").solve(PlanningProblem(g3, (0, 0, 0), (5, 5, 2)))
    assert len(plot_paths(g3, {"A*": res3}, (0, 0, 0), (5, 5, 2)).axes) == 2


def test_benchmarks_return_consistent_dicts(tmp_path):
    from dmeda_ctrl.planners.benchmark import grid3d_benchmark, movingai_benchmark, random_grid_benchmark

    out = random_grid_benchmark(size=12, density=0.2, maps=3, algorithms=("astar", "de-mmaco"), seed=1)
    assert out["results"]["astar"]["mean_length_ratio"] == pytest.approx(1.0)
    assert out["results"]["astar"]["success_rate"] == 1.0
    assert out["results"]["de-mmaco"]["mean_length_ratio"] >= 1.0 - 1e-12
    assert out["results"]["de-mmaco"]["peak_memory_mb"] > 0
    out3 = grid3d_benchmark(8, 8, 4, 0.2, maps=2, algorithms=("astar",))
    assert out3["results"]["astar"]["max_length_ratio"] == pytest.approx(1.0)
    from conftest import FIXTURES

    mai = movingai_benchmark(FIXTURES / "maps" / "lak105d.map", limit=10, algorithm="astar")
    assert mai["success_rate"] == 1.0 and mai["max_length_ratio"] == pytest.approx(1.0, abs=1e-5)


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
