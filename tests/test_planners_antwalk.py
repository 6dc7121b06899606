"""Ant walks (``planners/antwalk.py``): exact values on tiny grids, found by mutation testing.

The heuristic tables are recomputed here from the cell coordinates (geometric modes) and
from an independent Dijkstra (the oracle), cell by cell and direction by direction.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from dmeda_ctrl.planners.antwalk import Colony, evaporate_deposit, heuristic_log_eta
from dmeda_ctrl.planners.grid import grid_map, octile_distance


def _cells(shape):
    """(linear index, cell in (x, y[, z]) order) for a blocked array of *shape* ((H, W) or (D, H, W))."""
    ranges = [range(n) for n in shape[::-1]]  # x fastest
    for i, rev in enumerate(itertools.product(*ranges[::-1])):
        yield i, tuple(rev[::-1])


def _geometric(shape, goal_cell, mode, eps):
    dims = shape[::-1]  # (W, H[, D])
    dirs = list(itertools.product((-1, 0, 1), repeat=len(dims)))
    dirs = [d[::-1] for d in dirs if any(d)]
    out = np.empty((math.prod(shape), len(dirs)))
    for i, c in _cells(shape):
        hi = octile_distance(c, goal_cell)
        for k, d in enumerate(dirs):
            j = tuple(a + b for a, b in zip(c, d))
            if any(not 0 <= a < n for a, n in zip(j, dims)):
                out[i, k] = -np.inf
                continue
            step, hj = math.sqrt(sum(a * a for a in d)), octile_distance(j, goal_cell)
            out[i, k] = -math.log(
                {"local": step, "goal": step + hj, "detour": max(step + hj - hi, 0.0) + eps}[mode]
            )
    return out


@pytest.mark.parametrize("shape", [(3, 4), (2, 3, 4)])
@pytest.mark.parametrize("mode", ["local", "goal", "detour"])
def test_geometric_heuristics_by_hand(shape, mode):
    """Every entry of the geometric tables on a W != H (!= D) grid, obstacles ignored (1e-12).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    blocked = np.zeros(shape, dtype=bool)
    blocked.flat[5] = True  # not read by the geometric heuristics
    grid = grid_map(blocked)
    goal_cell = (1, 2) if len(shape) == 2 else (1, 2, 1)
    goal = grid.index(goal_cell)
    assert np.array_equal(np.asarray(grid.dirs), np.array(list(_dirs(len(shape)))))
    log_eta, field, reads = heuristic_log_eta(grid, goal, mode, epsilon=0.25)
    want = _geometric(shape, goal_cell, mode, 0.25)
    assert field is None and reads.shape == (grid.n_cells,) and not reads.any()
    assert np.array_equal(np.isinf(log_eta), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(log_eta[finite], want[finite], rtol=0, atol=1e-12)


def _dirs(ndim):
    for d in itertools.product((-1, 0, 1), repeat=ndim):
        if any(d):
            yield d[::-1]


def _dijkstra(grid, goal):
    """Independent cost-to-go: Dijkstra over the neighbour table (moves are symmetric)."""
    dist = np.full(grid.n_cells, np.inf)
    dist[goal] = 0.0
    todo = [(0.0, goal)]
    while todo:
        d, i = heapq.heappop(todo)
        if d > dist[i]:
            continue
        for k, j in enumerate(grid.neighbours[i]):
            if j >= 0 and d + grid.step_cost[k] < dist[j]:
                dist[j] = d + grid.step_cost[k]
                heapq.heappush(todo, (dist[j], int(j)))
    return dist


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4)])
def test_oracle_detour_heuristic_by_hand(shape):
    """cost-to-go oracle: log 1/(max(d + h_j - h_i, 0) + eps) with h from Dijkstra; -inf on
    blocked moves and on cells that cannot reach the goal; reads = the reachable cells.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    blocked = np.zeros(shape, dtype=bool)
    if len(shape) == 2:
        blocked[1, :] = True
        blocked[1, 3] = False  # a gap: detours around the wall
        blocked[2, 0:2] = True  # walls off the corner cell (x=0, y=3)
        blocked[3, 1] = True
        goal = grid_map(blocked).index((4, 0))
    else:
        blocked[:, 1, 0:3] = True  # a wall with a gap at x = 3
        goal = grid_map(blocked).index((0, 0, 1))
    grid = grid_map(blocked)
    log_eta, field, reads = heuristic_log_eta(grid, goal, "field", epsilon=0.3)
    h = _dijkstra(grid, goal)
    np.testing.assert_allclose(field, h, rtol=0, atol=1e-12)
    assert np.array_equal(reads, np.isfinite(h))
    if len(shape) == 2:
        assert np.isinf(h[grid.index((0, 3))]) and np.isfinite(h).sum() < grid.n_cells - 1
    want = np.full(grid.neighbours.shape, -np.inf)
    for i, k in np.ndindex(*want.shape):
        j = grid.neighbours[i, k]
        if j >= 0 and np.isfinite(h[i]) and np.isfinite(h[j]):
            want[i, k] = -math.log(max(grid.step_cost[k] + h[j] - h[i], 0.0) + 0.3)
    assert np.array_equal(np.isinf(log_eta), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(log_eta[finite], want[finite], rtol=0, atol=1e-12)
    assert (log_eta[finite] <= -math.log(0.3) + 1e-12).all()
    assert np.isclose(log_eta[finite].max(), -math.log(0.3))  # steps that lose no ground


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


# ------------------------------------------------------- walks against a pure-Python replica
def _replica(nbr, cost, tau, log_eta, alpha, beta, q0, start, goal, n_ants, seed):
    """The documented walk, written independently in plain Python: tabu set, step back at a
    dead end (the dead end stays tabu), arg-max (first slot) with probability q0, else the
    roulette over exp(e − e_max) in slot order.  numba's ``np.random`` after ``seed(s)`` draws
    the same doubles as ``numpy.random.RandomState(s)`` (checked in the test)."""
    rs = np.random.RandomState(seed)
    walks, seen = [], set()
    for _ in range(n_ants):
        stack, steps, tabu = [start], [], {start}
        while stack and stack[-1] != goal:
            cur = stack[-1]
            seen.add(cur)
            options = [
                (k, alpha * math.log(tau[cur, k]) + beta * log_eta[cur, k])
                for k in range(nbr.shape[1])
                if nbr[cur, k] >= 0 and int(nbr[cur, k]) not in tabu and log_eta[cur, k] > -np.inf
            ]
            if not options:
                stack.pop()
                if steps:
                    steps.pop()
                continue
            emax = max(e for _, e in options)
            best = next(k for k, e in options if e == emax)
            if q0 > 0.0 and rs.random_sample() < q0:
                choice = best
            else:
                weights = [(k, math.exp(e - emax)) for k, e in options]
                r, acc, choice = rs.random_sample() * sum(w for _, w in weights), 0.0, best
                for k, w in weights:
                    acc += w
                    if r < acc:
                        choice = k
                        break
            nxt = int(nbr[cur, choice])
            stack.append(nxt)
            steps.append(choice)
            tabu.add(nxt)
        if stack:
            walks.append((stack, steps, sum(float(cost[k]) for k in steps)))
        else:
            walks.append(([], [], math.inf))
    return walks, seen


def _maze(shape, seed, fill):
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < fill
    blocked.flat[0] = blocked.flat[-1] = False
    return grid_map(blocked)


@pytest.mark.parametrize(("shape", "maze", "q0"), [((9, 11), 4, 0.0), ((9, 11), 4, 0.5), ((3, 4, 5), 0, 0.3)])
def test_walks_equal_a_pure_python_replica_draw_for_draw(shape, maze, q0):
    """Three successive calls of 40 ants on a random maze (dead ends, backtracking, every
    2-D direction slot used), random pheromone, goal heuristic, start at the far corner from the
    goal: every path, direction slot, length (exact), the cells read, the stamps and the
    global best equal the replica's.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = _maze(shape, maze, 0.3 if len(shape) == 2 else 0.25)  # seeds with the goal reachable
    start, goal = grid.n_cells - 1, 0
    colony = Colony(grid, start, goal, "goal", 0.1, 40, 1.0)
    colony.tau[:] = np.random.default_rng(5).uniform(0.2, 3.0, colony.tau.shape)
    alpha, beta, seen, lengths, best_walk = 1.3, 2.2, set(), [], ([], [], math.inf)
    for call in range(3):
        rng_seed = 100 + call
        seed = int(np.random.default_rng(rng_seed).integers(0, 2**31 - 1))
        want, want_seen = _replica(
            grid.neighbours,
            grid.step_cost,
            colony.tau,
            colony.log_eta,
            alpha,
            beta,
            q0,
            start,
            goal,
            40,
            seed,
        )
        best = colony.walk(40, alpha, beta, q0, np.random.default_rng(rng_seed))
        seen |= want_seen
        assert colony.stamp == 40 * (call + 1) and colony.walks == 40 * (call + 1)
        for a, (path, steps, length) in enumerate(want):
            got_path, got_dirs, got_length = colony.ant(a)
            assert got_path.tolist() == path and got_dirs[: len(steps)].tolist() == steps
            assert got_length == length
        lengths += [length for _, _, length in want]
        top = want[int(np.argmin([length for _, _, length in want]))]  # the iteration best
        if top[2] < best_walk[2] - 1e-12:  # replaces the global best only if shorter
            best_walk = top
        assert best == int(np.argmin([length for _, _, length in want]))
        assert colony.best_length == min(lengths) == best_walk[2]
        assert colony.best_path.tolist() == best_walk[0] and colony.best_dirs[:-1].tolist() == best_walk[1]
        assert np.flatnonzero(colony.seen).tolist() == sorted(seen) and colony.seen.max() == 1
    used = {k for _, steps, _ in want for k in steps}
    assert np.isfinite(lengths).all()
    if len(shape) == 2:  # slot 0 among them: an arg-max "best = 0" is no dead end
        assert used == set(range(8))


