"""Ant walks (``planners/antwalk.py``): exact values on tiny grids, found by mutation testing.

The walks on hand-made grids (the transition rule's frequencies, backtracking, failed and
equally long walks, β = 0), ``Colony.improve`` (the local search written into the ant's
buffers), warm starts, the cells read, and the pheromone updates (``deposit_many``,
``evaporate_deposit``, ``Colony.mmas_update``) by hand.  The heuristic tables are in
``test_planners_antwalk_heuristic.py``, the walks against a pure-Python replica in
``test_planners_antwalk_replica.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.planners.antwalk import Colony, evaporate_deposit
from dmeda_ctrl.planners.grid import grid_map


# ------------------------------------------------------------------ walks (Colony.walk / walk_ants)
def _slot(grid, vector):
    return int(np.flatnonzero((np.asarray(grid.dirs) == vector).all(axis=1))[0])


def _two_routes(tau_a, tau_b, eta_a, eta_b):
    """3 x 3 open grid, start (0, 1), goal (2, 1); log η leaves two routes: A = east, east
    (length 2), B = north-east, south-east (length 2√2); the choice is made at the start."""
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((3, 3), dtype=bool))
    s, mid, top, g = (grid.index(c) for c in ((0, 1), (1, 1), (1, 0), (2, 1)))
    colony = Colony(grid, s, g, "local", 0.1, 4000, 1.0)
    east, ne, se = _slot(grid, (1, 0)), _slot(grid, (1, -1)), _slot(grid, (1, 1))
    colony.log_eta[:] = -np.inf
    colony.log_eta[s, east], colony.log_eta[s, ne] = math.log(eta_a), math.log(eta_b)
    colony.log_eta[mid, east] = colony.log_eta[top, se] = 0.0
    colony.tau[s, east], colony.tau[s, ne] = tau_a, tau_b
    return colony, (s, mid, g), (s, top, g)


@pytest.mark.parametrize(("q0", "scale"), [(0.0, 1.0), (0.6, 1.0), (0.0, 1e-200)])
def test_transition_rule_frequencies(q0, scale):
    """P(A) = q0·[A is the arg-max] + (1 − q0)·w_A/(w_A + w_B), w = τ^α η^β (4000 ants, 4.5 σ);
    also with both η scaled by 1e-200 (w ~ 1e-400, below the smallest double: the roulette
    must work relative to the largest weight).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    alpha, beta = 1.5, 2.0
    colony, route_a, route_b = _two_routes(2.0, 1.0, 0.5 * scale, 1.0 * scale)
    w_a, w_b = 2.0**alpha * 0.5**beta, 1.0
    p_a = (1 - q0) * w_a / (w_a + w_b)  # B has the larger weight: the arg-max is B
    best = colony.walk(4000, alpha, beta, q0, np.random.default_rng(7))
    lens, lengths = colony.lens[:4000], colony.lengths[:4000]
    assert (lens == 3).all()
    took_a = np.isclose(lengths, 2.0)
    assert (took_a | np.isclose(lengths, 2 * math.sqrt(2))).all()
    assert abs(took_a.mean() - p_a) < 4.5 * math.sqrt(p_a * (1 - p_a) / 4000)
    assert lengths[best] == 2.0 and colony.best_length == 2.0 and colony.walks == 4000
    assert colony.best_path.tolist() == list(route_a)
    assert np.array_equal(colony.paths[~took_a, :3], np.tile(route_b, ((~took_a).sum(), 1)))


