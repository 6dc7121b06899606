"""The bounded-window local search (``planners/localsearch.py``): exact on an open segment,
legal paths, reads only the corridor, a bounded radius; the options every planner with a
local search shares."""

from __future__ import annotations

import dataclasses
import inspect
import re

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.planners.antwalk import Colony
from dmeda_ctrl.planners.astar import astar_search
from dmeda_ctrl.planners.base import planner, planner_class
from dmeda_ctrl.planners.grid import grid_map, octile_distance
from dmeda_ctrl.planners.localsearch import MAX_RADIUS, HeuristicOptions, LocalSearchOptions, improve_path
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
    for name in ("de-mmaco", "mmas", "iaco", "pso-rrt"):
        with pytest.raises(ConfigError, match="ls_radius must be <= 8"):
            planner(name, ls_radius=9)


# --------------------------------------------------------------------------- shared options
_WITH_LOCAL_SEARCH = ("mmas", "iaco", "de-mmaco", "pso-rrt")
_ANT_PLANNERS = ("mmas", "iaco", "de-mmaco")


@pytest.mark.parametrize("name", _WITH_LOCAL_SEARCH)
def test_every_planner_with_a_local_search_takes_the_shared_options_by_their_names(name):
    """``ls_*`` and ``local_search`` reach every planner by the same names, with the shared
    defaults and validation, and a misspelt one still gets its "did you mean"."""
    options = planner_class(name).Options
    assert issubclass(options, LocalSearchOptions)
    shared = {f.name for f in dataclasses.fields(LocalSearchOptions)}
    assert shared == {"local_search", "ls_window", "ls_radius", "ls_passes", "ls_ants"}
    given = {"local_search": True, "ls_window": 2, "ls_radius": 0, "ls_passes": 3, "ls_ants": 2}
    got = planner(name, **given).options
    assert {k: getattr(got, k) for k in shared} == {**given, "local_search": "window"}
    assert {k: getattr(options(), k) for k in shared} == {k: getattr(LocalSearchOptions(), k) for k in shared}
    with pytest.raises(ConfigError, match="did you mean 'ls_window'"):
        planner(name, ls_windw=3)
    with pytest.raises(ConfigError, match="ls_passes must be an integer >= 1"):
        planner(name, ls_passes=0)


@pytest.mark.parametrize("name", _ANT_PLANNERS)
def test_the_ant_planners_share_the_heuristic_options(name):
    options = planner_class(name).Options
    assert issubclass(options, HeuristicOptions)
    assert (options().heuristic, options().epsilon) == ("detour", 0.5)
    assert planner(name, heuristic="field", epsilon=0.25).options.heuristic == "cost-to-go"
    with pytest.raises(ConfigError, match="epsilon"):
        planner(name, epsilon=0.0)
    with pytest.raises(ConfigError, match="did you mean 'epsilon'"):
        planner(name, epsilom=0.1)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"local_search": "windw"}, "did you mean 'window'"),
        ({"ls_window": 1}, "ls_window must be an integer >= 2"),
        ({"ls_radius": -1}, "ls_radius must be an integer >= 0"),
        ({"ls_radius": MAX_RADIUS + 1}, f"ls_radius must be <= {MAX_RADIUS}"),
        ({"ls_ants": 0}, "ls_ants must be an integer >= 1"),
        ({"ls_passes": 1.5}, "ls_passes must be an integer"),
    ],
)
def test_local_search_options_are_checked(change, message):
    with pytest.raises(ConfigError, match=message):
        LocalSearchOptions(**change)
    with pytest.raises(ConfigError, match=message):
        HeuristicOptions(**change)


def test_local_search_options_normalise_and_accept_their_limits():
    assert LocalSearchOptions(local_search=False).local_search == "none"
    edge = LocalSearchOptions(ls_window=2, ls_radius=MAX_RADIUS, ls_ants=1, ls_passes=1)
    assert (edge.ls_window, edge.ls_radius) == (2, MAX_RADIUS)
    assert HeuristicOptions(heuristic="field").heuristic == "cost-to-go"
    with pytest.raises(ConfigError, match="did you mean 'goal'"):
        HeuristicOptions(heuristic="gaol")


@pytest.mark.parametrize("name", _WITH_LOCAL_SEARCH)
def test_a_planners_options_document_the_shared_fields_once(name):
    """The shared fields are documented in the shared classes only: a planner's own
    ``Attributes`` section lists only the fields it declares."""
    options = planner_class(name).Options
    own = set(options.__dataclass_fields__) - set(options.__mro__[1].__dataclass_fields__)
    doc = inspect.cleandoc(options.__doc__).split("Attributes\n----------\n", 1)[1]
    listed = set(re.findall(r"^(\w+) : ", doc, re.M))
    assert listed == own


def test_shared_option_defaults_are_the_documented_values():
    """The defaults the shared classes document (window search, W = 40, r = 6, 2 passes,
    the best ant; the detour heuristic with ε = 0.5)."""
    o = HeuristicOptions()
    got = (o.local_search, o.ls_window, o.ls_radius, o.ls_passes, o.ls_ants, o.heuristic, o.epsilon)
    assert got == ("window", 40, 6, 2, 1, "detour", 0.5)
    assert dataclasses.asdict(LocalSearchOptions()) == {
        "local_search": "window",
        "ls_window": 40,
        "ls_radius": 6,
        "ls_passes": 2,
        "ls_ants": 1,
    }
