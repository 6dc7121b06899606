"""Compiled ant walks and pheromone updates shared by MMAS, DE-MMACO and IACO.

Model
-----
* **Pheromone lives on directed edges**, stored as a dense ``(n_cells, K)`` array indexed
  like :attr:`GridMap.neighbours` (cell, direction slot).  Slots do not depend on the
  obstacles, so a pheromone array stays meaningful when obstacles move (warm starts).
* **Transition rule**: from cell i the ant picks an unvisited neighbour j with probability
  ∝ τ_ij^α η_ij^β; with probability q0 it takes the arg-max instead (the ACS
  pseudo-random-proportional rule; q0 = 0 is the plain rule of the paper).
* **Tabu list + backtracking**: cells an ant has entered are never entered again; at a
  dead end (no unvisited neighbour) the ant steps back along its own path, keeping the
  dead end tabu.  The walk is therefore a randomised depth-first search: it terminates,
  returns a simple path (no loops), and fails only if the goal is unreachable.
  (DESIGN.md §10: without dead-end handling all ants fail on 25 % random grids.)
* **Heuristics η** (DESIGN.md §6, §10), see :func:`heuristic_log_eta`:
  ``local`` η = 1/d_ij (the paper's); ``goal`` η = 1/(d_ij + h_j) with the octile
  distance h; ``field`` η = 1/(d_ij + h_j − h_i + ε) with the exact cost-to-go h from one
  backward Dijkstra — the *detour* of the step, 0 on optimal steps.
* **Determinism**: the Python layer draws one 32-bit seed per kernel call from the run's
  ``numpy.random.Generator``; the kernel seeds numba's own generator with it, so a seed
  gives the same walks on every run (single-threaded kernels).
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import njit
from .astar import cost_to_go, octile_field
from .grid import GridMap

__all__ = ["heuristic_log_eta", "Colony", "walk_ants", "evaporate_deposit", "deposit_many"]


@njit(cache=True)
def _log_eta_kernel(nbr, cost, h, mode, epsilon, out):
    """mode 0: log 1/d; 1: log 1/(d + h_j); 2: log 1/(max(d + h_j - h_i, 0) + eps); -inf if impossible."""
    n, n_dirs = nbr.shape
    for i in range(n):
        for k in range(n_dirs):
            j = nbr[i, k]
            if j < 0:
                out[i, k] = -np.inf
            elif mode == 0:
                out[i, k] = -math.log(cost[k])
            elif mode == 1:
                out[i, k] = -math.log(cost[k] + h[j])
            else:
                if h[j] == np.inf or h[i] == np.inf:
                    out[i, k] = -np.inf
                else:
                    detour = cost[k] + h[j] - h[i]
                    if detour < 0.0:
                        detour = 0.0
                    out[i, k] = -math.log(detour + epsilon)


def heuristic_log_eta(
    grid: GridMap, goal: int, heuristic: str, epsilon: float = 0.1
) -> tuple[np.ndarray, np.ndarray | None]:
    """log η for every (cell, direction) and the cost-to-go used (``field`` only).

    Entries of impossible moves (and, for ``field``, moves into cells that cannot reach the
    goal) are ``-inf`` so the ants never take them.
    """
    field = None
    if heuristic == "local":
        mode, h = 0, np.zeros(1)
    elif heuristic == "goal":
        mode, h = 1, octile_field(grid, goal)
    elif heuristic == "field":
        field = cost_to_go(grid, goal)
        mode, h = 2, field
    else:  # validated by the options; keep the error explicit
        raise ValueError(f"unknown heuristic {heuristic!r}")
    out = np.empty(grid.neighbours.shape)
    _log_eta_kernel(grid.neighbours, grid.step_cost, h, mode, float(epsilon), out)
    return out, field


@njit(cache=True)
def walk_ants(
    nbr,
    cost,
    tau,
    log_eta,
    alpha,
    beta,
    q0,
    start,
    goal,
    n_ants,
    seed,
    paths,
    dirs,
    lens,
    lengths,
    visited,
    stamp,
):
    """Run *n_ants* walks start→goal; path a is ``paths[a, :lens[a]]`` (lens 0 = failed).

    ``dirs[a, s]`` is the direction slot of step s; ``lengths[a]`` the raw length.
    ``visited`` is a stamp array (entries < stamp count as unvisited); returns the next stamp.
    """
    np.random.seed(seed)
    n_dirs = nbr.shape[1]
    expo = np.empty(n_dirs)
    for a in range(n_ants):
        stamp += 1
        top = 0
        paths[a, 0] = start
        visited[start] = stamp
        cur = start
        ok = True
        while cur != goal:
            emax = -np.inf
            best = -1
            for k in range(n_dirs):
                nb = nbr[cur, k]
                e = -np.inf
                if nb >= 0 and visited[nb] != stamp:
                    le = log_eta[cur, k]
                    if le > -np.inf:
                        e = alpha * math.log(tau[cur, k]) + beta * le
                expo[k] = e
                if e > emax:
                    emax = e
                    best = k
            if best < 0:  # dead end: step back, keep the cell tabu
                top -= 1
                if top < 0:
                    ok = False
                    break
                cur = paths[a, top]
                continue
            if q0 > 0.0 and np.random.random() < q0:
                choice = best
            else:
                total = 0.0
                for k in range(n_dirs):
                    if expo[k] > -np.inf:
                        expo[k] = math.exp(expo[k] - emax)
                        total += expo[k]
                    else:
                        expo[k] = 0.0
                r = np.random.random() * total
                choice = best
                acc = 0.0
                for k in range(n_dirs):
                    if expo[k] > 0.0:
                        acc += expo[k]
                        if r < acc:
                            choice = k
                            break
            nxt = nbr[cur, choice]
            dirs[a, top] = choice
            top += 1
            paths[a, top] = nxt
            visited[nxt] = stamp
            cur = nxt
        if ok:
            lens[a] = top + 1
            total_len = 0.0
            for s in range(top):
                total_len += cost[dirs[a, s]]
            lengths[a] = total_len
        else:
            lens[a] = 0
            lengths[a] = np.inf
    return stamp


@njit(cache=True)
def evaporate_deposit(tau, rho, path, dirs, plen, amount, tau_min, tau_max):
    """τ ← (1−ρ)τ everywhere, + amount on the path's edges, then clamp to [tau_min, tau_max].

    One pass over τ: the deposit is added first, pre-divided by (1−ρ).
    """
    flat = tau.reshape(-1)
    keep = 1.0 - rho
    for s in range(plen - 1):
        tau[path[s], dirs[s]] += amount / keep
    for i in range(flat.shape[0]):
        v = flat[i] * keep
        if v < tau_min:
            v = tau_min
        elif v > tau_max:
            v = tau_max
        flat[i] = v


@njit(cache=True)
def deposit_many(tau, rho, paths, dirs, lens, amounts, tau_floor):
    """Ant-System update: evaporate, every successful ant deposits amounts[a], floor at tau_floor."""
    flat = tau.reshape(-1)
    keep = 1.0 - rho
    for i in range(flat.shape[0]):
        flat[i] *= keep
    for a in range(paths.shape[0]):
        for s in range(lens[a] - 1):
            tau[paths[a, s], dirs[a, s]] += amounts[a]
    for i in range(flat.shape[0]):
        if flat[i] < tau_floor:
            flat[i] = tau_floor


class Colony:
    """Buffers and pheromone of one colony on one problem (reused across iterations).

    Parameters
    ----------
    grid : GridMap
        The map.
    start, goal : int
        Linear indices.
    heuristic : str
        ``local``, ``goal`` or ``field``.
    epsilon : float
        ε of the ``field`` heuristic.
    max_ants : int
        Largest number of ants per call.
    tau0 : float
        Initial pheromone (ignored when *pheromone* is given).
    pheromone : numpy.ndarray, optional
        Warm-start pheromone (copied).
    """

    def __init__(
        self,
        grid: GridMap,
        start: int,
        goal: int,
        heuristic: str,
        epsilon: float,
        max_ants: int,
        tau0: float,
        pheromone: np.ndarray | None = None,
    ) -> None:
        self.grid = grid
        self.start = int(start)
        self.goal = int(goal)
        self.log_eta, self.field = heuristic_log_eta(grid, self.goal, heuristic, epsilon)
        self.tau = (
            np.array(pheromone, dtype=float, copy=True)
            if pheromone is not None
            else np.full(grid.neighbours.shape, float(tau0))
        )
        n = grid.n_cells
        self.paths = np.zeros((max_ants, n), dtype=np.int32)
        self.dirs = np.zeros((max_ants, n), dtype=np.int8)
        self.lens = np.zeros(max_ants, dtype=np.int64)
        self.lengths = np.zeros(max_ants)
        self.visited = np.zeros(n, dtype=np.int64)
        self.stamp = 0
        self.best_path: np.ndarray | None = None
        self.best_dirs: np.ndarray | None = None
        self.best_length = math.inf
        self._lookup: np.ndarray | None = None

    @property
    def unreachable(self) -> bool:
        """Known unreachable before walking (``field`` heuristic: infinite cost-to-go)."""
        return self.field is not None and not math.isfinite(self.field[self.start])

    def walk(self, n_ants: int, alpha: float, beta: float, q0: float, rng: np.random.Generator) -> int:
        """Run *n_ants* ants; returns the index of the iteration-best ant (-1 if all failed).

        Updates the colony's global best.
        """
        seed = int(rng.integers(0, 2**31 - 1))
        self.stamp = walk_ants(
            self.grid.neighbours,
            self.grid.step_cost,
            self.tau,
            self.log_eta,
            float(alpha),
            float(beta),
            float(q0),
            self.start,
            self.goal,
            int(n_ants),
            seed,
            self.paths,
            self.dirs,
            self.lens,
            self.lengths,
            self.visited,
            self.stamp,
        )
        lengths = self.lengths[:n_ants]
        if not np.isfinite(lengths).any():
            return -1
        best = int(np.argmin(lengths))
        if lengths[best] < self.best_length - 1e-12:
            self.best_length = float(lengths[best])
            m = int(self.lens[best])
            self.best_path = self.paths[best, :m].astype(np.int64)
            self.best_dirs = self.dirs[best, :m].copy()
        return best

    def ant(self, a: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Path, direction slots and length of ant *a* of the last walk."""
        m = int(self.lens[a])
        return self.paths[a, :m], self.dirs[a, :m], float(self.lengths[a])

    def improve(self, a: int) -> float:
        """Local search on ant *a*: line-of-sight shortcut, rasterised back to cells, loops removed.

        The ant's buffers (path, directions, length) are replaced when the result is
        shorter, and the global best is updated.  Returns the ant's (new) length.
        """
        from .postprocess import path_length_indices, rasterize, remove_loops, shortcut

        path, _, length = self.ant(a)
        cells = rasterize(self.grid, shortcut(self.grid, path))
        if cells is None:
            return length
        cells = remove_loops(cells)
        new_length = path_length_indices(self.grid, cells)
        if new_length >= length - 1e-12:
            return length
        m = cells.size
        self.paths[a, :m] = cells
        self.dirs[a, : m - 1] = self._directions(cells)
        self.lens[a] = m
        self.lengths[a] = new_length
        if new_length < self.best_length - 1e-12:
            self.best_length = float(new_length)
            self.best_path = cells.astype(np.int64)
            self.best_dirs = self.dirs[a, :m].copy()
        return float(new_length)

    def _directions(self, cells: np.ndarray) -> np.ndarray:
        if self._lookup is None:
            from .postprocess import direction_lookup

            self._lookup = direction_lookup(self.grid)
        coords = np.stack(np.unravel_index(cells, self.grid.shape)[::-1], axis=1)
        steps = np.diff(coords, axis=0) + 1
        codes = (steps * (3 ** np.arange(self.grid.ndim))).sum(axis=1)
        return self._lookup[codes].astype(np.int8)

    def mmas_update(
        self, path: np.ndarray, dirs: np.ndarray, length: float, rho: float, q: float, ratio: float
    ) -> tuple[float, float]:
        """MMAS update with deposit q/length; bounds from the global best. Returns (τ_min, τ_max)."""
        tau_max = q / (rho * self.best_length)
        tau_min = tau_max / ratio
        evaporate_deposit(self.tau, float(rho), path, dirs, int(path.shape[0]), q / length, tau_min, tau_max)
        return tau_min, tau_max
