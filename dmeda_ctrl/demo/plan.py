"""The planning stage of ``dmeda demo``: plan with DE-MMACO, write the figure, the plan and the reference.

Register as ``"dmeda_ctrl.demo.plan:plan_stage"``.  The stage draws a seeded
20×20 map with 20 % obstacles (start (0, 0) and goal (19, 19) connected), plans with the
default DE-MMACO — ``detour`` heuristic (the goal's position only) and the bounded-window
local search, no whole-map search — shows it beside A* (the optimum) with the honest length
ratio and both planning times, and writes

* ``map_paths.png`` — map, DE-MMACO and A* paths, shortcut waypoints;
* ``plan.json`` — both results and the map (as a text grid);
* ``reference.json`` — the time-parameterised reference of the DE-MMACO path in the
  ``dmeda-reference`` format, cell size :data:`CELL_SIZE` = 0.5 m, limits v_max 0.5 m/s,
  a_max 0.5 m/s², ω_max 1 rad/s, for the tracking stage.
"""

from __future__ import annotations

from typing import Any

from dmeda_ctrl.io import atomic_write_text, dumps_json
from dmeda_ctrl.planners.base import PlanningProblem, planner
from dmeda_ctrl.planners.benchmark import random_connected_grid
from dmeda_ctrl.planners.mapio import format_text_grid
from dmeda_ctrl.planners.plot import plot_paths, save_figure
from dmeda_ctrl.planners.trajectory import save_reference_json, trajectory_from_path

from .context import DemoContext

__all__ = ["plan_stage", "CELL_SIZE"]

#: Edge of a map cell in metres used for the demo reference.
CELL_SIZE = 0.5


def plan_stage(ctx: DemoContext) -> dict[str, Any]:
    """Run the planning stage in ``ctx.out`` (see the module docstring).

    Parameters
    ----------
    ctx : DemoContext
        Output folder and the demo's random generator.

    Returns
    -------
    dict
        Files written, lengths, the ratio to A*, planning times (DE-MMACO and A*), the
        heuristic and walks used, and the trajectory summary.
    """
    size = 20
    grid, _ = random_connected_grid((size, size), 0.20, ctx.rng)
    problem = PlanningProblem(grid, (0, 0), (size - 1, size - 1))
    seed = int(ctx.rng.integers(0, 2**31 - 1))
    best = planner("de-mmaco").warm_up().solve(problem, seed=seed)
    optimum = planner("astar").warm_up().solve(problem)
    ratio = best.length / optimum.length
    traj = trajectory_from_path(
        best.path,
        cell_size=CELL_SIZE,
        v_max=0.5,
        a_max=0.5,
        omega_max=1.0,
        grid=grid,
        waypoints=best.smoothed_path,
        meta={
            "map": "demo 20x20, 20 % obstacles",
            "algorithm": best.algorithm,
            "heuristic": best.heuristic,
            "seed": seed,
        },
    )
    fig = plot_paths(
        grid,
        {
            f"DE-MMACO ({best.heuristic} + window LS): {ratio:.3f}x A*, {best.time_ms:.0f} ms": best,
            f"A* (optimum): {optimum.time_ms:.1f} ms": optimum,
        },
        problem.start,
        problem.goal,
        title="default DE-MMACO (no whole-map search) vs A*, 20x20",
        smoothed=True,
    )
    save_figure(fig, ctx.out / "map_paths.png")
    plan = {
        "map": format_text_grid(grid).splitlines(),
        "start": list(problem.start),
        "goal": list(problem.goal),
        "de_mmaco": best.to_dict(),
        "astar": optimum.to_dict(),
        "cell_size_m": CELL_SIZE,
    }
    atomic_write_text(ctx.out / "plan.json", dumps_json(plan, indent=2) + "\n")
    save_reference_json(traj, ctx.out / "reference.json")
    return {
        "files": ["map_paths.png", "plan.json", "reference.json"],
        "reference": "reference.json",
        "length": best.length,
        "astar_length": optimum.length,
        "smoothed_length": best.smoothed_length,
        "length_ratio": ratio,
        "time_ms": best.time_ms,
        "astar_time_ms": optimum.time_ms,
        "walks": best.info.get("walks"),
        "heuristic": best.heuristic,
        "trajectory_duration_s": traj.duration,
        "trajectory_collision_free": traj.collision_free,
        "cell_size_m": CELL_SIZE,
    }
