"""Plan a path with DE-MMACO on a random grid, turn it into a reference and track it.

Run ``python examples/plan_and_track.py OUT_DIR``; :func:`main` returns the numbers.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from dmeda_ctrl.config import Config, ESOGains
from dmeda_ctrl.models.plots import save_figure
from dmeda_ctrl.models.reference import load_reference
from dmeda_ctrl.models.simulation import simulate
from dmeda_ctrl.models.tracking_loop import closed_loop
from dmeda_ctrl.planners import PlanningProblem, grid_map, planner, save_reference_json, trajectory_from_path
from dmeda_ctrl.planners.plot import plot_paths

__all__ = ["main"]


def main(out_dir: str | Path, show: bool = False, seed: int = 1) -> dict[str, Any]:
    """Plan on a 20x20 grid, write ``reference.json``, track it with paper and recommended ESOs.

    Parameters
    ----------
    out_dir : path-like
        Folder for ``paths.png``, ``reference.json`` and ``tracking_*.png`` (created).
    show : bool
        Show the figures interactively.
    seed : int
        Seed of the map and of the planner (one generator).

    Returns
    -------
    dict
        ``found``, ``length``, ``astar_length`` and, when a path was found, the maximum
        position error of each ESO choice.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    blocked = rng.random((20, 20)) < 0.2
    blocked[0, 0] = blocked[-1, -1] = False
    grid = grid_map(blocked, name="example")
    problem = PlanningProblem(grid, (0, 0), (19, 19))
    plan = planner("de-mmaco").solve(problem, seed=rng)
    best = planner("astar").solve(problem, seed=0)
    numbers = {"found": plan.found, "length": plan.length, "astar_length": best.length}
    if not plan.found:  # the random map happened to disconnect the corners
        return numbers
    fig = plot_paths(grid, {"DE-MMACO": plan.path, "A*": best.path}, start=(0, 0), goal=(19, 19))
    save_figure(fig, out / "paths.png")
    traj = trajectory_from_path(plan.path, cell_size=0.5, grid=grid)
    reference = load_reference(save_reference_json(traj, out / "reference.json"))
    for label, eso in (("paper", ESOGains.paper()), ("recommended", ESOGains())):
        loop = closed_loop(Config(eso=eso), reference=reference, disturbance_spec="constant")
        result = simulate(loop, duration=traj.duration + 2.0, dt=1e-3)
        result.plot(out / f"tracking_{label}.png")
        numbers[f"position_error_max_{label}"] = result.metrics.position_error_max
    if show:  # pragma: no cover - interactive use only
        import matplotlib.pyplot as plt

        plt.show()
    return numbers


if __name__ == "__main__":  # pragma: no cover
    print(main(sys.argv[1] if len(sys.argv) > 1 else "example-out"))
