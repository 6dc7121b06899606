"""``dmeda plan``: single queries, scenario files, outputs and bad input (exit 2, one line)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import FIXTURES

LAK = FIXTURES / "maps" / "lak105d.map"


def test_plan_single_query_json_and_outputs(cli, tmp_path):
    ref, fig = tmp_path / "ref.json", tmp_path / "fig.png"
    proc = cli(
        "plan",
        str(LAK),
        "--start",
        "1,1",
        "--goal",
        "20,20",
        "--seed",
        "3",
        "--json",
        "--trajectory",
        str(ref),
        "--plot",
        str(fig),
        check=True,
    )
    out = json.loads(proc.stdout)
    for key in ("found", "length", "smoothed_length", "path", "time_ms", "algorithm", "heuristic"):
        assert key in out
    assert out["found"] and out["algorithm"] == "de-mmaco" and out["heuristic"] == "detour"
    assert out["path"][0] == [1, 1] and out["path"][-1] == [20, 20]
    astar = json.loads(
        cli("plan", str(LAK), "--start", "1,1", "--goal", "20,20", "-a", "astar", "--json", check=True).stdout
    )
    assert out["length"] >= astar["length"] - 1e-9
    data = json.loads(ref.read_text())
    assert data["format"] == "dmeda-reference" and len(data["t"]) > 2
    assert fig.stat().st_size > 1000


def test_plan_scenario_file(cli):
    proc = cli(
        "plan", str(LAK), "--scen", str(LAK) + ".scen", "--limit", "12", "-a", "mmas", "--json", check=True
    )
    out = json.loads(proc.stdout)
    for key in (
        "problems",
        "solved",
        "success_rate",
        "mean_length_ratio",
        "max_length_ratio",
        "median_time_ms",
    ):
        assert key in out
    assert out["problems"] == 12 and out["success_rate"] == 1.0
    assert 1.0 - 1e-5 <= out["mean_length_ratio"] <= out["max_length_ratio"]


def test_plan_3d_npy_map(cli, tmp_path):
    rng = np.random.default_rng(0)
    arr = (rng.random((4, 8, 8)) < 0.15).astype(np.uint8)
    arr[0, 0, 0] = arr[3, 7, 7] = 0
    p = tmp_path / "m.npy"
    np.save(p, arr)
    from dmeda_ctrl.planners.base import PlanningProblem, planner
    from dmeda_ctrl.planners.grid import grid_map

    optimum = planner("astar").solve(PlanningProblem(grid_map(arr), (0, 0, 0), (7, 7, 3)))
    assert optimum.found
    out = json.loads(cli("plan", str(p), "--start", "0,0,0", "--goal", "7,7,3", "--json", check=True).stdout)
    assert out["found"] and out["path"][0] == [0, 0, 0] and out["path"][-1] == [7, 7, 3]
    assert out["length"] >= optimum.length - 1e-9


@pytest.mark.parametrize(
    "args,message",
    [
        (["--start", "40,1", "--goal", "2,2"], "start (40,1) is outside the 31x25 map"),
        (["--start", "1,1", "--goal", "5,0"], "goal (5,0) is inside an obstacle"),
        (["--start", "1,1"], "--start and --goal are required"),
        (["--start", "1,1", "--goal", "2,2", "-a", "astar", "--heuristic", "local"], "--heuristic applies"),
        (["--start", "1,1", "--goal", "2,2", "-o", "n_ant=3"], "did you mean 'n_ants'"),
    ],
)
def test_plan_bad_input_exit_2(cli, args, message):
    proc = cli("plan", str(LAK), *args)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_plan_bad_map_files_exit_2(cli, tmp_path):
    ragged = tmp_path / "ragged.txt"
    ragged.write_text("....\n..#\n....\n")
    proc = cli("plan", str(ragged), "--start", "0,0", "--goal", "3,2")
    assert proc.returncode == 2 and "line 2" in proc.stderr and "ragged" in proc.stderr
    unknown = tmp_path / "unknown.txt"
    unknown.write_text("....\n..?.\n")
    proc = cli("plan", str(unknown), "--start", "0,0", "--goal", "3,1")
    assert proc.returncode == 2 and "line 2, column 3" in proc.stderr
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    proc = cli("plan", str(empty), "--start", "0,0", "--goal", "0,0")
    assert proc.returncode == 2 and "empty map" in proc.stderr


def test_plan_unreachable_goal_reports_found_false(cli, tmp_path):
    m = tmp_path / "wall.txt"
    m.write_text("..#..\n..#..\n..#..\n")
    out = json.loads(cli("plan", str(m), "--start", "0,0", "--goal", "4,2", "--json", check=True).stdout)
    assert out["found"] is False and out["length"] is None and out["path"] == []


def test_plan_movingai_dao_sample_with_demmaco(cli, movingai_dir):
    dao = movingai_dir / "single-agent" / "dao"
    out = json.loads(
        cli(
            "plan",
            str(dao / "den009d.map"),
            "--scen",
            str(dao / "den009d.map.scen"),
            "--limit",
            "40",
            "--json",
            check=True,
        ).stdout
    )
    assert out["success_rate"] == 1.0 and out["mean_length_ratio"] <= 1.02
