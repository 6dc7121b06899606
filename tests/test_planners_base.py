"""Property tests for every planner behind the common interface, determinism and bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dmeda_ctrl.errors import ConfigError, MapError
from dmeda_ctrl.planners import antwalk, astar
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import (
    ORACLE,
    ORACLE_LABEL,
    PLANNERS,
    PlanningProblem,
    PlanResult,
    Termination,
    planner,
)
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.terminations import Stagnation

ALL = sorted(PLANNERS)
FAST = {
    "mmas": dict(termination=Termination(15, 5)),
    "iaco": dict(termination=Termination(15, 5)),
    "de-mmaco": dict(termination=Termination(5, 2)),
    "pso-rrt": dict(termination=Termination(3, 2)),
    "astar": {},
}
PROPERTY = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def fast(name: str, **options):
    return planner(name, options, **FAST[name])


@st.composite
def problems(draw, ndim=2):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    shape = tuple(draw(st.integers(2, 5 if ndim == 3 else 14)) for _ in range(ndim))
    density = draw(st.floats(0.0, 0.45))
    blocked = rng.random(shape) < density
    free = np.flatnonzero(~blocked.ravel())
    if free.size == 0:
        blocked.flat[0] = False
        free = np.array([0])
    grid = grid_map(blocked)
    s, g = rng.choice(free, size=2)
    return PlanningProblem(grid, grid.cell(s), grid.cell(g))


def check_result(problem: PlanningProblem, res: PlanResult) -> None:
    grid = problem.grid
    optimum = astar_search(grid, problem.start_index, problem.goal_index)
    assert res.found == optimum.found
    if not res.found:
        assert res.path == [] and math.isinf(res.length)
        return
    path = res.path
    assert path[0] == problem.start and path[-1] == problem.goal
    total = 0.0
    for a, b in zip(path[:-1], path[1:]):
        d = [q - p for p, q in zip(a, b)]
        assert max(abs(v) for v in d) == 1, "steps must go to a neighbour"
        assert grid.is_free(b), "path enters an obstacle"
        nz = [i for i, v in enumerate(d) if v]
        for i in nz:  # orthogonal side cells must be free
            side = list(a)
            side[i] += d[i]
            assert grid.is_free(side), "path cuts a corner"
        if len(nz) == 3:
            for i in nz:
                side = list(b)
                side[i] -= d[i]
                assert grid.is_free(side), "path cuts a corner (3D)"
        total += math.sqrt(sum(v * v for v in d))
    assert res.length == pytest.approx(total, abs=1e-9)
    assert res.length >= optimum.length - 1e-9
    assert len(set(path)) == len(path), "loops must be removed"
    assert res.smoothed_path[0] == problem.start and res.smoothed_path[-1] == problem.goal
    assert res.smoothed_length <= res.length + 1e-9


@pytest.mark.parametrize("name", ALL)
@PROPERTY
@given(problem=problems())
def test_planner_properties_2d(name, problem):
    check_result(problem, fast(name).solve(problem, seed=1))


@pytest.mark.parametrize("name", ALL)
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem=problems(ndim=3))
def test_planner_properties_3d(name, problem):
    check_result(problem, fast(name).solve(problem, seed=2))


@pytest.mark.parametrize("heuristic", ["detour", "local", "goal", "cost-to-go"])
@pytest.mark.parametrize("name", ["mmas", "de-mmaco", "iaco"])
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem=problems())
def test_ant_heuristics_give_valid_paths(name, heuristic, problem):
    check_result(problem, fast(name, heuristic=heuristic).solve(problem, seed=3))


@pytest.mark.parametrize("name", ALL)
def test_unreachable_goal_gives_found_false(name):
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[:, 4] = True  # a wall splits the map
    problem = PlanningProblem(grid_map(blocked), (0, 0), (8, 8))
    res = fast(name).solve(problem, seed=0)
    assert res.found is False and res.path == [] and res.to_dict()["length"] is None


@pytest.mark.parametrize("name", ALL)
def test_start_equals_goal(name):
    problem = PlanningProblem(grid_map(np.zeros((4, 4))), (1, 2), (1, 2))
    res = fast(name).solve(problem, seed=0)
    assert res.found and res.path == [(1, 2)] and res.length == 0.0


def _random_problem(seed: int, size: int = 25, density: float = 0.25) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    while True:
        blocked = rng.random((size, size)) < density
        blocked[0, 0] = blocked[-1, -1] = False
        grid = grid_map(blocked)
        if astar_search(grid, 0, grid.n_cells - 1).found:
            return PlanningProblem(grid, (0, 0), (size - 1, size - 1))


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("heuristic", ["goal", "local"])
def test_same_seed_same_path(name, heuristic):
    problem = _random_problem(5)
    opts = {"heuristic": heuristic} if name in ("mmas", "de-mmaco", "iaco") else {}
    a = fast(name, **opts).solve(problem, seed=11)
    b = fast(name, **opts).solve(problem, seed=11)
    assert a.path == b.path and a.history == b.history
    if name in ("mmas", "iaco", "de-mmaco", "pso-rrt") and heuristic == "local":
        runs = {tuple(fast(name, **opts).solve(problem, seed=s).path) for s in range(4)}
        assert len(runs) > 1, "different seeds should explore differently"


def test_default_demmaco_is_bounded_by_astar_and_near_optimal():
    # the default (detour heuristic + bounded-window local search, no whole-map search);
    # 5 % is far above its measured mean (~1.003 on 50x50 maps), far below 'local' (~1.3)
    for seed in range(4):
        problem = _random_problem(100 + seed, size=30)
        optimum = planner("astar").solve(problem)
        res = planner("de-mmaco").solve(problem, seed=seed)
        assert res.heuristic == "detour" and res.info["cells_read"]["heuristic"] == 0
        assert res.length >= optimum.length - 1e-9
        assert res.length <= 1.05 * optimum.length
        local = fast("de-mmaco", heuristic="local").solve(problem, seed=seed)
        assert local.length >= optimum.length - 1e-9


def test_mmas_warm_start_uses_pheromone():
    problem = _random_problem(7)
    first = planner("mmas", heuristic="goal").solve(problem, seed=0)
    assert first.pheromone is not None and first.pheromone.shape == problem.grid.neighbours.shape
    warm = planner("mmas", heuristic="goal").solve(problem, seed=1, pheromone=first.pheromone)
    assert warm.found and warm.length <= first.length * 1.2
    with pytest.raises(ConfigError, match="pheromone must have shape"):
        planner("mmas").solve(problem, seed=0, pheromone=np.ones((3, 3)))


def test_options_and_registry_errors():
    with pytest.raises(ConfigError, match="did you mean 'n_ants'"):
        planner("mmas", n_ant=3)
    with pytest.raises(ConfigError, match="did you mean 'de-mmaco'"):
        planner("de-mmacp")
    with pytest.raises(ConfigError, match="rho must be in"):
        planner("mmas", rho=1.5)
    with pytest.raises(ConfigError, match="did you mean 'field'"):
        planner("mmas", heuristic="fields")
    with pytest.raises(ConfigError, match="did you mean 'cost-to-go'"):
        planner("de-mmaco", heuristic="cost-to-gp")
    with pytest.raises(ConfigError, match="did you mean 'window'"):
        planner("iaco", local_search="windw")
    with pytest.raises(ConfigError, match="ls_radius must be <= 8"):
        planner("mmas", ls_radius=9)
    with pytest.raises(ConfigError, match="population must be an integer >= 4"):
        planner("de-mmaco", population=3)
    with pytest.raises(ConfigError, match="max_iterations"):
        Termination(max_iterations=0)
    with pytest.raises(MapError, match="inside an obstacle"):
        PlanningProblem(grid_map(np.array([[0, 1]])), (0, 0), (1, 0))
    with pytest.raises(ConfigError, match="seed must be a non-negative integer"):
        planner("astar").solve(PlanningProblem(grid_map(np.zeros((2, 2))), (0, 0), (1, 1)), seed=-1)


def test_oracle_heuristic_is_the_exact_detour_of_a_step():
    from dmeda_ctrl.planners.antwalk import heuristic_log_eta
    from dmeda_ctrl.planners.astar import cost_to_go

    problem = _random_problem(9, size=12)
    grid = problem.grid
    log_eta, field, reads = heuristic_log_eta(grid, problem.goal_index, "field", epsilon=0.1)
    np.testing.assert_allclose(field, cost_to_go(grid, problem.goal_index))
    assert reads.sum() == np.isfinite(field).sum()  # the whole reachable map is read
    i = problem.start_index
    for k in range(grid.n_dirs):
        j = grid.neighbours[i, k]
        if j < 0:
            assert log_eta[i, k] == -np.inf
            continue
        detour = grid.step_cost[k] + field[j] - field[i]
        assert log_eta[i, k] == pytest.approx(-math.log(max(detour, 0.0) + 0.1))
    # an optimal first step has zero detour, hence the largest possible eta 1/epsilon
    path = astar_search(grid, problem.start_index, problem.goal_index).path
    k_opt = int(np.flatnonzero(grid.neighbours[i] == path[1])[0])
    assert log_eta[i, k_opt] == pytest.approx(math.log(10.0))
    local, none, no_reads = heuristic_log_eta(grid, problem.goal_index, "local")
    assert none is None and not no_reads.any()
    assert local[i, k_opt] == pytest.approx(-math.log(grid.step_cost[k_opt]))


def test_mmas_pheromone_stays_within_bounds():
    from dmeda_ctrl.planners.mmas import mmas_episode, new_colony

    problem = _random_problem(10, size=15)
    o = planner("mmas", heuristic="goal", tau_ratio=20.0).options
    colony = new_colony(problem, o, 5, 0.2, None)
    rng = np.random.default_rng(0)
    mmas_episode(colony, 6, 5, (1.0, 3.0, 0.2, 0.3), o, rng)
    tau_max = 1.0 / (0.2 * colony.best_length)
    assert colony.tau.max() <= tau_max * (1 + 1e-12)
    assert colony.tau.min() >= tau_max / 20.0 * (1 - 1e-12)
    # the best path's edges carry more pheromone than the average edge
    bp, bd = colony.best_path, colony.best_dirs
    assert colony.tau[bp[:-1], bd[:-1]].mean() > colony.tau.mean()


# -- Termination.stagnation_tol in every planner: only improvements larger than the
# threshold (on the best at the last counted improvement) reset the stagnation count.


def _entries(history: list[float], first: float, stagnation: int, tol: float, cap: int) -> int:
    """History entries a run must have: it stops after the first iteration that makes
    *stagnation* consecutive ones without an improvement larger than *tol* (else at *cap*)."""
    counter = Stagnation(max(tol, 1e-12), first)
    for k, best in enumerate(history, 1):
        if counter.update(best) >= stagnation:
            return k
    return cap


# weak settings (few ants, no local search), so that runs improve by sub-cell steps
_ANTS = {"n_ants": 3, "local_search": "none", "q0": 0.2, "beta": 1.0}


# (planner, options, offset): DE-MMACO's history starts with its initial population's best
@pytest.mark.parametrize(
    "name, options, offset",
    [
        ("mmas", _ANTS, 0),
        ("iaco", _ANTS, 0),
        ("psorrt", {"particles": 3, "local_search": "none"}, 0),
        ("de-mmaco", {"population": 4, "n_ants": 2, "local_search": "none"}, 1),
    ],
)
def test_every_planner_honours_stagnation_tol(name, options, offset):
    earlier = 0
    for size, seed in [(n, s) for n in (18, 24) for s in range(4)]:
        rng = np.random.default_rng(seed)
        blocked = rng.random((size, size)) < 0.25
        blocked[0, 0] = blocked[-1, -1] = False
        problem = PlanningProblem(grid_map(blocked), (0, 0), (size - 1, size - 1))
        term = {"max_iterations": 30, "stagnation": 2, "stagnation_tol": 1.0}
        res = planner(name, termination=term, **options).solve(problem, seed=seed)
        assert res.found, (name, size, seed)
        h = list(res.history)
        first = h[0] if offset else math.inf
        assert len(h) == _entries(h[offset:], first, 2, 1.0, 30) + offset, (name, size, seed)
        assert res.iterations == len(h) - offset
        free = planner(name, termination={**term, "stagnation_tol": 0.0}, **options).solve(problem, seed=seed)
        assert list(free.history[: len(h)]) == h  # same run: the threshold only moves the stop
        earlier += len(h) < len(free.history)
    assert earlier > 0, name  # some run tells the two rules apart


# -- No whole-map information but the oracle's; the walk budget ------------------------------------


def _open_problem(size: int = 120, density: float = 0.05, seed: int = 3) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    blocked = rng.random((size, size)) < density
    start, goal = (size // 12, size // 10), (3 * size // 8, size // 4)
    blocked[start[1], start[0]] = blocked[goal[1], goal[0]] = False
    return PlanningProblem(grid_map(blocked), start, goal)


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


# --------------------------------------------------------------------------- budgets
@pytest.mark.parametrize("name", [n for n in sorted(PLANNERS) if n != "astar"])
def test_walk_budget_is_met_exactly(name):
    problem = _open_problem(size=25, density=0.2)
    for budget in (7, 25):
        res = planner(name, termination=Termination(max_evaluations=budget)).solve(problem, seed=0)
        assert res.info["walks"] == budget
        assert res.info["trace_walks"][-1] == budget
