"""A* is the optimum: cross-checked against scipy's Dijkstra on an independently built graph
and against the stored optimal lengths of Moving AI scenario lines."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import FIXTURES
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.astar import AStarOptions, astar_search, cost_to_go, octile_field
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.grid import grid_map
from dmeda_ctrl.planners.mapio import load_map, read_scenario


def independent_adjacency(blocked: np.ndarray) -> csr_matrix:
    """Move graph built cell by cell from the rules (not from GridMap's tables)."""
    shape = blocked.shape
    nd = blocked.ndim
    rows, cols, vals = [], [], []
    for idx in itertools.product(*(range(n) for n in shape)):
        if blocked[idx]:
            continue
        for d in itertools.product((-1, 0, 1), repeat=nd):
            if not any(d):
                continue
            tgt = tuple(i + k for i, k in zip(idx, d))
            if any(t < 0 or t >= n for t, n in zip(tgt, shape)) or blocked[tgt]:
                continue
            nz = [i for i in range(nd) if d[i]]
            ok = True
            for r in range(1, len(nz)):  # every orthogonal cell the step passes
                for comb in itertools.combinations(nz, r):
                    side = tuple(idx[i] + (d[i] if i in comb else 0) for i in range(nd))
                    ok &= not blocked[side]
            if ok:
                rows.append(np.ravel_multi_index(idx, shape))
                cols.append(np.ravel_multi_index(tgt, shape))
                vals.append(math.sqrt(sum(k * k for k in d)))
    n = blocked.size
    return csr_matrix((vals, (rows, cols)), shape=(n, n))


@pytest.mark.parametrize(
    "shape,density,seed",
    [((12, 15), 0.3, 0), ((20, 20), 0.25, 1), ((30, 8), 0.35, 2), ((4, 7, 6), 0.2, 3), ((5, 5, 5), 0.3, 4)],
)
def test_astar_equals_scipy_dijkstra(shape, density, seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    grid = grid_map(blocked)
    adj = independent_adjacency(blocked)
    free = np.flatnonzero(~blocked.ravel())
    sources = rng.choice(free, size=4, replace=False)
    dist = dijkstra(adj, indices=sources)
    field_check = cost_to_go(grid, int(sources[0]))
    np.testing.assert_allclose(
        np.where(np.isinf(field_check), -1, field_check),
        np.where(np.isinf(dist[0]), -1, dist[0]),
        rtol=0,
        atol=1e-9,
    )
    for k, s in enumerate(sources):
        for g in rng.choice(free, size=6):
            res = astar_search(grid, int(s), int(g))
            if math.isinf(dist[k, g]):
                assert not res.found
            else:
                assert res.found and res.length == pytest.approx(dist[k, g], abs=1e-9)
                cells = grid.cells(res.path)
                assert grid.path_length(cells) == pytest.approx(res.length, abs=1e-9)


def _check_scenarios(grid, problems):
    for p in problems:
        res = astar_search(grid, grid.index(p.start), grid.index(p.goal))
        length = res.length if res.found else 0.0
        assert abs(length - p.optimal_length) <= 1e-4 + 1e-5 * p.optimal_length, p


def test_astar_matches_fixture_scenario():
    grid = load_map(FIXTURES / "maps" / "lak105d.map")
    _check_scenarios(grid, read_scenario(FIXTURES / "maps" / "lak105d.map.scen"))


@pytest.mark.parametrize(
    "name",
    [
        "single-agent/dao/arena.map",
        "single-agent/dao/den009d.map",
        "website-sample/random512-20-0.map",
        "website-sample/maze512-2-5.map",
        "gppc2021/rmtst01.map",
    ],
)
def test_astar_matches_movingai_optimal_lengths(movingai_dir, name):
    grid = load_map(movingai_dir / name)
    problems = read_scenario(movingai_dir / f"{name}.scen")
    step = max(1, len(problems) // 40)
    sample = problems[::step]
    if name.startswith("gppc2021"):  # keep the unreachable (length 0) lines in the sample
        sample += [p for p in problems if p.unreachable]
    _check_scenarios(grid, sample)


def test_ties_in_f_go_to_the_larger_g():
    """The documented tie rule, worked out by hand.  From (1, 1) to (3, 0) (row, column) on

        ..#..
        ....#
        .....
        .#.##
        .#...

    two open cells tie at f = 1 + √2 after the start: (2, 0) with g = √2, h = 1, and (2, 1)
    with g = 1, h = √2.  The deeper (2, 0) goes first; it reaches the goal at
    f = 1 + √2, which again beats (2, 1) on g.  So A* expands the start, (2, 0) and the
    goal: 3 cells (the newest-first order expands (2, 1) too: 4)."""
    rows = ["..#..", "....#", ".....", ".#.##", ".#..."]
    g = grid_map(np.array([[c == "#" for c in r] for r in rows]))
    res = astar_search(g, 1 * 5 + 1, 3 * 5 + 0)
    assert [divmod(int(c), 5) for c in res.path] == [(1, 1), (2, 0), (3, 0)]
    assert res.length == pytest.approx(1 + math.sqrt(2), rel=1e-15)
    assert res.expanded == 3


# -- From the mutation run of planners/astar.py ----------------------------------------------------
# Tests written from mutation testing of the planners (``.ci/mutation planners/...``).
#
# A* is checked by the textbook properties of best-first search with a consistent heuristic,
# computed independently of the planner: scipy's Dijkstra on a graph built cell by cell
# (:func:`independent_adjacency` above) gives the exact distance from the start,
# the octile distance is computed here from its definition (sorted coordinate differences),
# and then A* must expand every cell with ``g + h < C*`` and no cell with ``g + h > C*``
# (``C*`` the optimum), Dijkstra every cell closer than ``C*`` and none farther.


EPS = 1e-9  # distances are sums of 1, sqrt 2, sqrt 3: equal ones agree to ~1e-13


def _octile(a, b) -> float:
    """The octile distance from its definition: d1 >= d2 (>= d3) the sorted |differences|,
    d1 + (sqrt 2 - 1) d2 (+ (sqrt 3 - sqrt 2) d3)."""
    d = sorted((abs(x - y) for x, y in zip(a, b)), reverse=True)
    out = d[0] + (math.sqrt(2) - 1) * d[1]
    return out + (math.sqrt(3) - math.sqrt(2)) * d[2] if len(d) == 3 else out


def _cells(blocked: np.ndarray) -> list[tuple[int, ...]]:
    """Coordinates (x, y[, z]) of every cell in linear-index order."""
    return [tuple(int(v) for v in np.unravel_index(i, blocked.shape)[::-1]) for i in range(blocked.size)]


@pytest.mark.parametrize(
    "shape, density, seed",
    [((14, 17), 0.25, 0), ((9, 23), 0.15, 1), ((5, 6, 7), 0.2, 2), ((4, 9, 3), 0.1, 3)],
)
def test_astar_and_dijkstra_expand_exactly_the_cells_the_theory_says(shape, density, seed):
    """Written against a mutation-run survivor of planners/astar.py."""
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    grid = grid_map(blocked)
    cells = _cells(blocked)
    adj = independent_adjacency(blocked)
    free = np.flatnonzero(~blocked.ravel())
    checked = 0
    for s in rng.choice(free, size=5, replace=False):
        dist = dijkstra(adj, indices=int(s))
        for g in rng.choice(free, size=4, replace=False):
            if g == s or math.isinf(dist[g]):
                continue
            best = dist[g]
            h = np.array([_octile(c, cells[g]) for c in cells])
            f = dist + h
            res = astar_search(grid, int(s), int(g))
            assert res.length == pytest.approx(best, abs=EPS)
            must, may = int(np.sum(f < best - EPS)), int(np.sum(f <= best + EPS))
            assert must + 1 <= res.expanded <= may, (s, g)  # +1: the goal itself
            dij = astar_search(grid, int(s), int(g), heuristic=False)
            assert dij.length == pytest.approx(best, abs=EPS)
            must, may = int(np.sum(dist < best - EPS)), int(np.sum(dist <= best + EPS))
            assert must + 1 <= dij.expanded <= may, (s, g)
            checked += 1
    assert checked >= 8


@pytest.mark.parametrize(
    "shape, start, goal",
    [
        ((9, 12), (0, 0), (11, 4)),
        ((9, 12), (10, 8), (1, 2)),
        ((9, 12), (3, 0), (3, 8)),
        ((9, 12), (8, 5), (0, 0)),  # goal index 0 is a goal, not the "no goal" sentinel
        ((6, 7, 8), (5, 6, 4), (0, 0, 0)),
        ((6, 7, 8), (0, 0, 0), (7, 3, 5)),
        ((6, 7, 8), (6, 6, 1), (0, 2, 4)),
    ],
)
def test_astar_on_an_empty_grid_expands_only_its_path(shape, start, goal):
    """With the exact (octile) heuristic and ties broken towards the larger g, A* walks
    straight to the goal: one expansion per path cell, and the optimum is the octile distance.

    Written against a mutation-run survivor of planners/astar.py.
    """
    grid = grid_map(np.zeros(shape, dtype=bool))
    res = astar_search(grid, grid.index(start), grid.index(goal))
    assert res.length == pytest.approx(_octile(start, goal), abs=1e-12)
    assert res.expanded == res.path.size
    assert grid.cells(res.path)[0] == start and grid.cells(res.path)[-1] == goal
    assert grid.path_length(grid.cells(res.path)) == pytest.approx(res.length, abs=1e-12)


def test_unreachable_goal_expands_the_start_component():
    """Written against a mutation-run survivor of planners/astar.py."""
    blocked = np.zeros((5, 7), dtype=bool)
    blocked[:, 3] = True  # a wall: the left part has 5 x 3 = 15 cells
    grid = grid_map(blocked)
    for heuristic in (True, False):
        res = astar_search(grid, grid.index((0, 0)), grid.index((6, 4)), heuristic=heuristic)
        assert not res.found and math.isinf(res.length) and res.path.size == 0
        assert res.expanded == 15
    field = cost_to_go(grid, grid.index((6, 4)))
    assert np.isinf(field[[grid.index((x, y)) for x in range(3) for y in range(5)]]).all()


@pytest.mark.parametrize("shape", [(4, 6), (3, 4, 5)])
def test_octile_field_by_hand(shape):
    """Written against a mutation-run survivor of planners/astar.py."""
    grid = grid_map(np.zeros(shape, dtype=bool))
    cells = _cells(np.zeros(shape, dtype=bool))
    goal = len(cells) // 3
    want = np.array([_octile(c, cells[goal]) for c in cells])
    np.testing.assert_allclose(octile_field(grid, goal), want, rtol=0, atol=1e-12)
    # on an empty grid it is the exact cost to go (the independent Dijkstra)
    np.testing.assert_allclose(cost_to_go(grid, goal), want, rtol=0, atol=1e-9)


def test_astar_planner_options_and_result():
    """Written against a mutation-run survivor of planners/astar.py."""
    with pytest.raises(
        ConfigError, match="A\\* heuristic must be 'octile' or 'none' \\(Dijkstra\\), got 'manhattan'"
    ):
        AStarOptions(heuristic="manhattan")
    blocked = np.zeros((8, 10), dtype=bool)
    blocked[2:7, 4] = True
    problem = PlanningProblem(grid_map(blocked), (0, 4), (9, 4))
    a = planner("astar").solve(problem)
    d = planner("astar", heuristic="none").solve(problem)
    raw = astar_search(problem.grid, problem.start_index, problem.goal_index)
    assert a.found and a.length == pytest.approx(raw.length, abs=1e-12) == pytest.approx(d.length, abs=1e-12)
    assert a.iterations == 1 and a.history == [raw.length]
    assert a.info["expanded"] == raw.expanded < d.info["expanded"]
    assert a.heuristic == "octile" and d.heuristic == "none"


@pytest.mark.parametrize("shape, seed", [((8, 9), 0), ((4, 4, 4), 3)])
def test_astar_expansions_on_every_pair_of_a_small_map(shape, seed):
    """Every start/goal pair of a small random map: the A* and Dijkstra optimum is scipy's
    Dijkstra distance, no cell with ``g + h > C*`` is ever expanded (a heap whose order is
    broken -- a stale position after a pop, say -- expands one too many somewhere), and the
    full backward Dijkstra of :func:`cost_to_go` is scipy's distance field (the graph is
    symmetric).  Exhaustive on purpose: a heap fault shows only for some pairs.

    Written against a mutation-run survivor of planners/astar.py.
    """
    blocked = np.random.default_rng(seed).random(shape) < 0.3
    grid = grid_map(blocked)
    cells = _cells(blocked)
    adj = independent_adjacency(blocked)
    free = [int(i) for i in np.flatnonzero(~blocked.ravel())]
    octile = {g: np.array([_octile(c, cells[g]) for c in cells]) for g in free}
    pairs = 0
    for s in free:
        dist = dijkstra(adj, indices=s)
        np.testing.assert_allclose(cost_to_go(grid, s), dist, rtol=0, atol=EPS)
        for g in free:
            if g == s:
                continue
            for heuristic in (True, False):
                res = astar_search(grid, s, g, heuristic=heuristic)
                best = dist[g]
                if math.isinf(best):
                    assert not res.found
                    continue
                assert res.length == pytest.approx(best, abs=EPS)
                f = dist + (octile[g] if heuristic else 0.0)
                must, may = int(np.sum(f < best - EPS)), int(np.sum(f <= best + EPS))
                assert must + 1 <= res.expanded <= may, (s, g, heuristic)
                pairs += 1
    assert pairs >= 1000
