"""The default planner uses no whole-map information; MMAS pheromone update exact values;
the bounded-window local search; equal walk budgets and the labelled oracle in the bench."""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from dmeda_ctrl import datasets
from dmeda_ctrl.planners import antwalk, astar, demmaco
from dmeda_ctrl.planners.antwalk import Colony, evaporate_deposit
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import ORACLE, ORACLE_LABEL, PLANNERS, PlanningProblem, Termination, planner
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.localsearch import MAX_RADIUS, improve_path
from dmeda_ctrl.planners.mmas import mmas_episode, new_colony
from dmeda_ctrl.planners.postprocess import path_length_indices


def _open_problem(size: int = 120, density: float = 0.05, seed: int = 3) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    blocked = rng.random((size, size)) < density
    start, goal = (size // 12, size // 10), (3 * size // 8, size // 4)
    blocked[start[1], start[0]] = blocked[goal[1], goal[0]] = False
    return PlanningProblem(grid_map(blocked), start, goal)


def _dilate(mask: np.ndarray, shape: tuple[int, ...], radius: int) -> np.ndarray:
    return binary_dilation(mask.reshape(shape), np.ones((2 * radius + 1,) * len(shape), bool)).ravel()


# --------------------------------------------------------------------------- information
def test_default_demmaco_reads_only_cells_near_the_ants(monkeypatch):
    """Every cell the heuristic or the local search reads is within the window of a cell an
    ant visited; the total is a small part of the map (a hidden whole-map search fails this)."""
    colonies: list[Colony] = []
    real = demmaco.new_colony

    def spy(*args, **kwargs):
        colonies.append(real(*args, **kwargs))
        return colonies[-1]

    monkeypatch.setattr(demmaco, "new_colony", spy)
    problem = _open_problem()
    algo = planner("de-mmaco")
    assert algo.options.heuristic == "detour" and algo.options.local_search == "window"
    res = algo.solve(problem, seed=0)
    assert res.found and len(colonies) == 1
    colony, grid = colonies[0], problem.grid
    reads = colony.read_cells()
    assert not reads["heuristic"].any(), "the default heuristic must read no map cell"
    assert reads["local_search"].any(), "the local search ran"
    visited = reads["walk"].copy()
    visited[problem.goal_index] = True  # the walk stops on the goal without reading its row
    window = _dilate(visited, grid.shape, algo.options.ls_radius)
    outside = reads["local_search"] & ~window
    assert not outside.any(), f"{outside.sum()} cells read outside the window of the ants' cells"
    everything = reads["walk"] | reads["heuristic"] | reads["local_search"]
    reachable = np.isfinite(astar.cost_to_go(grid, problem.goal_index)).sum()
    assert everything.sum() < 0.25 * reachable
    assert res.info["cells_read"] == {k: int(v.sum()) for k, v in reads.items()}


def test_default_planners_never_call_a_whole_map_search(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("whole-map search called")

    for module in (astar, antwalk):
        monkeypatch.setattr(module, "cost_to_go", forbidden)
    monkeypatch.setattr(astar, "astar_search", forbidden)
    problem = _open_problem(size=40)
    for name in ("de-mmaco", "mmas", "iaco"):
        assert planner(name).solve(problem, seed=1).found
    with pytest.raises(AssertionError, match="whole-map search called"):
        planner("de-mmaco", heuristic=ORACLE).solve(problem, seed=1)


def test_oracle_reads_the_whole_map_and_is_labelled():
    problem = _open_problem(size=40)
    res = planner("de-mmaco", heuristic="field").solve(problem, seed=0)  # old name, same oracle
    reachable = int(np.isfinite(astar.cost_to_go(problem.grid, problem.goal_index)).sum())
    assert res.heuristic == ORACLE and res.info["cells_read"]["heuristic"] == reachable
    for name in ("de-mmaco", "mmas", "iaco"):
        assert planner(name).options.heuristic != ORACLE, "the oracle is never a default"
    from dmeda_ctrl.bench.planning import config_label, configurations

    labels = [c["label"] for c in configurations(("own", "paper", "oracle"))]
    oracle = [lab for lab in labels if ORACLE in lab]
    assert oracle and all(ORACLE_LABEL in lab for lab in oracle)
    assert all(ORACLE_LABEL not in lab for lab in labels if ORACLE not in lab)
    assert "paper" in config_label("iaco", {"heuristic": "local", "local_search": "none"})


# --------------------------------------------------------------------------- MMAS update
def test_evaporate_deposit_exact_values():
    # τ ← (1−ρ)τ + Δ on the path's edges, then clamp to [τ_min, τ_max]
    tau = np.array([[0.5, 0.9], [0.35, 0.2], [1.0, 0.6]])
    path = np.array([0, 1, 2], dtype=np.int32)
    dirs = np.array([1, 0, 0], dtype=np.int8)  # edges (0, 1) and (1, 0)
    evaporate_deposit(tau, 0.2, path, dirs, 3, 0.1, 0.3, 1.0)
    expected = np.array([[0.4, 0.82], [0.38, 0.3], [0.8, 0.48]])  # 0.16 -> τ_min = 0.3
    np.testing.assert_allclose(tau, expected, rtol=0, atol=1e-12)


def test_mmas_update_bounds_from_the_global_best():
    grid = grid_map(np.zeros((1, 3)))
    colony = Colony(grid, 0, 2, "goal", 0.1, 1, 1.0)
    colony.best_length = 2.0
    path = np.array([0, 1, 2], dtype=np.int32)
    dirs = np.array(
        [int(np.flatnonzero(grid.neighbours[0] == 1)[0]), int(np.flatnonzero(grid.neighbours[1] == 2)[0]), 0],
        dtype=np.int8,
    )
    tau_min, tau_max = colony.mmas_update(path, dirs, 2.0, rho=0.25, q=1.0, ratio=4.0)
    assert tau_max == pytest.approx(1.0 / (0.25 * 2.0)) and tau_min == pytest.approx(tau_max / 4.0)
    # every edge: 0.75 * 1 = 0.75 (inside [0.5, 2]); path edges + Q/L = 0.5 -> 1.25
    on_path = np.zeros_like(colony.tau, dtype=bool)
    on_path[[0, 1], dirs[:2]] = True
    np.testing.assert_allclose(colony.tau[on_path], 1.25, atol=1e-12)
    np.testing.assert_allclose(colony.tau[~on_path], 0.75, atol=1e-12)


def test_long_mmas_episode_reaches_tau_min_with_the_expected_contrast():
    rng = np.random.default_rng(0)
    blocked = rng.random((12, 12)) < 0.15
    blocked[0, 0] = blocked[-1, -1] = False
    grid = grid_map(blocked)
    problem = PlanningProblem(grid, (0, 0), (11, 11))
    if not astar_search(grid, 0, grid.n_cells - 1).found:  # pragma: no cover - seed fixed
        pytest.skip("map not connected")
    o = planner("mmas", deposit="global", tau_ratio=20.0, rho=0.2).options
    colony = new_colony(problem, o, 5, o.rho, None)
    mmas_episode(colony, 80, 5, (o.alpha, o.beta, o.rho, o.q0), o, np.random.default_rng(1))
    tau_max = o.q / (o.rho * colony.best_length)
    tau_min = tau_max / o.tau_ratio
    # (1 − 0.2)^80 ≈ 2e-8: every edge off the best path has decayed to the clamp τ_min
    assert colony.tau.min() == pytest.approx(tau_min, rel=1e-9)
    assert np.mean(np.isclose(colony.tau, tau_min, rtol=1e-9)) > 0.9
    bp, bd = colony.best_path, colony.best_dirs
    np.testing.assert_allclose(colony.tau[bp[:-1], bd[:-1]], tau_max, rtol=1e-9)
    assert colony.tau.max() / colony.tau.min() == pytest.approx(o.tau_ratio, rel=1e-9)


# --------------------------------------------------------------------------- local search
def _zigzag(grid, start: int, n: int) -> np.ndarray:
    w = grid.size[0]
    cells = [start]
    for k in range(n):
        cells.append(cells[-1] + (1 if k % 2 == 0 else w))  # right, down, right, down, ...
    return np.array(cells, dtype=np.int64)


def test_window_local_search_is_exact_on_an_open_segment():
    grid = grid_map(np.zeros((20, 20)))
    path = _zigzag(grid, 0, 12)  # (0,0) -> (6,6) by 12 unit steps, length 12
    better = improve_path(grid, path, window=16, radius=2)
    assert better[0] == path[0] and better[-1] == path[-1]
    # the whole path fits in one window: the result is the exact optimum (octile distance)
    assert path_length_indices(grid, better) == pytest.approx(octile_distance((0, 0), (6, 6)), abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_window_local_search_keeps_legal_paths_and_reads_only_the_corridor(seed):
    from dmeda_ctrl.planners.benchmark import random_connected_grid
    from dmeda_ctrl.planners.localsearch import LocalSearch

    rng = np.random.default_rng(seed)
    grid, _ = random_connected_grid((30, 30), 0.25, rng)
    colony = Colony(grid, 0, grid.n_cells - 1, "local", 0.1, 4, 1.0)
    assert colony.walk(4, 1.0, 1.0, 0.0, rng) >= 0
    for a in range(4):
        path = colony.ant(a)[0].astype(np.int64)
        ls = LocalSearch(grid, window=10, radius=3)
        out = ls.improve(path)
        assert out[0] == path[0] and out[-1] == path[-1] and len(set(out.tolist())) == out.size
        for u, v in zip(out[:-1], out[1:]):
            assert v in grid.neighbours[u], "every step is a legal move"
        assert path_length_indices(grid, out) <= path_length_indices(grid, path) + 1e-12
        mask = np.zeros(grid.n_cells, bool)
        mask[path] = True
        assert not (ls.reads.astype(bool) & ~_dilate(mask, grid.shape, 3)).any()
        # optimal paths are fixed points
        best = astar_search(grid, int(path[0]), int(path[-1])).path
        assert path_length_indices(grid, ls.improve(best)) == pytest.approx(path_length_indices(grid, best))


def test_window_radius_is_bounded():
    assert MAX_RADIUS == 8
    from dmeda_ctrl.errors import ConfigError

    for name in ("de-mmaco", "mmas", "iaco", "pso-rrt"):
        with pytest.raises(ConfigError, match="ls_radius must be <= 8"):
            planner(name, ls_radius=9)


# --------------------------------------------------------------------------- budgets
@pytest.mark.parametrize("name", [n for n in sorted(PLANNERS) if n != "astar"])
def test_walk_budget_is_met_exactly(name):
    problem = _open_problem(size=25, density=0.2)
    for budget in (7, 25):
        res = planner(name, termination=Termination(max_evaluations=budget)).solve(problem, seed=0)
        assert res.info["walks"] == budget
        assert res.info["trace_walks"][-1] == budget


def test_bench_tables_spend_equal_walks(tmp_path, monkeypatch):
    """Reads the produced Fig. 8 and Table 2 raw data: every configuration spent the same walks."""
    from dmeda_ctrl.bench import exp_paths
    from dmeda_ctrl.bench.results import BenchContext

    monkeypatch.setattr(exp_paths, "QUICK_WALKS", 18)
    ctx = BenchContext(out=tmp_path, quick=True, runs=2, seed=0)
    res = exp_paths.fig8(ctx)
    walks = {r["configuration"]: r["walks"] for r in res.raw if not r["configuration"].startswith("astar")}
    assert set(walks.values()) == {18} and len(walks) >= 8
    rows = {r["configuration"]: r for r in res.tables[0].rows}
    assert all(rows[c]["walks"] == "18–18" for c in walks)
    assert any("beat plain MMAS at equal walks" in n for n in res.notes)
    curves = res.tables[1].rows
    assert {r["walks"] for r in curves} >= {6, 10, 18}
    assert (tmp_path / "fig8_convergence.png").is_file()
    _, _, raw, _ = exp_paths.table2_planning(BenchContext(out=tmp_path, quick=True, runs=1, seed=0))
    budgets = [
        (r["walks_min"], r["walks_max"])
        for r in raw
        if r["group"] != "replan" and not r["planner"].startswith("astar")
    ]
    assert budgets and set(budgets) == {(18, 18)}


# --------------------------------------------------------------------------- data discovery
def test_data_dir_env_and_loud_skip(monkeypatch, tmp_path):
    monkeypatch.setenv(datasets.DATA_ENV, str(tmp_path))
    assert datasets.data_dir() == tmp_path and datasets.movingai_dir() == tmp_path / "movingai"
    path, why = datasets.movingai_map("arena")
    assert path is None and "DMEDA_DATA" in why and str(tmp_path) in why
    from dmeda_ctrl.bench.planning import movingai_run

    out = movingai_run("arena", 2, 0, walks=10)
    assert "skipped" in out and "not found" in out["skipped"]
    monkeypatch.delenv(datasets.DATA_ENV)
    default = datasets.data_dir()
    if os.environ.get("DMEDA_TEST_INSTALLED"):  # an installed copy has no checkout default
        assert default is None
        assert "set DMEDA_DATA" in datasets.movingai_map("arena")[1]
    else:
        assert default is not None and default.parts[-2:] == ("shared", "benchmarks")
