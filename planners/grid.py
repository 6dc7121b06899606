"""Occupancy grids: 2D 8-connected and 3D 26-connected maps with precomputed neighbour tables.

Conventions (the Moving AI convention; :ref:`model-planners`):

* unit cells; the cost of a step is its Euclidean length (1, √2, √3);
* **no corner cutting**: a diagonal step needs every orthogonal cell it passes to be free,
  i.e. for a step ``d`` every cell ``p + s`` with ``s`` a non-empty proper "sub-step" of
  ``d`` (``d`` with some nonzero components set to 0) must be free;
* coordinates are 2D ``(x, y)`` = (column, row), array index ``[y, x]``; 3D ``(x, y, z)``,
  array index ``[z, y, x]``; a cell's linear index is the C-order ravel of its array index.

The neighbour table is a dense ``(n_cells, K)`` ``int32`` array (``K`` = 8 or 26,
``-1`` = no move in that direction) together with per-direction step costs: the compact
"CSR-like" form the compiled kernels (A*, ant walks) consume.  Because the direction slots
do not depend on the obstacles, per-edge data such as pheromone keeps its meaning when
obstacles change (dynamic replanning warm starts rely on this).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from dmeda_ctrl.errors import MapError

__all__ = ["GridMap", "grid_map", "directions", "octile_distance"]


def directions(ndim: int) -> np.ndarray:
    """Move directions ``(K, ndim)`` in coordinate order (x, y[, z]); K = 3**ndim − 1.

    Parameters
    ----------
    ndim : int
        2 or 3.

    Returns
    -------
    np.ndarray
        ``(K, ndim)`` ``int64`` steps with entries in {-1, 0, 1}: the 8 (2-D) or 26 (3-D)
        neighbours, in the column order of :attr:`GridMap.neighbours`.
    """
    if ndim not in (2, 3):
        raise MapError(f"grids must be 2-D or 3-D, got {ndim} dimensions")
    out = [d for d in itertools.product((-1, 0, 1), repeat=ndim) if any(d)]
    # product() varies the last component fastest; present them as (x, y[, z])
    return np.array([d[::-1] for d in out], dtype=np.int64)


def octile_distance(a: Sequence[int], b: Sequence[int]) -> float:
    """Shortest obstacle-free grid distance between cells *a* and *b* (2D octile / 3D analogue).

    3D: with the sorted absolute differences d1 ≥ d2 ≥ d3,
    ``h = (√3 − √2) d3 + (√2 − 1) d2 + d1``.

    Parameters
    ----------
    a : Sequence[int]
        First cell (x, y[, z]).
    b : Sequence[int]
        Second cell (x, y[, z]).

    Returns
    -------
    float
        The length of a shortest path on an empty map: a lower bound on every path (the
        heuristic of A*).

    See Also
    --------
    dmeda_ctrl.planners.astar.astar_search : the shortest path around obstacles.

    Examples
    --------
    >>> from dmeda_ctrl.planners import octile_distance
    >>> octile_distance((0, 0), (4, 2))   # 2 diagonal + 2 straight moves: 2√2 + 2
    4.828...
    """
    d = sorted((abs(int(p) - int(q)) for p, q in zip(a, b)), reverse=True)
    if len(d) == 2:
        return (math.sqrt(2.0) - 1.0) * d[1] + d[0]
    return (math.sqrt(3.0) - math.sqrt(2.0)) * d[2] + (math.sqrt(2.0) - 1.0) * d[1] + d[0]


def _neighbour_table(blocked: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    shape = blocked.shape
    nd = blocked.ndim
    free = ~np.pad(blocked, 1, constant_values=True)
    strides = np.array([int(np.prod(shape[i + 1 :])) for i in range(nd)], dtype=np.int64)
    here = np.arange(blocked.size, dtype=np.int64)
    table = np.full((blocked.size, len(dirs)), -1, dtype=np.int32)

    def shifted(delta_axes: Sequence[int]) -> np.ndarray:
        return free[tuple(slice(1 + d, 1 + d + n) for d, n in zip(delta_axes, shape))]

    origin_free = ~blocked
    for k, d in enumerate(dirs):
        da = [int(v) for v in d[::-1]]  # array-axis order
        ok = origin_free & shifted(da)
        nonzero = [i for i in range(nd) if da[i] != 0]
        for r in range(1, len(nonzero)):
            for comb in itertools.combinations(nonzero, r):
                sub = [da[i] if i in comb else 0 for i in range(nd)]
                ok = ok & shifted(sub)
        offset = int(np.dot(da, strides))
        flat = ok.ravel()
        table[flat, k] = (here[flat] + offset).astype(np.int32)
    return table


@dataclass(frozen=True, eq=False)
class GridMap:
    """An occupancy grid with its neighbour table.

    Build it with :func:`grid_map`.  Cells are named by coordinates ``(x, y[, z])``
    (``x`` the column of ``blocked``) or by their linear index into ``blocked``, which the
    compiled planners use.

    Attributes
    ----------
    blocked : numpy.ndarray of bool
        Obstacles, shape ``(H, W)`` or ``(D, H, W)`` (read-only copy).
    name : str
        Where the map came from (file name or a description).
    neighbours : numpy.ndarray of int32
        ``(n_cells, K)`` linear index of the neighbour in each direction, ``-1`` if the
        move is not allowed (outside, obstacle, or corner cutting).
    step_cost : numpy.ndarray of float
        ``(K,)`` Euclidean length of each direction.
    dirs : numpy.ndarray of int
        ``(K, ndim)`` direction vectors in coordinate order (x, y[, z]).

    See Also
    --------
    grid_map : builds one from an array, with inflation.
    dmeda_ctrl.planners.mapio.load_map : reads one from a file.

    Examples
    --------
    >>> import numpy as np
    >>> from dmeda_ctrl.planners import grid_map
    >>> grid = grid_map(np.zeros((3, 4)))          # 3 rows (y), 4 columns (x)
    >>> grid.size, grid.n_dirs
    ((4, 3), 8)
    >>> grid.index((3, 2)), grid.cell(11)
    (11, (3, 2))
    >>> grid.path_length([(0, 0), (1, 1), (2, 1)])  # one diagonal, one straight move
    2.414...
    """

    blocked: np.ndarray
    name: str = "grid"
    neighbours: np.ndarray = field(init=False, repr=False)
    step_cost: np.ndarray = field(init=False, repr=False)
    dirs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        arr = np.array(self.blocked, dtype=bool, copy=True)
        if arr.ndim not in (2, 3):
            raise MapError(f"grids must be 2-D or 3-D, got an array of shape {arr.shape}")
        if arr.size == 0:
            raise MapError("empty map: the grid has no cells")
        arr.setflags(write=False)
        dirs = directions(arr.ndim)
        table = _neighbour_table(arr, dirs)
        table.setflags(write=False)
        cost = np.sqrt((dirs**2).sum(axis=1).astype(float))
        cost.setflags(write=False)
        dirs.setflags(write=False)
        object.__setattr__(self, "blocked", arr)
        object.__setattr__(self, "neighbours", table)
        object.__setattr__(self, "step_cost", cost)
        object.__setattr__(self, "dirs", dirs)

    # ----------------------------------------------------------------- geometry
    @property
    def ndim(self) -> int:
        """2 or 3."""
        return self.blocked.ndim

    @property
    def shape(self) -> tuple[int, ...]:
        """Array shape ``(H, W)`` or ``(D, H, W)``."""
        return tuple(self.blocked.shape)

    @property
    def size(self) -> tuple[int, ...]:
        """Extent in coordinate order: ``(W, H)`` or ``(W, H, D)``."""
        return tuple(self.blocked.shape[::-1])

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return int(self.blocked.size)

    @property
    def n_dirs(self) -> int:
        """Number of move directions K (8 or 26)."""
        return int(len(self.dirs))

    def density(self) -> float:
        """Fraction of blocked cells.

        Returns
        -------
        float
            Blocked cells / all cells, in [0, 1].
        """
        return float(self.blocked.mean())

    def index(self, cell: Sequence[int]) -> int:
        """Linear index of *cell* given in coordinates (x, y[, z]) (no checks).

        Parameters
        ----------
        cell : Sequence[int]
            Cell in coordinates (x, y[, z]).

        Returns
        -------
        int
            Row-major index into ``blocked`` (``x + W·y`` in 2-D, ``x + W·(y + H·z)`` in 3-D).
        """
        return int(np.ravel_multi_index(tuple(int(c) for c in cell[::-1]), self.shape))

    def cell(self, index: int) -> tuple[int, ...]:
        """Coordinates (x, y[, z]) of the linear *index*.

        Parameters
        ----------
        index : int
            Linear cell index.

        Returns
        -------
        tuple[int, ...]
            Coordinates (x, y[, z]).
        """
        return tuple(int(v) for v in np.unravel_index(int(index), self.shape)[::-1])

    def cells(self, indices: Sequence[int] | np.ndarray) -> list[tuple[int, ...]]:
        """Coordinates of many linear indices.

        Parameters
        ----------
        indices : Sequence[int] | np.ndarray
            Linear cell indices.

        Returns
        -------
        list[tuple[int, ...]]
            Coordinates, one tuple per index (empty for no index).
        """
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size == 0:
            return []
        coords = np.stack(np.unravel_index(idx, self.shape)[::-1], axis=1)
        return [tuple(row) for row in coords.tolist()]

    def indices(self, cells: Sequence[Sequence[int]]) -> np.ndarray:
        """Linear indices (int64 array) of many cells given in coordinates.

        Parameters
        ----------
        cells : Sequence[Sequence[int]]
            Cells in coordinates (x, y[, z]).

        Returns
        -------
        np.ndarray
            ``int64`` linear indices in the order of *cells* (no checks).
        """
        if len(cells) == 0:
            return np.zeros(0, dtype=np.int64)
        arr = np.asarray(cells, dtype=np.int64)
        return np.ravel_multi_index(
            tuple(arr[:, i] for i in range(self.ndim - 1, -1, -1)), self.shape
        ).astype(np.int64)

    def inside(self, cell: Sequence[int]) -> bool:
        """Whether *cell* lies inside the map.

        Parameters
        ----------
        cell : Sequence[int]
            Cell in coordinates (x, y[, z]).

        Returns
        -------
        bool
            False also for a cell of the wrong dimension.
        """
        return len(cell) == self.ndim and all(0 <= int(c) < n for c, n in zip(cell, self.size))

    def is_free(self, cell: Sequence[int]) -> bool:
        """Whether *cell* is inside the map and not blocked.

        Parameters
        ----------
        cell : Sequence[int]
            Cell in coordinates (x, y[, z]).

        Returns
        -------
        bool
            True for a free cell inside the map.
        """
        return self.inside(cell) and not bool(self.blocked[tuple(int(c) for c in cell[::-1])])

    def validate_cell(self, cell: Sequence[int], what: str = "cell") -> tuple[int, ...]:
        """Return *cell* as an int tuple or raise :class:`MapError` (wrong dimension, outside, blocked).

        Parameters
        ----------
        cell : Sequence[int]
            Cell in coordinates (x, y[, z]).
        what : str
            Name of the cell in the error message.

        Returns
        -------
        tuple[int, ...]
            The cell as a tuple of ints.

        Raises
        ------
        MapError
            Naming *what* and the cell.
        """
        try:
            out = tuple(int(c) for c in cell)
        except (TypeError, ValueError):
            raise MapError(f"{what} must be a tuple of {self.ndim} integers, got {cell!r}") from None
        if len(out) != self.ndim:
            raise MapError(f"{what} {_fmt(out)} has {len(out)} coordinates but the map is {self.ndim}-D")
        if not self.inside(out):
            extent = "x".join(str(n) for n in self.size)
            raise MapError(
                f"{what} {_fmt(out)} is outside the {extent} map "
                f"(valid: 0 <= x < {self.size[0]}, 0 <= y < {self.size[1]}"
                + (f", 0 <= z < {self.size[2]})" if self.ndim == 3 else ")")
            )
        if not self.is_free(out):
            raise MapError(f"{what} {_fmt(out)} is inside an obstacle")
        return out

    # --------------------------------------------------------------- relations
    def step_length(self, a: Sequence[int], b: Sequence[int]) -> float | None:
        """Cost of the single move a -> b, or ``None`` if it is not an allowed move.

        Parameters
        ----------
        a : Sequence[int]
            From cell.
        b : Sequence[int]
            To cell.

        Returns
        -------
        float | None
            The step length (1, √2, √3) or None.
        """
        if not (self.is_free(a) and self.inside(b)):
            return None
        ia, ib = self.index(a), self.index(b)
        hits = np.nonzero(self.neighbours[ia] == ib)[0]
        return float(self.step_cost[hits[0]]) if hits.size else None

    def path_length(self, path: Sequence[Sequence[int]]) -> float:
        """Sum of the step lengths of a cell path; :class:`MapError` if a step is not allowed.

        Parameters
        ----------
        path : Sequence[Sequence[int]]
            Cells in coordinates.

        Returns
        -------
        float
            Euclidean length, in cells (0 for a single cell).
        """
        total = 0.0
        for a, b in zip(path[:-1], path[1:]):
            step = self.step_length(a, b)
            if step is None:
                raise MapError(f"step {_fmt(a)} -> {_fmt(b)} is not an allowed move")
            total += step
        return total

    def is_valid_path(self, path: Sequence[Sequence[int]]) -> bool:
        """Whether every step of *path* is an allowed move between free cells.

        Parameters
        ----------
        path : Sequence[Sequence[int]]
            Cells in coordinates.

        Returns
        -------
        bool
            False also for an empty path or a blocked first cell.
        """
        if len(path) == 0 or not self.is_free(path[0]):
            return False
        return all(self.step_length(a, b) is not None for a, b in zip(path[:-1], path[1:]))

    def with_blocked(self, extra: np.ndarray | Sequence[Sequence[int]], name: str | None = None) -> GridMap:
        """A copy with additional blocked cells (a boolean mask of the same shape, or cells).

        Parameters
        ----------
        extra : np.ndarray | Sequence[Sequence[int]]
            Boolean mask of the grid's shape, or cells to block.
        name : str | None
            Name of the new map (default: this map's).

        Returns
        -------
        GridMap
            A new map; this one is unchanged.
        """
        arr = np.array(self.blocked, copy=True)
        if isinstance(extra, np.ndarray) and extra.dtype == bool and extra.shape == arr.shape:
            arr |= extra
        else:
            for c in extra:
                arr[tuple(int(v) for v in c[::-1])] = True
        return GridMap(arr, name=name or self.name)

    def inflate(self, radius: float, cell_size: float = 1.0) -> GridMap:
        """Obstacles grown by a robot radius.

        A cell becomes blocked when its centre is within ``radius`` (same unit as
        *cell_size*) of the centre of a blocked cell.  ``radius <= 0`` returns a copy.

        Parameters
        ----------
        radius : float
            Robot radius (unit of *cell_size*).
        cell_size : float
            Edge length of a cell.

        Returns
        -------
        GridMap
            A new map named ``"<name> (inflated r=<radius>)"`` (a copy when nothing grows).
        """
        from scipy import ndimage

        if not (math.isfinite(radius) and math.isfinite(cell_size) and cell_size > 0):
            raise MapError(
                f"inflation needs a finite radius and a positive cell size, "
                f"got radius={radius!r}, cell_size={cell_size!r}"
            )
        if radius <= 0 or not self.blocked.any():
            return GridMap(self.blocked, name=self.name)
        dist = ndimage.distance_transform_edt(~self.blocked) * cell_size
        return GridMap(dist <= radius + 1e-12, name=f"{self.name} (inflated r={radius:g})")

    def adjacency(self) -> Any:
        """The move graph as a ``scipy.sparse.csr_matrix`` of step costs (n_cells × n_cells).

        Returns
        -------
        scipy.sparse.csr_matrix
            Entry ``(i, j)`` is the length of the allowed move i -> j (for
            :mod:`scipy.sparse.csgraph`).
        """
        from scipy import sparse

        rows, ks = np.nonzero(self.neighbours >= 0)
        cols = self.neighbours[rows, ks]
        return sparse.csr_matrix((self.step_cost[ks], (rows, cols)), shape=(self.n_cells,) * 2)

    def __repr__(self) -> str:
        extent = "x".join(str(n) for n in self.size)
        return f"GridMap({self.name!r}, {extent}, {self.density():.1%} blocked)"


def _fmt(cell: Sequence[int]) -> str:
    return "(" + ",".join(str(int(c)) for c in cell) + ")"


def grid_map(
    blocked: npt.ArrayLike, name: str = "grid", inflate: float = 0.0, cell_size: float = 1.0
) -> GridMap:
    """Build a :class:`GridMap` from an array (nonzero/True = blocked).

    Parameters
    ----------
    blocked : array_like
        2-D ``(H, W)`` or 3-D ``(D, H, W)`` occupancy, nonzero = obstacle.
    name : str
        Label used in messages and plots.
    inflate : float, default 0.0
        Robot radius to grow the obstacles by (same unit as *cell_size*, finite, >= 0);
        0 = none.
    cell_size : float, default 1.0
        Edge length of a cell, for the inflation radius (finite, > 0).

    Returns
    -------
    GridMap
        The map, its obstacles grown by *inflate* when given (see :meth:`GridMap.inflate`).

    Raises
    ------
    MapError
        The array is empty, not numeric or not finite, or *inflate* / *cell_size* is out of
        its range (checked whether or not the map is inflated).

    See Also
    --------
    GridMap : the map and its cell geometry.
    dmeda_ctrl.planners.mapio.load_map : reads a map from a file.
    dmeda_ctrl.planners.base.PlanningProblem : a start/goal query on a map.

    Examples
    --------
    Rows are y, columns x; nonzero is an obstacle:

    >>> import numpy as np
    >>> from dmeda_ctrl.planners import grid_map
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]], name="wall")
    >>> grid
    GridMap('wall', 4x3, 16.7% blocked)
    >>> grid.is_free((1, 1)), grid.is_free((0, 1))
    (False, True)

    A robot radius of one cell grows an obstacle into a disc (the cell and its four
    neighbours, whose centres are 1 away):

    >>> dot = np.zeros((5, 5))
    >>> dot[2, 2] = 1
    >>> int(grid_map(dot, inflate=1.0).blocked.sum())
    5
    """
    arr = np.asarray(blocked)
    if arr.size == 0:
        raise MapError("empty map: the grid has no cells")
    if arr.dtype.kind not in "biuf":
        raise MapError(f"map array must be numeric or boolean, got dtype {arr.dtype}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise MapError("map array contains NaN or infinite values")
    if not (math.isfinite(inflate) and inflate >= 0 and math.isfinite(cell_size) and cell_size > 0):
        raise MapError(
            f"inflate must be a finite radius >= 0 and cell_size a finite size > 0, "
            f"got inflate={inflate!r}, cell_size={cell_size!r}"
        )
    grid = GridMap(arr != 0, name=name)
    return grid.inflate(inflate, cell_size) if inflate > 0 else grid
