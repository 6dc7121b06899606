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

from dmeda_ctrl.planners.astar import astar_search, cost_to_go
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