def test_numba_draws_equal_random_state():
    """The replica's premise: after ``np.random.seed(s)`` numba draws RandomState(s)'s doubles.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from numba import njit

    @njit
    def draws(seed, n):
        np.random.seed(seed)
        out = np.empty(n)
        for i in range(n):
            out[i] = np.random.random()
        return out

    for seed in (0, 7, 2**31 - 2):
        assert np.array_equal(draws(seed, 200), np.random.RandomState(seed).random_sample(200))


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


# --- heuristic kernels (mutants #0-86) ---
def _impossible_geometric(grid):
    """Moves that leave the box, from the cell coordinates (the obstacles are not read)."""
    dims = np.array(grid.shape[::-1])  # (W, H[, D])
    want = np.zeros(grid.neighbours.shape, dtype=bool)
    for i, c in _cells(grid.shape):
        for k, d in enumerate(np.asarray(grid.dirs)):
            j = np.array(c) + d
            want[i, k] = bool(((j < 0) | (j >= dims)).any())
    return want


@pytest.mark.parametrize("shape", [(4, 5), (2, 3, 4)])
@pytest.mark.parametrize("mode", ["local", "goal", "detour", "cost-to-go"])
def test_impossible_moves_are_minus_infinity_and_nothing_else_is_infinite_or_nan(shape, mode):
    """An impossible move has log η = -inf exactly (η = 0: the roulette never takes it), never
    +inf or NaN; every other entry is finite.  Geometric: off-map moves; oracle: blocked moves
    and moves from or into cells that cannot reach the goal (independent Dijkstra).

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    blocked = np.zeros(shape, dtype=bool)
    blocked.flat[[3, 7, 8]] = True
    grid = grid_map(blocked)
    goal = grid.n_cells - 1
    log_eta = heuristic_log_eta(grid, goal, mode, epsilon=0.2)[0]
    if mode == "cost-to-go":
        h = _dijkstra(grid, goal)
        assert np.isinf(h).sum() >= 3  # the blocked cells at least
        nbr = grid.neighbours
        impossible = (nbr < 0) | ~np.isfinite(h)[:, None] | ~np.isfinite(h[np.maximum(nbr, 0)])
    else:
        impossible = _impossible_geometric(grid)
    assert impossible.any() and not impossible.all()
    assert np.array_equal(log_eta == -np.inf, impossible)
    assert np.isfinite(log_eta[~impossible]).all()


