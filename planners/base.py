"""One interface for every discrete planner (problem / algorithm / termination, pymoo style).

* :class:`PlanningProblem` — a map with a validated start and goal;
* :class:`Planner` — an algorithm with frozen options; ``solve(problem, seed)`` returns a
  :class:`PlanResult` (an unreachable goal gives ``found=False``, never an exception);
* :class:`Termination` — max iterations, stagnation (iterations without improvement), time;
* :data:`PLANNERS` and :func:`planner` — the registry the CLI and the benchmarks use.

Every planner reports the *raw grid length* of its cell path (comparable with A*) and the
Euclidean length of the line-of-sight shortcut of that path (``smoothed_length``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from dmeda_ctrl.errors import ConfigError, MapError
from dmeda_ctrl.options import check_unknown, from_mapping
from dmeda_ctrl.registry import Registry
from dmeda_ctrl.rng import make_rng
from dmeda_ctrl.terminations import Stagnation, Termination

from .grid import GridMap

__all__ = [
    "PlanningProblem",
    "PlanResult",
    "Termination",
    "Planner",
    "RawPlan",
    "PLANNERS",
    "planner",
    "planner_class",
    "HEURISTICS",
    "ORACLE",
    "ORACLE_LABEL",
    "LOCAL_SEARCHES",
    "canonical_heuristic",
    "heuristic_label",
    "make_rng",
    "LENGTH_TOL",
    "stagnation_counter",
]

#: η choices of the ant planners.  From the goal's position alone (h = octile distance to
#: the goal, obstacles ignored): ``detour`` η = 1/(max(d_ij + h_j − h_i, 0) + ε), the
#: octile detour of the step (the default), and ``goal`` η = 1/(d_ij + h_j); ``local`` is
#: the paper's η = 1/d_ij; ``cost-to-go`` is the oracle (below).
HEURISTICS = ("detour", "goal", "local", "cost-to-go")
#: The oracle heuristic: exact cost-to-go from one backward whole-map Dijkstra.  It answers
#: the planning question before the colony starts, so it is never a default and every
#: table that shows it carries :data:`ORACLE_LABEL`.
ORACLE = "cost-to-go"
#: Old names accepted for a heuristic.
HEURISTIC_ALIASES = {"field": ORACLE}
#: How tables label a planner run with :data:`ORACLE`.
ORACLE_LABEL = "guided by an exact whole-map search"
#: Local searches of the ant planners (applied before the pheromone deposit).
LOCAL_SEARCHES = ("none", "window", "shortcut")

#: Algorithm name -> planner class (lazy "module:Class" entries keep importing the base cheap).
PLANNERS: Registry[type[Planner]] = Registry("planner")
PLANNERS.register(
    "astar",
    "dmeda_ctrl.planners.astar:AStarPlanner",
    aliases=("a*", "a-star"),
    help="A* with the octile heuristic (the optimum)",
)
PLANNERS.register("mmas", "dmeda_ctrl.planners.mmas:MMASPlanner", help="Max-Min Ant System")
PLANNERS.register(
    "de-mmaco",
    "dmeda_ctrl.planners.demmaco:DEMMACOPlanner",
    aliases=("demmaco",),
    help="DE-MMACO: differential evolution over MMAS parameters",
)
PLANNERS.register("iaco", "dmeda_ctrl.planners.iaco:IACOPlanner", help="improved ant colony (AS + elitism)")
PLANNERS.register(
    "pso-rrt",
    "dmeda_ctrl.planners.psorrt:PSORRTPlanner",
    aliases=("psorrt",),
    help="grid RRT with PSO-tuned bias and step",
)


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """A start/goal query on a grid; start and goal are validated (:class:`MapError`).

    Parameters
    ----------
    grid : GridMap
        The map.
    start, goal : sequence of int
        Cells in coordinates (x, y[, z]).

    Raises
    ------
    MapError
        *grid* is not a :class:`GridMap`, or a cell has the wrong dimension, lies outside
        the map or in an obstacle (the message names which).

    See Also
    --------
    planner : builds the algorithm that solves it.
    dmeda_ctrl.planners.grid.grid_map : builds the map.

    Examples
    --------
    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> problem = PlanningProblem(grid, [0, 0], (3, 2))
    >>> problem.start, problem.goal_index
    ((0, 0), 11)
    >>> PlanningProblem(grid, (1, 1), (3, 2))
    Traceback (most recent call last):
    ...
    dmeda_ctrl.errors.MapError: start (1,1) is inside an obstacle
    """

    grid: GridMap
    start: tuple[int, ...]
    goal: tuple[int, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.grid, GridMap):
            raise MapError(f"grid must be a GridMap, got {type(self.grid).__name__}")
        object.__setattr__(self, "start", self.grid.validate_cell(self.start, "start"))
        object.__setattr__(self, "goal", self.grid.validate_cell(self.goal, "goal"))

    @property
    def start_index(self) -> int:
        """Linear index of the start."""
        return self.grid.index(self.start)

    @property
    def goal_index(self) -> int:
        """Linear index of the goal."""
        return self.grid.index(self.goal)


@dataclass(frozen=True)
class PlanResult:
    """Outcome of a planner.

    Attributes
    ----------
    found : bool
        Whether a path was found (False for an unreachable goal).
    path : list of tuple
        Cells from start to goal (empty when not found).
    length : float
        Raw grid length: sum of the Euclidean step lengths of ``path`` (``inf`` if not found).
    smoothed_path : list of tuple
        Line-of-sight shortcut waypoints of ``path``.
    smoothed_length : float
        Euclidean length of ``smoothed_path``.
    time_ms : float
        Wall-clock planning time including set-up and post-processing.
    cpu_ms : float
        Process CPU time of the same span (less sensitive to other jobs on a shared machine).
    algorithm, heuristic : str
        Planner name and the heuristic it used.
    iterations : int
        Iterations run.
    history : list of float
        Best raw length after each iteration (``inf`` before the first success).
    seed : int or None
        Seed given to :meth:`Planner.solve`.
    pheromone : numpy.ndarray or None
        Final pheromone (colony planners; used for warm starts). Not in :meth:`to_dict`.
    info : dict
        Algorithm-specific numbers (e.g. expansions, tuned parameters).
    """

    found: bool
    path: list
    length: float
    smoothed_path: list
    smoothed_length: float
    time_ms: float
    algorithm: str
    heuristic: str
    iterations: int = 0
    history: list = field(default_factory=list)
    seed: int | None = None
    pheromone: np.ndarray | None = field(default=None, repr=False, compare=False)
    info: dict = field(default_factory=dict)
    cpu_ms: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``length``/``smoothed_length`` are ``None`` when not found).

        Returns
        -------
        dict[str, Any]
            Every field but ``pheromone``; cells as lists, infinite lengths as ``None``.
        """
        out = asdict(self)
        out.pop("pheromone")
        out["path"] = [list(c) for c in self.path]
        out["smoothed_path"] = [list(c) for c in self.smoothed_path]
        for key in ("length", "smoothed_length"):
            if not math.isfinite(out[key]):
                out[key] = None
        out["history"] = [h if math.isfinite(h) else None for h in self.history]
        return out


