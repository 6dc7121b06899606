"""From a grid path to a time-parameterised reference for the tracking controllers.

Steps (:ref:`model-planners`):

1. **Waypoints**: the line-of-sight shortcut of the cell path, scaled to metres; cell
   (x, y) has its centre at ``(x·cell_size, y·cell_size) + origin``.
2. **Smooth curve**: a C² cubic spline (chord-length parameter, end tangents clamped
   to the first/last segment direction) through the waypoints.  The curve is checked
   against the map (sampled every ``cell_size/8``; a sample belongs to the cell whose
   centre is nearest); if it enters a blocked cell, the grid cells between the offending
   waypoints are added as waypoints and the spline is refit (at worst every cell of the
   path is a waypoint).
3. **Time parameterisation** on a fine arc-length grid: v(s) ≤ min(v_max, ω_max/|κ(s)|),
   forward pass with +a_max, backward pass with −a_max, rest at both ends; t(s) by
   integrating ds/v.
4. **Reference table** resampled at ``dt``: x, y, θ (tangent angle, unwrapped), v, ω = κ v,
   dv, dω (numerical derivatives), in the shared ``dmeda-reference`` JSON format.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.errors import MapError, PlanningError
from dmeda_ctrl.options import require_positive
from dmeda_ctrl.reference_table import ReferenceTable

from .grid import GridMap

__all__ = ["TrajectoryResult", "trajectory_from_path", "save_reference_json", "reference_table"]


@dataclass(frozen=True)
class TrajectoryResult:
    """A time-parameterised reference.

    Attributes
    ----------
    t, x, y, theta, v, omega, dv, domega : numpy.ndarray
        Samples (SI units: s, m, rad, m/s, rad/s, m/s², rad/s²).
    waypoints : list of tuple
        Spline knots in metres.
    collision_free : bool
        Whether the curve passed the map check (always True when no grid was given).
    length : float
        Arc length of the curve (m).
    duration : float
        Final time (s).
    meta : dict
        Limits, cell size and the source path (written into the reference file).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    dv: np.ndarray
    domega: np.ndarray
    waypoints: list
    collision_free: bool
    length: float
    duration: float
    meta: dict = field(default_factory=dict)

    def table(self) -> ReferenceTable:
        """The reference as the shared :class:`~dmeda_ctrl.reference_table.ReferenceTable`.

        Returns
        -------
        ReferenceTable
            The samples and ``meta``, as :func:`reference_table` gives them.
        """
        return reference_table(self)


def reference_table(traj: TrajectoryResult) -> ReferenceTable:
    """The samples of *traj* as a :class:`~dmeda_ctrl.reference_table.ReferenceTable`.

    Parameters
    ----------
    traj : TrajectoryResult
        A time-parameterised path.

    Returns
    -------
    ReferenceTable
        The eight sample arrays and a copy of ``traj.meta``, named ``meta["name"]``
        (default ``"planned"``).
    """
    return ReferenceTable(
        traj.t,
        traj.x,
        traj.y,
        traj.theta,
        traj.v,
        traj.omega,
        traj.dv,
        traj.domega,
        meta=dict(traj.meta),
        name=str(traj.meta.get("name", "planned")),
    )


def _spline(points: np.ndarray):
    from scipy.interpolate import CubicSpline

    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if len(points) == 2:
        return s, CubicSpline(s, points, bc_type="natural")
    d0 = (points[1] - points[0]) / seg[0]
    d1 = (points[-1] - points[-2]) / seg[-1]
    return s, CubicSpline(s, points, bc_type=((1, d0), (1, d1)))


def _collisions(spl, s_end: float, grid: GridMap, cell: float, origin: np.ndarray) -> np.ndarray:
    n = max(int(math.ceil(s_end / (cell / 8.0))) + 1, 2)
    s = np.linspace(0.0, s_end, n)
    pts = (spl(s) - origin) / cell
    idx = np.rint(pts).astype(np.int64)
    w, h = grid.size[0], grid.size[1]
    inside = (idx[:, 0] >= 0) & (idx[:, 0] < w) & (idx[:, 1] >= 0) & (idx[:, 1] < h)
    bad = ~inside
    ok = np.flatnonzero(inside)
    bad[ok] = grid.blocked[idx[ok, 1], idx[ok, 0]]
    return s[bad]