def test_greedy_walk_backtracks_out_of_a_dead_end():
    """q0 = 1 (arg-max) on a 1 x 5 corridor with the pheromone pointing west, away from the
    goal: the ant runs into the dead end x = 0, steps back to the start and walks east.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((1, 5), dtype=bool))
    colony = Colony(grid, 2, 4, "local", 0.1, 3, 1.0)
    colony.tau[:, _slot(grid, (-1, 0))] = 5.0
    assert colony.best_or_empty().size == 0
    best = colony.walk(3, 1.0, 1.0, 1.0, np.random.default_rng(0))
    assert best == 0 and colony.stamp == 3
    for a in range(3):
        path, dirs, length = colony.ant(a)
        assert path.tolist() == [2, 3, 4] and length == 2.0
        assert dirs[:2].tolist() == [_slot(grid, (1, 0))] * 2
    assert colony.read_cells()["walk"].tolist() == [True, True, True, True, False]
    colony.record()
    assert colony.trace == [(3, 2.0)]


def test_walks_to_an_unreachable_goal_fail_and_search_the_whole_component():
    """Written against a mutation-run survivor of planners/antwalk.py."""
    from dmeda_ctrl.planners.antwalk import Colony

    blocked = np.zeros((3, 5), dtype=bool)
    blocked[:, 3] = True  # the goal column x = 4 is cut off
    grid = grid_map(blocked)
    colony = Colony(grid, grid.index((0, 1)), grid.index((4, 1)), "goal", 0.1, 5, 1.0)
    assert colony.walk(5, 1.0, 2.0, 0.0, np.random.default_rng(1)) == -1
    assert (colony.lens[:5] == 0).all() and np.isinf(colony.lengths[:5]).all()
    assert colony.best_or_empty().size == 0 and colony.walks == 5 and colony.stamp == 5
    reached = colony.read_cells()["walk"].reshape(3, 5)
    assert reached[:, :3].all() and not reached[:, 3:].any()


def test_deposit_many_by_hand():
    """Ant System: τ ← (1−ρ)τ, + amounts[a] on each edge of every successful ant (lens > 0),
    floor at tau_floor — every entry of a 4 x 3 table by hand (exact up to 1e-15).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import deposit_many

    tau = np.array([[1.0, 0.5, 0.02], [2.0, 1.0, 1.0], [0.04, 1.0, 3.0], [1.0, 1.0, 1.0]])
    paths = np.array([[0, 1, 2, 0], [2, 3, 0, 0], [1, 0, 0, 0]], dtype=np.int32)
    dirs = np.array([[1, 2, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0]], dtype=np.int8)
    lens = np.array([3, 2, 0], dtype=np.int64)  # ant 2 failed: no deposit
    amounts = np.array([0.5, 0.25, 9.0])
    want = tau * 0.8
    want[0, 1] += 0.5
    want[1, 2] += 0.5
    want[2, 0] += 0.25
    want = np.maximum(want, 0.05)
    deposit_many(tau, 0.2, paths, dirs, lens, amounts, 0.05)
    np.testing.assert_allclose(tau, want, rtol=0, atol=1e-15)
    assert tau[0, 2] == 0.05 and tau[2, 0] == pytest.approx(0.04 * 0.8 + 0.25, abs=1e-15)


def test_failed_walks_overwrite_the_buffers_of_earlier_successes():
    """A colony that walked successfully, then with every move into the goal removed: the
    second call's ants all fail, with lens 0 and length inf in every slot (no stale values),
    and the global best stays the first call's.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((3, 4), dtype=bool))
    goal = grid.index((3, 2))
    colony = Colony(grid, 0, goal, "goal", 0.1, 6, 1.0)
    assert colony.walk(6, 1.0, 2.0, 0.0, np.random.default_rng(0)) >= 0
    assert (colony.lens[:6] >= 4).all() and np.isfinite(colony.lengths[:6]).all()
    first = colony.best_length
    colony.log_eta[grid.neighbours == goal] = -np.inf
    assert colony.walk(6, 1.0, 2.0, 0.0, np.random.default_rng(1)) == -1
    assert (colony.lens[:6] == 0).all() and np.isinf(colony.lengths[:6]).all()
    assert colony.best_length == first and colony.stamp == 12


def test_an_equally_long_walk_does_not_replace_the_global_best():
    """Routes A = east, south-east and B = south-east, east (both 1 + √2, the same double)
    on a 3 x 2 grid, forced one after the other by greedy walks (q0 = 1): the global best
    stays A, and a longer route C (3) does not replace it either.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((2, 3), dtype=bool))
    s, a_mid, b_mid, g = (grid.index(c) for c in ((0, 0), (1, 0), (1, 1), (2, 1)))
    east, se = _slot(grid, (1, 0)), _slot(grid, (1, 1))
    colony = Colony(grid, s, g, "local", 0.1, 2, 1.0)
    colony.log_eta[:] = -np.inf
    colony.log_eta[s, [east, se]] = colony.log_eta[a_mid, se] = colony.log_eta[b_mid, east] = 0.0
    colony.tau[s, east] = 2.0  # A first
    colony.walk(2, 1.0, 1.0, 1.0, np.random.default_rng(0))
    assert colony.best_path.tolist() == [s, a_mid, g] and colony.best_length == 1.0 + math.sqrt(2)
    colony.tau[s, east], colony.tau[s, se] = 1.0, 2.0  # now B
    colony.walk(2, 1.0, 1.0, 1.0, np.random.default_rng(0))
    assert colony.ant(0)[0].tolist() == [s, b_mid, g] and colony.ant(0)[2] == colony.best_length
    assert colony.best_path.tolist() == [s, a_mid, g] and colony.best_dirs[:2].tolist() == [east, se]
    colony.log_eta[s, _slot(grid, (1, 0))] = -np.inf
    colony.log_eta[s, _slot(grid, (1, 1))] = -np.inf
    colony.log_eta[s, _slot(grid, (0, 1))] = colony.log_eta[grid.index((0, 1)), east] = 0.0
    colony.log_eta[grid.index((1, 1)), east] = 0.0  # C = south, east, east: 3 > 1 + √2
    colony.walk(1, 1.0, 1.0, 1.0, np.random.default_rng(0))
    assert colony.ant(0)[2] == 3.0 and colony.best_length == 1.0 + math.sqrt(2)


