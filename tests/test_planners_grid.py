"""planners/grid.py: grid maps — move model, geometry, inflation, bad input."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from dmeda_ctrl.errors import MapError
from dmeda_ctrl.planners.grid import GridMap, directions, grid_map, octile_distance


def test_coordinates_and_indices_2d_and_3d():
    g = grid_map(np.zeros((3, 5)))
    assert g.size == (5, 3) and g.n_dirs == 8
    assert g.index((4, 2)) == 2 * 5 + 4
    assert g.cell(14) == (4, 2)
    g3 = grid_map(np.zeros((2, 3, 4)))
    assert g3.size == (4, 3, 2) and g3.n_dirs == 26
    assert g3.index((3, 2, 1)) == 1 * 12 + 2 * 4 + 3
    assert g3.cell(g3.index((1, 2, 1))) == (1, 2, 1)
    assert g3.cells(g3.indices([(0, 0, 0), (3, 2, 1)])) == [(0, 0, 0), (3, 2, 1)]


def test_no_corner_cutting_2d():
    # . #
    # . .     diagonal (0,0)->(1,1) passes (1,0) which is blocked
    g = grid_map(np.array([[0, 1], [0, 0]]))
    assert g.step_length((0, 0), (1, 1)) is None
    assert g.step_length((0, 0), (0, 1)) == 1.0
    g2 = grid_map(np.zeros((2, 2)))
    assert g2.step_length((0, 0), (1, 1)) == pytest.approx(math.sqrt(2))
    assert g2.step_length((0, 0), (0, 0)) is None


def test_no_corner_cutting_3d_needs_all_sub_steps():
    blocked = np.zeros((2, 2, 2), dtype=bool)
    g = grid_map(blocked)
    assert g.step_length((0, 0, 0), (1, 1, 1)) == pytest.approx(math.sqrt(3))
    # block the cell reached by the (1,1,0) sub-step: the triple diagonal must be refused
    blocked[0, 1, 1] = True
    g = grid_map(blocked)
    assert g.step_length((0, 0, 0), (1, 1, 1)) is None
    assert g.step_length((0, 0, 0), (1, 0, 1)) == pytest.approx(math.sqrt(2))


def test_octile_distance():
    assert octile_distance((0, 0), (3, 1)) == pytest.approx(2 + math.sqrt(2))
    assert octile_distance((0, 0, 0), (4, 2, 1)) == pytest.approx(2 + math.sqrt(2) + math.sqrt(3))


def test_validate_cell_messages():
    g = grid_map(np.array([[0, 1], [0, 0]]))
    with pytest.raises(MapError, match=r"start \(5,0\) is outside the 2x2 map"):
        g.validate_cell((5, 0), "start")
    with pytest.raises(MapError, match=r"goal \(1,0\) is inside an obstacle"):
        g.validate_cell((1, 0), "goal")
    with pytest.raises(MapError, match="3 coordinates but the map is 2-D"):
        g.validate_cell((0, 0, 0), "start")


def test_empty_and_bad_arrays():
    with pytest.raises(MapError, match="empty map"):
        grid_map(np.zeros((0, 4)))
    with pytest.raises(MapError, match="2-D or 3-D"):
        grid_map(np.zeros(5))
    with pytest.raises(MapError, match="NaN"):
        grid_map(np.array([[0.0, np.nan]]))


def test_inflation_grows_obstacles_by_radius():
    a = np.zeros((7, 7), dtype=bool)
    a[3, 3] = True
    g = grid_map(a).inflate(1.0)
    assert g.blocked.sum() == 5  # the centre and its 4 orthogonal neighbours
    g = grid_map(a).inflate(1.5)
    assert g.blocked.sum() == 9  # diagonal centres are at √2 <= 1.5
    assert grid_map(a, inflate=0.25, cell_size=0.5).blocked.sum() == 1


@pytest.mark.parametrize(
    ("inflate", "cell_size"),
    [(math.nan, 1.0), (-0.5, 1.0), (math.inf, 1.0), (0.0, 0.0), (0.0, math.nan), (0.5, -1.0)],
)
def test_grid_map_refuses_a_bad_inflation_even_when_it_would_not_inflate(inflate, cell_size):
    """A NaN or negative radius used to pass silently (``NaN > 0`` is false, so the map came
    back uninflated), as did any cell size with ``inflate=0``: both are now one-line errors."""
    with pytest.raises(
        MapError, match=r"inflate must be a finite radius >= 0 and cell_size a finite size > 0"
    ):
        grid_map(np.zeros((3, 3)), inflate=inflate, cell_size=cell_size)


def test_path_length_and_validity():
    g = grid_map(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]]))
    path = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    assert g.is_valid_path(path)
    assert g.path_length(path) == pytest.approx(4.0)
    assert not g.is_valid_path([(0, 0), (1, 1)])
    with pytest.raises(MapError, match="not an allowed move"):
        g.path_length([(0, 0), (2, 2)])
    assert isinstance(g, GridMap) and "3x3" in repr(g)


# -- From the mutation run of planners/grid.py -----------------------------------------------------
# Tests written against mutants of ``planners/grid.py`` that survived (docs/testing.rst).
#
# The independent path: a brute-force move model in plain Python (a move from a free cell is
# allowed when the target and every cell of the unit box between them are inside and free,
# i.e. no corner cutting), compared entry by entry with the vectorised neighbour table.


def _brute_force_neighbours(blocked: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """``(n_cells, K)`` table from the definition, one cell and one direction at a time."""
    shape = blocked.shape
    size = tuple(reversed(shape))  # coordinate order (x, y[, z])

    def free(c: tuple[int, ...]) -> bool:
        return all(0 <= v < n for v, n in zip(c, size)) and not blocked[tuple(reversed(c))]

    table = np.full((blocked.size, len(dirs)), -1, dtype=np.int64)
    for index in range(blocked.size):
        cell = tuple(int(v) for v in np.unravel_index(index, shape)[::-1])
        if not free(cell):
            continue
        for k, d in enumerate(dirs):
            axes = [i for i, v in enumerate(d) if v]
            ok = True
            for r in range(1, len(axes) + 1):
                for sub in itertools.combinations(axes, r):
                    c = tuple(cell[i] + (int(d[i]) if i in sub else 0) for i in range(len(cell)))
                    ok = ok and free(c)
            if ok:
                target = tuple(cell[i] + int(d[i]) for i in range(len(cell)))
                table[index, k] = int(np.ravel_multi_index(tuple(reversed(target)), shape))
    return table


@pytest.mark.parametrize("shape, density, seed", [((7, 9), 0.3, 0), ((9, 5), 0.45, 1), ((4, 5, 6), 0.25, 2)])
def test_neighbour_table_equals_the_brute_force_move_model(shape, density, seed):
    """Every entry of ``neighbours`` (exact), the step costs (1, √2, √3 to 1e-15) and the
    direction set (all ``3**ndim − 1`` non-zero unit steps, x first).

    Written against a mutation-run survivor of planners/grid.py.
    """
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    g = grid_map(blocked)
    nd = len(shape)
    assert g.dirs.shape == (3**nd - 1, nd)
    assert {tuple(d) for d in g.dirs} == {d for d in itertools.product((-1, 0, 1), repeat=nd) if any(d)}
    np.testing.assert_array_equal(g.neighbours, _brute_force_neighbours(blocked, g.dirs))
    np.testing.assert_allclose(g.step_cost, np.sqrt(np.abs(g.dirs).sum(axis=1)), rtol=1e-15)


def test_directions_are_in_coordinate_order():
    """x varies fastest: (−1, −1), (0, −1), (1, −1), (−1, 0), ...; only 2-D and 3-D.

    Written against a mutation-run survivor of planners/grid.py.
    """
    np.testing.assert_array_equal(
        directions(2), [[-1, -1], [0, -1], [1, -1], [-1, 0], [1, 0], [-1, 1], [0, 1], [1, 1]]
    )
    assert directions(3)[0].tolist() == [-1, -1, -1] and directions(3)[1].tolist() == [0, -1, -1]
    for nd in (1, 4):
        with pytest.raises(MapError, match=f"grids must be 2-D or 3-D, got {nd} dimensions"):
            directions(nd)


def test_octile_distance_is_the_shortest_free_path_length():
    """On an empty grid the octile distance equals the Dijkstra distance over the move
    model (to 1e-12), in 2-D and 3-D, in every direction.

    Written against a mutation-run survivor of planners/grid.py.
    """
    import heapq

    for shape in ((5, 6), (3, 4, 5)):
        g = grid_map(np.zeros(shape, dtype=bool))
        start = 0
        dist = np.full(g.n_cells, np.inf)
        dist[start] = 0.0
        heap = [(0.0, start)]
        while heap:
            d, i = heapq.heappop(heap)
            if d > dist[i]:
                continue
            for k, j in enumerate(g.neighbours[i]):
                if j >= 0 and d + g.step_cost[k] < dist[j] - 1e-15:
                    dist[j] = d + g.step_cost[k]
                    heapq.heappush(heap, (dist[j], int(j)))
        a = g.cell(start)
        for j in range(g.n_cells):
            assert octile_distance(a, g.cell(j)) == pytest.approx(dist[j], abs=1e-12)
            assert octile_distance(g.cell(j), a) == pytest.approx(dist[j], abs=1e-12)
    assert octile_distance((0, 0), (0, 0)) == 0.0
    assert octile_distance((2, 7), (5, 1)) == pytest.approx(3 * math.sqrt(2) + 3, abs=1e-12)


def test_gridmap_keeps_a_read_only_copy_of_the_callers_array():
    """Kills ``np.array(..., copy=True)`` -> ``copy=False``: the caller's boolean array stays
    writeable and later changes to it do not reach the map.

    Written against a mutation-run survivor of planners/grid.py.
    """
    mine = np.zeros((3, 4), dtype=bool)
    g = GridMap(mine)
    assert mine.flags.writeable and not g.blocked.flags.writeable
    assert not g.neighbours.flags.writeable and not g.step_cost.flags.writeable and not g.dirs.flags.writeable
    mine[1, 1] = True
    assert not g.blocked[1, 1] and g.is_free((1, 1))


def test_gridmap_rejects_wrong_dimensions_and_empty_arrays_itself():
    """Kills the dimension and emptiness checks of ``GridMap.__post_init__`` removed (the class
    is public; ``grid_map`` checks emptiness before it).

    Written against a mutation-run survivor of planners/grid.py.
    """
    with pytest.raises(MapError, match=r"grids must be 2-D or 3-D, got an array of shape \(5,\)"):
        GridMap(np.zeros(5, dtype=bool))
    with pytest.raises(MapError, match=r"got an array of shape \(1, 2, 2, 2\)"):
        GridMap(np.zeros((1, 2, 2, 2), dtype=bool))
    with pytest.raises(MapError, match="^empty map: the grid has no cells$"):
        GridMap(np.zeros((0, 4), dtype=bool))
    with pytest.raises(MapError, match="^empty map: the grid has no cells$"):
        GridMap(np.zeros((2, 0, 3), dtype=bool))


def _map3() -> GridMap:
    blocked = np.zeros((2, 3, 4), dtype=bool)  # (D, H, W): x < 4, y < 3, z < 2
    blocked[1, 2, 3] = True  # cell (3, 2, 1)
    blocked[0, 0, 1] = True  # cell (1, 0, 0)
    blocked[0, 1, 0] = True  # cell (0, 1, 0)
    return GridMap(blocked, name="m3")


def test_geometry_of_a_3d_map():
    """Written against a mutation-run survivor of planners/grid.py."""
    g = _map3()
    assert (g.ndim, g.shape, g.size, g.n_cells, g.n_dirs) == (3, (2, 3, 4), (4, 3, 2), 24, 26)
    assert g.density() == pytest.approx(3 / 24, abs=1e-15)
    assert g.cells([]) == [] and g.cells(np.zeros(0, dtype=int)) == []
    assert g.cells([5]) == [g.cell(5)] == [(1, 1, 0)]
    empty = g.indices([])
    assert empty.shape == (0,) and empty.dtype == np.int64
    cells = [g.cell(i) for i in range(g.n_cells)]
    assert g.cells(range(g.n_cells)) == cells
    np.testing.assert_array_equal(g.indices(cells), np.arange(g.n_cells))
    assert [g.index(c) for c in cells] == list(range(g.n_cells))
    assert repr(g) == "GridMap('m3', 4x3x2, 12.5% blocked)"


@pytest.mark.parametrize(
    "cell, inside, free",
    [
        ((0, 0, 0), True, True), ((3, 2, 1), True, False), ((3, 2, 0), True, True), ((1, 0, 0), True, False),
        ((4, 0, 0), False, False), ((0, 3, 0), False, False), ((0, 0, 2), False, False),
        ((-1, 0, 0), False, False), ((0, -1, 0), False, False), ((0, 0, -1), False, False),
        ((0, 0), False, False), ((0, 0, 0, 0), False, False),
    ],
)  # fmt: skip
def test_inside_and_free_at_the_borders(cell, inside, free):
    """Written against a mutation-run survivor of planners/grid.py."""
    g = _map3()
    assert g.inside(cell) is inside
    assert g.is_free(cell) is free


def test_validate_cell_messages_3d():
    """Written against a mutation-run survivor of planners/grid.py."""
    g = _map3()
    assert g.validate_cell([3, 2, 0]) == (3, 2, 0)
    with pytest.raises(
        MapError,
        match=r"^goal \(4,0,0\) is outside the 4x3x2 map \(valid: 0 <= x < 4, 0 <= y < 3, 0 <= z < 2\)$",
    ):
        g.validate_cell((4, 0, 0), "goal")
    with pytest.raises(MapError, match=r"^start \(3,2,1\) is inside an obstacle$"):
        g.validate_cell((3, 2, 1), "start")
    with pytest.raises(MapError, match=r"^cell \(1,2\) has 2 coordinates but the map is 3-D$"):
        g.validate_cell((1, 2))
    with pytest.raises(MapError, match=r"^cell must be a tuple of 3 integers, got 'abc'$"):
        g.validate_cell("abc")
    g2 = grid_map(np.zeros((2, 3)))
    with pytest.raises(
        MapError, match=r"^cell \(0,2\) is outside the 3x2 map \(valid: 0 <= x < 3, 0 <= y < 2\)$"
    ):
        g2.validate_cell((0, 2))


def test_step_length_and_paths_at_the_edges():
    """Written against a mutation-run survivor of planners/grid.py."""
    g = _map3()
    assert g.step_length((1, 0, 0), (2, 0, 0)) is None  # from an obstacle
    assert g.step_length((3, 0, 0), (4, 0, 0)) is None  # to outside
    assert g.step_length((0, 0, 0), (0, 0, 1)) == 1.0
    assert g.step_length((2, 0, 0), (3, 1, 1)) == pytest.approx(math.sqrt(3), abs=1e-15)
    assert g.step_length((0, 0, 0), (1, 1, 0)) is None  # corner cutting past (1,0,0) and (0,1,0)
    assert g.step_length((0, 0, 0), (2, 0, 0)) is None  # not a neighbour
    assert g.path_length([]) == 0.0 and g.path_length([(0, 0, 0)]) == 0.0
    assert g.path_length([(0, 0, 0), (0, 0, 1), (1, 1, 1)]) == pytest.approx(1 + math.sqrt(2), abs=1e-15)
    assert g.is_valid_path([]) is False
    assert g.is_valid_path([(1, 0, 0)]) is False  # starts in an obstacle
    assert g.is_valid_path([(9, 9, 9)]) is False  # starts outside
    assert g.is_valid_path([(0, 0, 0)])
    assert g.is_valid_path([(0, 0, 0), (0, 0, 1), (1, 1, 1)])
    assert not g.is_valid_path([(0, 0, 0), (0, 0, 1), (1, 1, 1), (3, 2, 1)])
    with pytest.raises(MapError, match=r"^step \(1,1,1\) -> \(3,2,1\) is not an allowed move$"):
        g.path_length([(0, 0, 0), (0, 0, 1), (1, 1, 1), (3, 2, 1)])


# --------------------------------------------------------------------------- derived maps
def _brute_force_inflation(blocked: np.ndarray, radius: float, cell_size: float) -> np.ndarray:
    """A cell is blocked when its centre is within *radius* of a blocked cell's centre."""
    obstacles = np.argwhere(blocked)
    out = np.zeros_like(blocked)
    for idx in np.ndindex(blocked.shape):
        d = np.sqrt(((obstacles - np.array(idx)) ** 2).sum(axis=1)) * cell_size
        out[idx] = bool(d.size) and bool(d.min() <= radius + 1e-12)
    return out


