"""dmeda_ctrl.planners: grid maps, A*, MMAS, DE-MMACO, baselines, trajectories.

Discrete planning (one interface for every algorithm)::

    from dmeda_ctrl.planners import load_map, PlanningProblem, planner
    grid = load_map("arena.map")
    result = planner("de-mmaco").solve(PlanningProblem(grid, (1, 11), (30, 40)), seed=0)
    result.length, result.smoothed_length, result.path

The default ant planners use the goal's position and the ants' neighbourhood only (the
``detour`` heuristic and a local search inside a window of radius <= 8 around the ant's
path); ``heuristic="cost-to-go"`` is the oracle guided by an exact whole-map search.

Modules: :mod:`.grid` (GridMap), :mod:`.mapio` (readers/writers, scenarios), :mod:`.astar`,
:mod:`.antwalk` (compiled ant walks), :mod:`.localsearch` (bounded-window local search), :mod:`.mmas`, :mod:`.demmaco`, :mod:`.iaco`,
:mod:`.psorrt`, :mod:`.postprocess`, :mod:`.trajectory`, :mod:`.replanning`, :mod:`.plot`,
:mod:`.benchmark`.  The continuous optimisers are in :mod:`dmeda_ctrl.optim`.
The names below are imported lazily so ``import dmeda_ctrl.planners`` stays cheap.
"""

from __future__ import annotations

from dmeda_ctrl._lazy import lazy_exports

_EXPORTS = {
    "GridMap": "grid",
    "grid_map": "grid",
    "octile_distance": "grid",
    "load_map": "mapio",
    "save_map": "mapio",
    "read_scenario": "mapio",
    "ScenarioProblem": "mapio",
    "PlanningProblem": "base",
    "PlanResult": "base",
    "Planner": "base",
    "Termination": "base",
    "PLANNERS": "base",
    "planner": "base",
    "HEURISTICS": "base",
    "ORACLE": "base",
    "ORACLE_LABEL": "base",
    "heuristic_label": "base",
    "LocalSearch": "localsearch",
    "improve_path": "localsearch",
    "walk_throughput": "benchmark",
    "astar_search": "astar",
    "cost_to_go": "astar",
    "trajectory_from_path": "trajectory",
    "save_reference_json": "trajectory",
    "TrajectoryResult": "trajectory",
    "replan_dynamic": "replanning",
    "ReplanningResult": "replanning",
    "plot_paths": "plot",
    "random_grid_benchmark": "benchmark",
    "movingai_benchmark": "benchmark",
    "grid3d_benchmark": "benchmark",
    "replanning_benchmark": "benchmark",
    "run_scenarios": "benchmark",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