# ------------------------------------------------------------------ Colony.improve (local search)
def _set_ant(colony, a, cells):
    """Write a path given as (x, y) cells into ant *a*'s buffers; its length by coordinates."""
    grid = colony.grid
    idx = [grid.index(c) for c in cells]
    steps = [_slot(grid, tuple(np.subtract(q, p))) for p, q in zip(cells, cells[1:])]
    colony.paths[a, : len(idx)] = idx
    colony.dirs[a, : len(steps)] = steps
    colony.lens[a] = len(idx)
    colony.lengths[a] = sum(math.dist(p, q) for p, q in zip(cells, cells[1:]))
    return idx, steps


@pytest.mark.parametrize("mode", ["window", "shortcut"])
def test_improve_straightens_a_zigzag_and_keeps_optimal_paths(mode):
    """Open 6 x 5 grid: a right/down zigzag from (0, 0) to (k, k) becomes the diagonal, the
    unique shortest path (length k√2, 1e-12; for k = 1 the gain 2 − √2 is below 1), written
    into the ant's buffers with its direction slots, and offered as the global best.  Two
    equally long paths to (2, 1) are optimal: kept as they are (same buffers, same length).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((5, 6), dtype=bool))
    colony = Colony(grid, 0, grid.index((3, 3)), "local", 0.1, 4, 1.0, local_search=mode)
    diag = _slot(grid, (1, 1))
    for k in (3, 1):  # the second is shorter: it replaces the global best
        zigzag = [(0, 0)] + [c for i in range(k) for c in ((i + 1, i), (i + 1, i + 1))]
        _set_ant(colony, 0, zigzag)
        assert colony.lengths[0] == 2 * k
        new = colony.improve(0)
        path, dirs, length = colony.ant(0)
        assert new == length and abs(new - k * math.sqrt(2)) < 1e-12
        assert path.tolist() == [grid.index((i, i)) for i in range(k + 1)]
        assert dirs[:k].tolist() == [diag] * k and colony.lens[0] == k + 1
        assert colony.best_length == new and colony.best_path.tolist() == path.tolist()
        assert colony.best_dirs[:k].tolist() == [diag] * k
    for cells in ([(0, 0), (1, 0), (2, 1)], [(0, 0), (1, 1), (2, 1)]):
        idx, steps = _set_ant(colony, 1, cells)
        before = colony.dirs[1].copy()
        assert colony.improve(1) == 1.0 + math.sqrt(2)
        assert colony.ant(1)[0].tolist() == idx and np.array_equal(colony.dirs[1], before)
        assert colony.lengths[1] == 1.0 + math.sqrt(2)
    assert colony.best_length == math.sqrt(2)  # the optimal paths of length 1 + √2 did not replace it


def test_window_search_results_are_cached_per_path_and_none_leaves_the_ant():
    """The same path improved twice runs the window search once (one cache hit), with the
    same result; ``local_search="none"`` returns the length and leaves the buffers alone.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony
    from dmeda_ctrl.planners.localsearch import LocalSearch

    grid = grid_map(np.zeros((5, 6), dtype=bool))
    colony = Colony(grid, 0, grid.index((2, 2)), "local", 0.1, 3, 1.0, local_search="window")
    defaults = LocalSearch(grid)
    assert (colony.ls.window, colony.ls.radius, colony.ls.max_passes) == (
        defaults.window,
        defaults.radius,
        defaults.max_passes,
    )
    zigzag = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)]
    for a in (0, 1):
        _set_ant(colony, a, zigzag)
    assert colony.improve(0) == colony.improve(1) == 2 * math.sqrt(2) and colony.ls_cache_hits == 1
    assert (
        colony.ant(0)[0].tolist() == colony.ant(1)[0].tolist() == [0, grid.index((1, 1)), grid.index((2, 2))]
    )
    _set_ant(colony, 2, zigzag)
    assert colony.improve(2) == 2 * math.sqrt(2) and colony.ls_cache_hits == 2
    plain = Colony(grid, 0, grid.index((2, 2)), "local", 0.1, 1, 1.0)
    idx, _ = _set_ant(plain, 0, zigzag)
    assert plain.ls is None and plain.improve(0) == 4.0 and plain.ant(0)[0].tolist() == idx
    assert plain.best_or_empty().size == 0 and not plain.read_cells()["local_search"].any()