@dataclass
class RawPlan:
    """What an algorithm hands back to :meth:`Planner.solve` (linear-index path, may be empty)."""

    path: np.ndarray
    iterations: int = 0
    history: list = field(default_factory=list)
    pheromone: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    postprocessed: bool = False


class Planner:
    """Base class: subclasses set ``name``, ``Options`` and implement ``_solve``.

    Parameters
    ----------
    options : Options instance or mapping, optional
        Algorithm options (unknown keys raise :class:`ConfigError` with "did you mean").
    termination : Termination or mapping, optional
        Stopping rule; each algorithm has its own default.
    **overrides
        Option values given as keywords.
    """

    name: str = "planner"
    Options: type = object
    options: Any
    default_termination: Termination = Termination(max_iterations=100, stagnation=20)

    def __init__(
        self,
        options: Any = None,
        termination: Termination | Mapping[str, Any] | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(options, self.Options) and not overrides:
            self.options = options
        else:
            base = asdict(options) if isinstance(options, self.Options) else dict(options or {})  # type: ignore[call-overload]
            self.options = from_mapping(self.Options, base, where=f"{self.name} options", **overrides)
        if termination is None:
            termination = self.default_termination
        elif not isinstance(termination, Termination):
            termination = from_mapping(Termination, termination, where="termination")
        self.termination = termination

    @property
    def heuristic(self) -> str:
        """Name of the heuristic this planner uses."""
        return str(getattr(self.options, "heuristic", "none"))

    def _solve(
        self, problem: PlanningProblem, rng: np.random.Generator, pheromone: np.ndarray | None
    ) -> RawPlan:  # pragma: no cover - abstract
        raise NotImplementedError

    def warm_up(self) -> Planner:
        """Solve a 3x3 problem once so the compiled kernels are loaded (numba compile or cache
        load), so that a following ``solve`` measures planning, not loading. Returns self.

        Returns
        -------
        Planner
            This planner, so that ``planner("mmas").warm_up()`` chains.
        """
        from .grid import grid_map

        self.solve(PlanningProblem(grid_map(np.zeros((3, 3))), (0, 0), (2, 2)), seed=0)
        return self

    def solve(
        self,
        problem: PlanningProblem,
        seed: int | np.random.Generator | None = None,
        pheromone: np.ndarray | None = None,
    ) -> PlanResult:
        """Plan a path for *problem*.

        Parameters
        ----------
        problem : PlanningProblem
            Map, start and goal.
        seed : int or numpy.random.Generator, optional
            Seed of the run (same seed -> same result).
        pheromone : numpy.ndarray, optional
            Warm-start pheromone ``(n_cells, K)`` for colony planners (ignored by others).

        Returns
        -------
        PlanResult
            ``found=False`` (and an empty path) for an unreachable goal, never an exception;
            the same *seed* gives the same path.

        Raises
        ------
        MapError
            *problem* is not a :class:`PlanningProblem`.
        ConfigError
            *pheromone* has another shape than ``problem.grid.neighbours``.

        See Also
        --------
        planner : builds a planner by name.

        Examples
        --------
        >>> import numpy as np
        >>> from dmeda_ctrl.planners import PlanningProblem, grid_map, planner
        >>> problem = PlanningProblem(grid_map(np.zeros((4, 6))), (0, 0), (5, 3))
        >>> mmas = planner("mmas", n_ants=4)
        >>> first, again = mmas.solve(problem, seed=3), mmas.solve(problem, seed=3)
        >>> first.found, round(first.length, 3), first.path == again.path   # 3√2 + 2
        (True, 6.243, True)
        >>> walled = grid_map([[0, 1, 0]])
        >>> mmas.solve(PlanningProblem(walled, (0, 0), (2, 0)), seed=0).found
        False
        """
        if not isinstance(problem, PlanningProblem):
            raise MapError(f"solve() needs a PlanningProblem, got {type(problem).__name__}")
        grid = problem.grid
        pheromone = _checked_pheromone(grid, pheromone)
        rng = make_rng(seed)
        t0 = time.perf_counter()
        c0 = time.process_time()
        if problem.start == problem.goal:
            raw = RawPlan(np.array([problem.start_index], dtype=np.int64))
        else:
            raw = self._solve(problem, rng, pheromone)
        found = raw.path.size > 0
        cells, way_cells, length, smooth = _cleaned(grid, raw.path) if found else ([], [], math.inf, math.inf)
        elapsed = (time.perf_counter() - t0) * 1000.0
        cpu = (time.process_time() - c0) * 1000.0
        return PlanResult(
            found=found,
            path=cells,
            length=float(length),
            smoothed_path=way_cells,
            smoothed_length=smooth,
            time_ms=elapsed,
            algorithm=self.name,
            heuristic=self.heuristic,
            iterations=int(raw.iterations),
            history=[float(h) for h in raw.history],
            seed=seed if isinstance(seed, (int, np.integer)) else None,
            pheromone=raw.pheromone,
            info=dict(raw.info),
            cpu_ms=cpu,
        )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.options!r}, {self.termination!r})"


