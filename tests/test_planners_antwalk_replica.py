"""Ant walks (``planners/antwalk.py``, ``Colony.walk``) against a pure-Python replica, draw for draw.

The documented walk (tabu set, step back at a dead end, arg-max with probability q0, else the
roulette) is written out here independently; on random 2-D and 3-D mazes every path,
direction slot, length, the cells read and the global best must equal the numba kernel's,
also with moves of η = 0 and at β = 0.  The replica's premise (numba's ``np.random`` after
``seed(s)`` draws ``RandomState(s)``'s doubles) is checked too.  Found by mutation testing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dmeda_ctrl.planners.grid import grid_map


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