def test_warm_start_pheromone_is_copied_and_unreachable_is_known_only_to_the_oracle():
    """A warm-start table is copied (the caller's array survives an MMAS update unchanged);
    ``unreachable`` is True only for the oracle with an infinite cost-to-go at the start.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((1, 3), dtype=bool))
    warm = np.full(grid.neighbours.shape, 0.7)
    colony = Colony(grid, 0, 2, "goal", 0.1, 1, 5.0, pheromone=warm)
    assert colony.tau is not warm and np.array_equal(colony.tau, warm)
    colony.walk(1, 1.0, 1.0, 0.0, np.random.default_rng(0))
    path, dirs, length = colony.ant(0)
    colony.mmas_update(path, dirs, length, rho=0.5, q=1.0, ratio=10.0)
    assert (warm == 0.7).all() and not np.array_equal(colony.tau, warm)
    assert not colony.unreachable and not Colony(grid, 0, 2, "field", 0.1, 1, 1.0).unreachable
    blocked = np.zeros((1, 3), dtype=bool)
    blocked[0, 1] = True
    cut = grid_map(blocked)
    assert Colony(cut, 0, 2, "cost-to-go", 0.1, 1, 1.0).unreachable
    assert not Colony(cut, 0, 2, "goal", 0.1, 1, 1.0).unreachable  # geometric: not known before walking


def test_read_cells_reports_the_window_searchs_reads():
    """Written against a mutation-run survivor of planners/antwalk.py."""
    from dmeda_ctrl.planners.antwalk import Colony

    grid = grid_map(np.zeros((5, 6), dtype=bool))
    colony = Colony(grid, 0, grid.index((2, 2)), "local", 0.1, 1, 1.0, local_search="window")
    assert not colony.read_cells()["local_search"].any()
    _set_ant(colony, 0, [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2)])
    colony.improve(0)
    reads = colony.read_cells()
    assert reads["local_search"].dtype == bool and reads["local_search"].any()
    assert np.array_equal(reads["local_search"], colony.ls.reads.astype(bool))
    assert not reads["walk"].any() and not reads["heuristic"].any()


# --- rest of walk_ants (mutants #132-176) ---
def test_at_beta_zero_the_transition_rule_ignores_eta_but_a_zero_eta_stays_no_move():
    """β = 0: w = τ^α, so P(A) = τ_A^α/(τ_A^α + τ_B^α) whatever η_A, η_B (4000 ants, 4.5 σ);
    every other move of the two-route grid has η = 0 (log η = −inf), and 0·(−inf) must not
    open it: every ant takes A or B, three cells each.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    alpha = 1.5
    colony, route_a, route_b = _two_routes(2.0, 1.0, 1e-3, 1.0)  # η would favour B 1000 : 1
    p_a = 2.0**alpha / (2.0**alpha + 1.0)
    best = colony.walk(4000, alpha, 0.0, 0.0, np.random.default_rng(3))
    lens, lengths = colony.lens[:4000], colony.lengths[:4000]
    assert (lens == 3).all()
    took_a = np.isclose(lengths, 2.0, rtol=0, atol=1e-12)
    assert (took_a | np.isclose(lengths, 2 * math.sqrt(2), rtol=0, atol=1e-12)).all()
    assert abs(took_a.mean() - p_a) < 4.5 * math.sqrt(p_a * (1 - p_a) / 4000)
    assert np.array_equal(colony.paths[took_a, :3], np.tile(route_a, (took_a.sum(), 1)))
    assert np.array_equal(colony.paths[~took_a, :3], np.tile(route_b, ((~took_a).sum(), 1)))
    assert lengths[best] == 2.0 and colony.best_path.tolist() == list(route_a)


# -- Pheromone updates, exact values ---------------------------------------------------------------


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