def _checked_pheromone(grid: GridMap, pheromone: np.ndarray | None) -> np.ndarray | None:
    """*pheromone* as a float array of the shape of ``grid.neighbours`` (None stays None)."""
    if pheromone is None:
        return None
    pheromone = np.asarray(pheromone, dtype=float)
    if pheromone.shape != grid.neighbours.shape:
        raise ConfigError(f"pheromone must have shape {grid.neighbours.shape}, got {pheromone.shape}")
    return pheromone


def _cleaned(grid: GridMap, path: np.ndarray) -> tuple[list, list, float, float]:
    """``(cells, smoothed cells, length, smoothed length)`` of a found raw path: its loops
    removed, then shortcut along lines of sight."""
    from .postprocess import path_length_indices, remove_loops, shortcut

    idx = remove_loops(path)
    way_cells = grid.cells(shortcut(grid, idx))
    smooth = float(sum(math.dist(a, b) for a, b in zip(way_cells[:-1], way_cells[1:])))
    return grid.cells(idx), way_cells, path_length_indices(grid, idx), smooth


#: Path-length changes below this are rounding (lengths are sums of 1, √2 and √3 times the
#: cell size): the least gain that counts as an improvement.
LENGTH_TOL = 1e-12


def stagnation_counter(term: Termination, best: float = math.inf) -> Stagnation:
    """The stagnation count of a planner run: gains larger than ``term.stagnation_tol``,
    and at least :data:`LENGTH_TOL`, count as improvements.

    Parameters
    ----------
    term : Termination
        The run's termination.
    best : float
        Best length before the first iteration (``inf``: none yet).

    Returns
    -------
    Stagnation
        A fresh count: its ``update(best)`` gives the iterations since the last gain.
    """
    return Stagnation(max(term.stagnation_tol, LENGTH_TOL), best)