@pytest.mark.parametrize(
    "shape, radius, cell_size",
    [((9, 11), 1.0, 1.0), ((9, 11), 1.5, 0.5), ((9, 11), math.sqrt(2), 1.0), ((5, 6, 7), 1.0, 1.0)],
)
def test_inflation_equals_the_brute_force_distance_rule(shape, radius, cell_size):
    """Including the boundary: a centre at exactly *radius* (1, √2 cells) is blocked.

    Written against a mutation-run survivor of planners/grid.py.
    """
    rng = np.random.default_rng(3)
    blocked = rng.random(shape) < 0.08
    g = grid_map(blocked, name="m")
    inflated = g.inflate(radius, cell_size)
    np.testing.assert_array_equal(inflated.blocked, _brute_force_inflation(blocked, radius, cell_size))
    assert inflated.name == f"m (inflated r={radius:g})"
    np.testing.assert_array_equal(
        grid_map(blocked, inflate=radius, cell_size=cell_size).blocked, inflated.blocked
    )


def test_inflation_without_radius_or_obstacles_is_a_copy():
    """Written against a mutation-run survivor of planners/grid.py."""
    blocked = np.zeros((4, 5), dtype=bool)
    blocked[1, 2] = True
    g = grid_map(blocked, name="m")
    for r in (0.0, -1.0):
        same = g.inflate(r)
        assert same is not g and same.name == "m"
        np.testing.assert_array_equal(same.blocked, g.blocked)
    free = grid_map(np.zeros((4, 5)), name="free")
    assert free.inflate(2.0).name == "free" and not free.inflate(2.0).blocked.any()
    assert grid_map(blocked, inflate=0.0).name == "grid"


