"""The bounded-window local search (``planners/localsearch.py``): exact on an open segment,
legal paths, reads only the corridor, a bounded radius."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from dmeda_ctrl.planners.antwalk import Colony
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import planner
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.localsearch import MAX_RADIUS, improve_path
from dmeda_ctrl.planners.postprocess import path_length_indices


def _dilate(mask: np.ndarray, shape: tuple[int, ...], radius: int) -> np.ndarray:
    return binary_dilation(mask.reshape(shape), np.ones((2 * radius + 1,) * len(shape), bool)).ravel()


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