def _path_knots(
    path: Sequence[Sequence[int]], waypoints: Sequence[Sequence[int]] | None, grid: GridMap | None
) -> tuple[list[tuple[int, ...]], list[int]]:
    """The path without repeated cells and the indices of its knots (waypoints + both ends)."""
    cells = [tuple(int(c) for c in p) for p in path]
    if any(len(c) != 2 for c in cells):
        raise MapError("trajectories are generated for 2-D paths only")
    dedup = [cells[0]] + [c for a, c in zip(cells[:-1], cells[1:]) if c != a]
    if len(dedup) < 2:
        raise PlanningError("a trajectory needs a path of at least two distinct cells")
    pos_of = {c: i for i, c in enumerate(dedup)}
    if waypoints is None:
        if grid is not None:
            from .postprocess import shortcut

            waypoints = grid.cells(shortcut(grid, grid.indices(dedup)))
        else:
            waypoints = dedup
    knots = sorted(
        {pos_of[tuple(int(c) for c in w)] for w in waypoints if tuple(int(c) for c in w) in pos_of}
        | {0, len(dedup) - 1}
    )
    return dedup, knots


def _fit_collision_free(
    pts_all: np.ndarray, knots: list[int], grid: GridMap | None, cell_size: float, org: np.ndarray
) -> tuple[list[int], np.ndarray, np.ndarray, Any, bool]:
    """Spline through the knot cells, densified until it leaves no free cell (64 rounds at most).

    Returns the knots, their points, arc lengths, the spline and whether it is collision-free.
    """
    collision_free = True
    for _ in range(64):
        pts = pts_all[knots]
        s_knots, spl = _spline(pts)
        if grid is None:
            break
        hits = _collisions(spl, s_knots[-1], grid, cell_size, org)
        if hits.size == 0:
            break
        # densify: add the middle path cell of every knot interval containing a collision
        added = False
        new = set(knots)
        for s_hit in hits:
            j = min(int(np.searchsorted(s_knots, s_hit, side="right")) - 1, len(knots) - 2)
            a, b = knots[j], knots[j + 1]
            if b - a > 1:
                new.add((a + b) // 2)
                added = True
        if not added:
            collision_free = False
            break
        knots = sorted(new)
    else:
        collision_free = False
    return knots, pts, s_knots, spl, collision_free


def trajectory_from_path(
    path: Sequence[Sequence[int]],
    cell_size: float = 1.0,
    v_max: float = 0.5,
    a_max: float = 0.5,
    omega_max: float = 1.0,
    dt: float = 0.05,
    grid: GridMap | None = None,
    waypoints: Sequence[Sequence[int]] | None = None,
    origin: Sequence[float] = (0.0, 0.0),
    meta: dict | None = None,
) -> TrajectoryResult:
    """Time-parameterised reference along a 2-D cell path.

    Parameters
    ----------
    path : sequence of (x, y)
        Cell path (e.g. ``PlanResult.path``), at least 2 distinct cells.
    cell_size : float
        Edge of a cell in metres.
    v_max, a_max, omega_max : float
        Speed (m/s), acceleration (m/s²) and turn-rate (rad/s) limits.
    dt : float
        Sample period of the output table (s).
    grid : GridMap, optional
        Map for the collision check of the curve (and densification on collision).
    waypoints : sequence of (x, y), optional
        Spline knots (cells, a subsequence of *path*); default: the line-of-sight shortcut
        of *path* when *grid* is given, else every cell.
    origin : (float, float)
        Position of the centre of cell (0, 0) in metres.
    meta : dict, optional
        Extra entries for the ``meta`` field.

    Returns
    -------
    TrajectoryResult
        Samples every *dt* within the speed, acceleration and turn-rate limits;
        ``collision_free`` says whether the curve (densified on a collision) keeps out of
        the obstacles of *grid*.

    See Also
    --------
    dmeda_ctrl.planners.base.Planner.solve : the cell path.
    save_reference_json : writes the reference for ``dmeda track``.

    Examples
    --------
    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map, planner, trajectory_from_path
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> path = planner("astar").solve(PlanningProblem(grid, (0, 0), (3, 2))).path
    >>> ref = trajectory_from_path(path, cell_size=0.5, v_max=0.5, grid=grid)
    >>> ref.waypoints                            # the line-of-sight knots, in metres
    [(0.0, 0.0), (1.5, 0.0), (1.5, 1.0)]
    >>> ref.collision_free, float(ref.v.max()), float(ref.t[-1]) == ref.duration
    (True, 0.5, True)
    """
    limits = dict(cell_size=cell_size, v_max=v_max, a_max=a_max, omega_max=omega_max, dt=dt)
    for name, value in limits.items():
        require_positive(name, value)
    dedup, knots = _path_knots(path, waypoints, grid)
    org = np.asarray(origin, dtype=float)
    pts_all = np.asarray(dedup, dtype=float) * cell_size + org
    knots, pts, s_knots, spl, collision_free = _fit_collision_free(pts_all, knots, grid, cell_size, org)
    info = dict(
        meta or {},
        **limits,
        path=[list(c) for c in dedup],
        waypoints=[list(map(int, dedup[k])) for k in knots],
    )
    return _time_parameterise(spl, s_knots[-1], v_max, a_max, omega_max, dt, pts, collision_free, info)


def _time_parameterise(
    spl,
    s_end: float,
    v_max: float,
    a_max: float,
    omega_max: float,
    dt: float,
    pts: np.ndarray,
    collision_free: bool,
    meta: dict,
) -> TrajectoryResult:
    n = max(int(math.ceil(s_end / 0.005)) + 1, 50)
    s = np.linspace(0.0, s_end, n)
    d1 = spl(s, 1)
    d2 = spl(s, 2)
    speed = np.linalg.norm(d1, axis=1)
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.maximum(speed, 1e-9) ** 3
    # arc length of the curve (the spline parameter is chord length, nearly arc length)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s))])
    ds = np.diff(arc)
    vlim = np.minimum(v_max, omega_max / np.maximum(np.abs(kappa), 1e-12))
    v = vlim.copy()
    v[0] = v[-1] = 0.0
    for i in range(1, n):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * a_max * ds[i - 1]))
    for i in range(n - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * a_max * ds[i]))
    vmid = 0.5 * (v[1:] + v[:-1])
    t_nodes = np.concatenate([[0.0], np.cumsum(ds / np.maximum(vmid, 1e-9))])
    duration = float(t_nodes[-1])
    m = max(int(math.ceil(duration / dt)) + 1, 2)
    t = np.linspace(0.0, duration, m)
    s_t = np.interp(t, t_nodes, s)
    xy = spl(s_t)
    heading = np.unwrap(np.arctan2(np.interp(s_t, s, d1[:, 1]), np.interp(s_t, s, d1[:, 0])))
    v_t = np.interp(t, t_nodes, v)
    omega_t = np.interp(s_t, s, kappa) * v_t
    dv = np.gradient(v_t, t)
    domega = np.gradient(omega_t, t)
    return TrajectoryResult(
        t=t,
        x=xy[:, 0],
        y=xy[:, 1],
        theta=heading,
        v=v_t,
        omega=omega_t,
        dv=dv,
        domega=domega,
        waypoints=[tuple(map(float, p)) for p in pts],
        collision_free=collision_free,
        length=float(arc[-1]),
        duration=duration,
        meta=dict(
            meta,
            source="dmeda_ctrl.planners.trajectory",
            collision_free=collision_free,
            length=float(arc[-1]),
        ),
    )


def save_reference_json(traj: TrajectoryResult, path: str | os.PathLike[str]) -> Path:
    """Write *traj* as a ``dmeda-reference`` JSON file, atomically.

    Parameters
    ----------
    traj : TrajectoryResult
        A time-parameterised path.
    path : path-like
        Target file.

    Returns
    -------
    Path
        The file written (complete or not at all).
    """
    return reference_table(traj).save(path)