@pytest.mark.parametrize("shape", [(40, 50), (8, 9, 10)])
def test_oracle_clamps_the_rounding_of_negative_detours(shape):
    """On open maps the float cost-to-go rounds some detours d + h_j - h_i to about -1e-14
    (equal-length routes summed in another order).  The documented max(., 0) clamp makes
    log η <= -log eps hold exactly (no tolerance), with equality on those steps; every entry
    matches an independent Dijkstra to 1e-12.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    grid = grid_map(np.zeros(shape, dtype=bool))
    eps = 0.3
    log_eta, field, _ = heuristic_log_eta(grid, 0, "field", epsilon=eps)
    nbr = grid.neighbours
    i, k = np.nonzero(nbr >= 0)
    j = nbr[i, k]
    detour = grid.step_cost[k] + field[j] - field[i]
    assert (detour < 0).any() and detour.min() > -1e-12  # the premise: rounding, not a bug
    assert (log_eta[i, k] <= -math.log(eps)).all()
    assert (log_eta[i, k][detour <= 0] == -math.log(eps)).all()
    h = _dijkstra(grid, 0)
    want = [-math.log(max(grid.step_cost[b] + h[c] - h[a], 0.0) + eps) for a, b, c in zip(i, k, j)]
    np.testing.assert_allclose(log_eta[i, k], want, rtol=0, atol=1e-12)
    assert (log_eta[nbr < 0] == -np.inf).all()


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


@pytest.mark.parametrize(("beta", "q0"), [(0.0, 0.0), (0.0, 0.4), (2.2, 0.0)])
def test_walks_with_zero_eta_moves_equal_the_replica_also_at_beta_zero(beta, q0):
    """A random 12 % of the moves get η = 0 (log η = −inf) on a 9 x 11 maze: the walks, with
    β = 0 as well (where 0·(−inf) is NaN), equal the replica's draw for draw (which never forms
    β·log η for such a move), no ant steps along an η = 0 move, and most ants arrive.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.antwalk import Colony

    grid = _maze((9, 11), 4, 0.3)
    start, goal = grid.n_cells - 1, 0
    colony = Colony(grid, start, goal, "goal", 0.1, 40, 1.0)
    gen = np.random.default_rng(11)
    colony.tau[:] = gen.uniform(0.2, 3.0, colony.tau.shape)
    zero = gen.random(colony.log_eta.shape) < 0.12
    colony.log_eta[zero] = -np.inf
    for rng_seed in (200, 201):
        seed = int(np.random.default_rng(rng_seed).integers(0, 2**31 - 1))
        want, _ = _replica(
            grid.neighbours, grid.step_cost, colony.tau, colony.log_eta, 1.3, beta, q0, start, goal, 40, seed
        )
        colony.walk(40, 1.3, beta, q0, np.random.default_rng(rng_seed))
        arrived = 0
        for a, (path, steps, length) in enumerate(want):
            got_path, got_dirs, got_length = colony.ant(a)
            assert got_path.tolist() == path and got_dirs[: len(steps)].tolist() == steps
            assert got_length == length
            assert not zero[path[:-1], steps].any()
            arrived += bool(path)
        assert arrived >= 30


