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
  (Without dead-end handling, a no-revisit walk fails for practically every ant on 25 %
  random grids.)
* **Heuristics η** (:data:`~dmeda_ctrl.planners.base.HEURISTICS`, :ref:`model-planners`),
  see :func:`heuristic_log_eta`: ``detour`` (the default) η = 1/(max(d_ij + h_j − h_i, 0)
  + ε) with the octile distance h to the goal — the detour of the step, 0 on steps that do
  not lose ground; ``goal`` η = 1/(d_ij + h_j); ``local`` η = 1/d_ij (the paper's); the
  oracle ``cost-to-go`` (alias ``field``) is ``detour`` with the exact cost-to-go h from
  one backward Dijkstra.
* **Determinism**: the Python layer draws one 32-bit seed per kernel call from the run's
  ``numpy.random.Generator``; the kernel seeds numba's own generator with it, so a seed
  gives the same walks on every run (single-threaded kernels).
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import njit
from .astar import _heur, cost_to_go
from .base import ORACLE, canonical_heuristic
from .grid import GridMap
from .localsearch import LocalSearch, path_cost_dirs
from .postprocess import direction_lookup, rasterize, remove_loops, shortcut

__all__ = ["heuristic_log_eta", "Colony", "walk_ants", "evaporate_deposit", "deposit_many"]


@njit(cache=True)
def _geometric_log_eta_kernel(w, h, d, dirs, cost, goal, mode, epsilon, out):
    """log η from the geometry alone, with h the octile distance to *goal*.

    mode 0: log 1/d_k; 1: log 1/(d_k + h_j); 2: log 1/(max(d_k + h_j − h_i, 0) + ε).

    j is the cell one step in direction k; moves that leave the box are -inf.  The map's
    obstacles are not read: the walk checks each move against the neighbour table itself.
    """
    ndim = dirs.shape[1]
    n_dirs = dirs.shape[0]
    for i in range(out.shape[0]):
        x = i % w
        y = (i // w) % h
        z = i // (w * h) if ndim == 3 else 0
        hi = _heur(i, goal, w, h, ndim)
        for k in range(n_dirs):
            xx = x + dirs[k, 0]
            yy = y + dirs[k, 1]
            zz = z + dirs[k, 2] if ndim == 3 else 0
            if xx < 0 or xx >= w or yy < 0 or yy >= h or zz < 0 or zz >= d:
                out[i, k] = -np.inf
            elif mode == 0:
                out[i, k] = -math.log(cost[k])
            else:
                j = (zz * h + yy) * w + xx
                hj = _heur(j, goal, w, h, ndim)
                if mode == 1:
                    out[i, k] = -math.log(cost[k] + hj)
                else:
                    out[i, k] = -math.log(max(cost[k] + hj - hi, 0.0) + epsilon)


@njit(cache=True)
def _detour_log_eta_kernel(nbr, cost, field, epsilon, out):
    """Oracle: log 1/(max(d + h_j − h_i, 0) + ε) with the exact cost-to-go h; -inf if impossible."""
    n, n_dirs = nbr.shape
    for i in range(n):
        for k in range(n_dirs):
            j = nbr[i, k]
            if j < 0 or field[j] == np.inf or field[i] == np.inf:
                out[i, k] = -np.inf
            else:
                detour = cost[k] + field[j] - field[i]
                if detour < 0.0:
                    detour = 0.0
                out[i, k] = -math.log(detour + epsilon)


def heuristic_log_eta(
    grid: GridMap, goal: int, heuristic: str, epsilon: float = 0.5
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """log η for every (cell, direction), the cost-to-go used (oracle only) and the cells read.

    Parameters
    ----------
    grid : GridMap
        The map.
    goal : int
        Linear index of the goal.
    heuristic : str
        ``goal``, ``local``, ``detour`` or the oracle ``cost-to-go`` (alias ``field``).
    epsilon : float, default 0.5
        ε of the detour and oracle heuristics (η = 1/(detour + ε)); the planners' default.

    Returns
    -------
    log_eta : numpy.ndarray
        ``(n_cells, K)``; ``-inf`` for moves that leave the map (``goal``/``local``: the
        obstacles are not read) or, for the oracle, impossible moves and dead cells.
    field : numpy.ndarray or None
        The exact cost-to-go of the oracle (``None`` otherwise).
    reads : numpy.ndarray of bool
        Cells whose neighbour row computing η read: none for ``goal``/``local``; every cell
        the oracle's whole-map Dijkstra expanded.
    """
    name = canonical_heuristic(heuristic)
    out = np.empty(grid.neighbours.shape)
    reads = np.zeros(grid.n_cells, dtype=bool)
    field = None
    if name == ORACLE:
        field = cost_to_go(grid, goal)
        reads = np.isfinite(field)
        _detour_log_eta_kernel(grid.neighbours, grid.step_cost, field, float(epsilon), out)
        return out, field, reads
    size = grid.size
    d = int(size[2]) if grid.ndim == 3 else 1
    dirs = np.ascontiguousarray(grid.dirs, dtype=np.int64)
    mode = {"local": 0, "goal": 1, "detour": 2}[name]
    _geometric_log_eta_kernel(
        int(size[0]), int(size[1]), d, dirs, grid.step_cost, int(goal), mode, float(epsilon), out
    )
    return out, field, reads


@njit(cache=True)
def _choose(expo, emax, best, q0):
    """Transition rule: arg-max with probability q0, else roulette over exp(expo − emax)."""
    if q0 > 0.0 and np.random.random() < q0:
        return best
    total = 0.0
    for k in range(expo.shape[0]):
        if expo[k] > -np.inf:
            expo[k] = math.exp(expo[k] - emax)
            total += expo[k]
        else:
            expo[k] = 0.0
    r = np.random.random() * total
    acc = 0.0
    for k in range(expo.shape[0]):
        if expo[k] > 0.0:
            acc += expo[k]
            if r < acc:
                return k
    return best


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
    seen,
):
    """Run *n_ants* walks start→goal; path a is ``paths[a, :lens[a]]`` (lens 0 = failed).

    ``dirs[a, s]`` is the direction slot of step s; ``lengths[a]`` the raw length.
    ``visited`` is a stamp array (entries < stamp count as unvisited); returns the next stamp.
    ``seen[c]`` is set to 1 for every cell c whose neighbour row an ant read (instrumentation).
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
            seen[cur] = 1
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
            choice = _choose(expo, emax, best, q0)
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
        ``goal``, ``local``, ``detour`` or the oracle ``cost-to-go`` (alias ``field``).
    epsilon : float, default 0.5
        ε of the detour and oracle heuristics (η = 1/(detour + ε)); the planners' default.
    max_ants : int
        Largest number of ants per call.
    tau0 : float
        Initial pheromone (ignored when *pheromone* is given).
    pheromone : numpy.ndarray, optional
        Warm-start pheromone (copied).
    local_search : str
        ``none``, ``window`` (:mod:`~dmeda_ctrl.planners.localsearch`) or ``shortcut``
        (line of sight, rasterised back to cells).
    ls_window, ls_radius, ls_passes : int
        Window W (path cells), corridor radius r (cells) and passes of the ``window`` search.

    Attributes
    ----------
    walks : int
        Ant walks run so far (the evaluation budget of the ant planners).
    seen : numpy.ndarray of uint8
        Cells whose neighbour row an ant has read.
    heuristic_reads : numpy.ndarray of bool
        Cells whose neighbour row computing η read (empty unless the oracle is used).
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
        local_search: str = "none",
        ls_window: int = 40,
        ls_radius: int = 6,
        ls_passes: int = 2,
    ) -> None:
        self.grid = grid
        self.start = int(start)
        self.goal = int(goal)
        self.log_eta, self.field, self.heuristic_reads = heuristic_log_eta(
            grid, self.goal, heuristic, epsilon
        )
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
        self.seen = np.zeros(n, dtype=np.uint8)
        self.stamp = 0
        self.walks = 0
        self.trace: list[tuple[int, float]] = []
        self.best_path: np.ndarray | None = None
        self.best_dirs: np.ndarray | None = None
        self.best_length = math.inf
        self._lookup = direction_lookup(grid)
        self.local_search = local_search
        self.ls = LocalSearch(grid, ls_window, ls_radius, ls_passes) if local_search == "window" else None
        self._ls_cache: dict[bytes, np.ndarray] = {}
        self._dirbuf = np.zeros(n, dtype=np.int8)
        self.ls_cache_hits = 0

    @property
    def unreachable(self) -> bool:
        """Known unreachable before walking (oracle heuristic: infinite cost-to-go)."""
        return self.field is not None and not math.isfinite(self.field[self.start])

    def read_cells(self) -> dict[str, np.ndarray]:
        """Which cells' neighbour rows each part of the colony has read (instrumentation).

        Returns
        -------
        dict
            ``{"walk", "heuristic", "local_search"}`` -> boolean array over the cells.
        """
        ls = self.ls.reads.astype(bool) if self.ls is not None else np.zeros(self.grid.n_cells, dtype=bool)
        return {"walk": self.seen.astype(bool), "heuristic": self.heuristic_reads.copy(), "local_search": ls}

    def walk(self, n_ants: int, alpha: float, beta: float, q0: float, rng: np.random.Generator) -> int:
        """Run *n_ants* ants and update the colony's global best.

        Parameters
        ----------
        n_ants : int
            Number of walks (<= max_ants).
        alpha, beta, q0 : float
            Transition-rule parameters.
        rng : numpy.random.Generator
            Source of the kernel's seed.

        Returns
        -------
        int
            Index of the iteration-best ant (-1 if all failed).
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
            self.seen,
        )
        self.walks += int(n_ants)
        lengths = self.lengths[:n_ants]
        if not np.isfinite(lengths).any():
            return -1
        best = int(np.argmin(lengths))
        self._offer(best)
        return best

    def best_or_empty(self) -> np.ndarray:
        """The global-best path (linear indices), empty before the first success.

        Returns
        -------
        numpy.ndarray of int64
            Not a view of the walk buffers: later walks leave it unchanged.
        """
        return self.best_path if self.best_path is not None else np.zeros(0, dtype=np.int64)

    def record(self) -> None:
        """Append ``(walks, best length)`` to :attr:`trace` (the convergence curve per walk batch)."""
        self.trace.append((int(self.walks), float(self.best_length)))

    def _offer(self, a: int) -> None:
        if self.lengths[a] < self.best_length - 1e-12:
            self.best_length = float(self.lengths[a])
            m = int(self.lens[a])
            self.best_path = self.paths[a, :m].astype(np.int64)
            self.best_dirs = self.dirs[a, :m].copy()

    def ant(self, a: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Path, direction slots and length of ant *a* of the last walk.

        Parameters
        ----------
        a : int
            Ant index.

        Returns
        -------
        tuple
            ``(path, dirs, length)``: views of the colony's buffers (overwritten by the next
            walk) and the raw grid length.
        """
        m = int(self.lens[a])
        return self.paths[a, :m], self.dirs[a, :m], float(self.lengths[a])

    def improve(self, a: int) -> float:
        """Local search on ant *a* (the colony's ``local_search``); updates its buffers and the best.

        Parameters
        ----------
        a : int
            Ant index of the last walk.

        Returns
        -------
        float
            The ant's length after the search, never more than before.
        """
        path, _, length = self.ant(a)
        if self.local_search == "window" and self.ls is not None:
            key = path.tobytes()  # converged colonies repeat paths: improve each one once
            cells: np.ndarray | None = self._ls_cache.get(key)
            if cells is None:
                cells = self._ls_cache[key] = self.ls.improve(path)
            else:
                self.ls_cache_hits += 1
        elif self.local_search == "shortcut":
            cells = rasterize(self.grid, shortcut(self.grid, path))
            cells = None if cells is None else remove_loops(cells)
        else:
            return length
        if cells is None:
            return length
        m = cells.size
        w, h = int(self.grid.size[0]), int(self.grid.size[1])
        new_length = path_cost_dirs(cells, self._lookup, w, h, self.grid.ndim, self._dirbuf)
        if new_length >= length - 1e-12:
            return length
        self.paths[a, :m] = cells
        self.dirs[a, : m - 1] = self._dirbuf[: m - 1]
        self.lens[a] = m
        self.lengths[a] = new_length
        self._offer(a)
        return float(new_length)

    def mmas_update(
        self, path: np.ndarray, dirs: np.ndarray, length: float, rho: float, q: float, ratio: float
    ) -> tuple[float, float]:
        """MMAS update: τ ← (1−ρ)τ + Q/L on the path's edges, clamped to [τ_max/a, τ_max].

        Parameters
        ----------
        path, dirs : numpy.ndarray
            Cells and direction slots of the depositing ant.
        length : float
            Its length L.
        rho, q, ratio : float
            Evaporation ρ, deposit constant Q and a = τ_max/τ_min.

        Returns
        -------
        tuple of float
            ``(τ_min, τ_max)`` with τ_max = Q/(ρ L_best) of the global best.
        """
        tau_max = q / (rho * self.best_length)
        tau_min = tau_max / ratio
        evaporate_deposit(self.tau, float(rho), path, dirs, int(path.shape[0]), q / length, tau_min, tau_max)
        return tau_min, tau_max