@pytest.mark.parametrize(
    "radius, cell_size",
    [(math.nan, 1.0), (math.inf, 1.0), (1.0, 0.0), (1.0, -1.0), (1.0, math.nan), (1.0, math.inf)],
)
def test_inflation_rejects_bad_numbers(radius, cell_size):
    """Written against a mutation-run survivor of planners/grid.py."""
    g = grid_map(np.eye(3))
    with pytest.raises(
        MapError, match="inflation needs a finite radius and a positive cell size, got radius="
    ):
        g.inflate(radius, cell_size)


def test_with_blocked_from_a_mask_or_cells():
    """Written against a mutation-run survivor of planners/grid.py."""
    g = grid_map(np.zeros((3, 4)), name="base")
    mask = np.zeros((3, 4), dtype=bool)
    mask[2, 1] = True
    by_mask = g.with_blocked(mask)
    by_cells = g.with_blocked([(1, 2)], name="other")
    np.testing.assert_array_equal(by_mask.blocked, mask)
    np.testing.assert_array_equal(by_cells.blocked, mask)
    assert by_mask.name == "base" and by_cells.name == "other"
    assert not g.blocked.any()  # the original is unchanged
    both = by_mask.with_blocked([(0, 0), (3, 2)])
    assert sorted(both.cells(np.flatnonzero(both.blocked))) == [(0, 0), (1, 2), (3, 2)]