# --- Colony.improve's guard (if cells is None) ---
def test_a_shortcut_of_any_legal_walk_rasterises():
    """The invariant behind ``Colony.improve``'s guard ``if cells is None: return length``:
    the shortcut of a legal cell path keeps only waypoints it saw by line of sight, so the
    segments always rasterise.  Random legal walks (what an ant leaves, loops included) on
    random 2-D and 3-D maps, three look-aheads: never None, and the result is a legal path
    between the same ends.

    Written against a mutation-run survivor of planners/antwalk.py.
    """
    from dmeda_ctrl.planners.postprocess import rasterize, shortcut

    rng = np.random.default_rng(5)
    checked = 0
    for trial in range(90):
        shape = (
            (int(rng.integers(3, 8)),) * 3
            if trial % 3 == 0
            else tuple(int(v) for v in rng.integers(5, 30, 2))
        )
        grid = grid_map(rng.random(shape) < rng.uniform(0.05, 0.4))
        free = np.flatnonzero(~grid.blocked.reshape(-1))
        if free.size < 2:
            continue
        for _ in range(5):
            path = [int(rng.choice(free))]
            for _ in range(int(rng.integers(2, 80))):
                nb = grid.neighbours[path[-1]]
                nb = nb[nb >= 0]
                if nb.size == 0:
                    break
                path.append(int(rng.choice(nb)))
            if len(path) < 2:
                continue
            for lookahead in (1, 3, 12):
                cells = rasterize(grid, shortcut(grid, np.array(path), lookahead))
                assert cells is not None
                assert cells[0] == path[0] and cells[-1] == path[-1]
                steps = [set(grid.neighbours[a][grid.neighbours[a] >= 0].tolist()) for a in cells[:-1]]
                assert all(b in s for b, s in zip(cells[1:], steps))
                checked += 1
    assert checked > 1000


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