def planner_class(name: str) -> type[Planner]:
    """The planner class registered under *name* (:class:`ConfigError` with "did you mean").

    Parameters
    ----------
    name : str
        A name of :data:`PLANNERS` (aliases allowed).

    Returns
    -------
    type[Planner]
        The class, not an instance: its ``Options`` and ``default_termination`` describe
        the planner.

    See Also
    --------
    planner : an instance, with options.

    Examples
    --------
    >>> from dmeda_ctrl.planners.base import planner_class
    >>> cls = planner_class("demmaco")            # an alias of "de-mmaco"
    >>> cls.name, cls.default_termination.max_evaluations
    ('de-mmaco', 400)
    """
    return PLANNERS[name]


def planner(
    name: str,
    options: Any = None,
    termination: Termination | Mapping[str, Any] | None = None,
    **overrides: Any,
) -> Planner:
    """Build the planner *name* (one of :data:`PLANNERS`) with options.

    Parameters
    ----------
    name : str
        A name of :data:`PLANNERS`.
    options : Any
        Options instance or mapping (unknown keys raise with "did you mean").
    termination : Termination | Mapping[str, Any] | None
        Stopping rule (default: the algorithm's).
    **overrides
        Option values as keywords.

    Returns
    -------
    Planner
        Ready to :meth:`~Planner.solve` any number of problems.

    Raises
    ------
    ConfigError
        An unknown planner or option name (with "did you mean") or a value out of range.

    See Also
    --------
    planner_class : the class registered under a name.
    Planner.solve : plans a path.
    PLANNERS : the names.

    Examples
    --------
    >>> from dmeda_ctrl.planners import PlanningProblem, grid_map, planner
    >>> grid = grid_map([[0, 0, 0, 0],
    ...                  [0, 1, 1, 0],
    ...                  [0, 0, 0, 0]])
    >>> p = planner("mmas", n_ants=8, heuristic="goal")
    >>> p.options.n_ants, p.termination.max_evaluations   # the default budget: 400 walks
    (8, 400)
    >>> result = p.solve(PlanningProblem(grid, (0, 0), (3, 2)), seed=1)
    >>> result.found, result.length
    (True, 5.0)
    >>> planner("mmas", n_ant=8)
    Traceback (most recent call last):
    ...
    dmeda_ctrl.errors.ConfigError: unknown option 'n_ant' in mmas options; did you mean 'n_ants'? ...
    """
    return planner_class(name)(options, termination, **overrides)


def canonical_heuristic(value: str) -> str:
    """The canonical name of an ant heuristic (aliases resolved).

    Parameters
    ----------
    value : str
        A name of :data:`HEURISTICS` or an alias (``field`` -> ``cost-to-go``).

    Returns
    -------
    str
        A name of :data:`HEURISTICS` (``field`` becomes ``cost-to-go``).

    Raises
    ------
    ConfigError
        Unknown name (with "did you mean").
    """
    value = HEURISTIC_ALIASES.get(value, value)
    if value not in HEURISTICS:
        check_unknown([value], (*HEURISTICS, *HEURISTIC_ALIASES), "heuristics")
    return value


def check_heuristic(value: str) -> str:
    """Validate an ant heuristic name; returns the canonical name (see :func:`canonical_heuristic`).

    Parameters
    ----------
    value : str
        Heuristic name.

    Returns
    -------
    str
        The canonical name.
    """
    return canonical_heuristic(value)


def check_local_search(value: str | bool) -> str:
    """Validate a local-search name (``True``/``False`` mean ``window``/``none``).

    Parameters
    ----------
    value : str or bool
        One of :data:`LOCAL_SEARCHES`.

    Returns
    -------
    str
        The name.
    """
    if isinstance(value, bool):
        return "window" if value else "none"
    if value not in LOCAL_SEARCHES:
        check_unknown([value], LOCAL_SEARCHES, "local searches")
    return str(value)


def heuristic_label(heuristic: str, local_search: str = "none") -> str:
    """Table label of a heuristic (+ local search); the oracle carries :data:`ORACLE_LABEL`.

    Parameters
    ----------
    heuristic : str
        Heuristic name (aliases allowed; ``none`` for planners without one).
    local_search : str
        Local-search name.

    Returns
    -------
    str
        E.g. ``"goal + window LS"`` or ``"cost-to-go (guided by an exact whole-map search)"``.
    """
    name = HEURISTIC_ALIASES.get(heuristic, heuristic)
    text = f"{name} ({ORACLE_LABEL})" if name == ORACLE else name
    if local_search not in ("none", "", None):
        text += f" + {local_search} LS"
    return text


def cells_of(grid: GridMap, path: Sequence[int]) -> list[tuple[int, ...]]:
    """Coordinates of a linear-index path.

    Parameters
    ----------
    grid : GridMap
        The map.
    path : sequence of int
        Linear indices.

    Returns
    -------
    list of tuple
        Cells.
    """
    return grid.cells(path)