def test_adjacency_is_the_neighbour_table():
    """Written against a mutation-run survivor of planners/grid.py."""
    rng = np.random.default_rng(4)
    g = grid_map(rng.random((6, 7)) < 0.3)
    adj = g.adjacency().toarray()
    assert adj.shape == (g.n_cells, g.n_cells)
    expected = np.zeros((g.n_cells, g.n_cells))
    for i in range(g.n_cells):
        for k, j in enumerate(g.neighbours[i]):
            if j >= 0:
                expected[i, j] = g.step_cost[k]
    np.testing.assert_array_equal(adj, expected)


def test_grid_map_checks_its_array():
    """Written against a mutation-run survivor of planners/grid.py."""
    with pytest.raises(MapError, match="^empty map: the grid has no cells$"):
        grid_map([])
    with pytest.raises(MapError, match="map array must be numeric or boolean, got dtype <U1"):
        grid_map([["a", "b"]])
    with pytest.raises(MapError, match="map array contains NaN or infinite values"):
        grid_map([[0.0, math.inf]])
    g = grid_map([[0, 2], [-1, 0]], name="ints")
    np.testing.assert_array_equal(g.blocked, [[False, True], [True, False]])
    assert g.name == "ints"
    np.testing.assert_array_equal(grid_map(np.array([[0.0, 0.5]])).blocked, [[False, True]])
    np.testing.assert_array_equal(
        grid_map(np.array([[True, False]], dtype=np.uint8)).blocked, [[True, False]]
    )


def test_grid_map_inflates_with_a_unit_cell_by_default():
    """Kills the default ``cell_size=1.0`` changed and ``inflate > 0`` -> ``inflate > 1``.

    Written against a mutation-run survivor of planners/grid.py.
    """
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[2, 2] = True
    g = grid_map(blocked, inflate=1.0)
    np.testing.assert_array_equal(g.blocked, _brute_force_inflation(blocked, 1.0, 1.0))
    assert int(g.blocked.sum()) == 5  # the cell and its 4 edge neighbours
