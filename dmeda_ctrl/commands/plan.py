"""``dmeda plan``: plan a path on a grid map, or run a Moving AI scenario file.

Single query::

    dmeda plan MAP --start X,Y[,Z] --goal X,Y[,Z] [--algorithm de-mmaco|mmas|iaco|pso-rrt|astar]
               [--heuristic detour|goal|local|cost-to-go] [--seed N] [--json] [--trajectory REF.json] [--plot FIG.png]

prints ``{"found", "length", "smoothed_length", "path", "time_ms", "algorithm", "heuristic", ...}``.

Scenario file::

    dmeda plan MAP --scen FILE.scen [--limit N] [--json]

prints ``{"problems", "solved", "success_rate", "mean_length_ratio", "max_length_ratio",
"median_time_ms", ...}`` with length ratio = found length / stored optimal length.  Lines
with optimal length 0 and start != goal mark an unreachable goal: they count as problems
and as solved when the planner reports ``found: false``; they (and start == goal lines)
do not enter the length ratios.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from typing import Any

from ..cli import add_input_file, add_output_file, emit
from ..errors import ConfigError
from .argtypes import nonnegative_float, nonnegative_int, parse_point, positive_float, positive_int

HELP = "plan a path on a grid map (DE-MMACO, MMAS, IACO, PSO-RRT, A*) or run a Moving AI scenario file"

ALGORITHMS = ("de-mmaco", "mmas", "iaco", "pso-rrt", "astar")

__all__ = ["HELP", "ALGORITHMS", "add_arguments", "run"]


def _point(name: str) -> Callable[[str], tuple[int, ...]]:
    def parse(text: str) -> tuple[int, ...]:
        return parse_point(text, name)

    parse.__name__ = name
    return parse


def _option(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--option must be KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    if not key.strip():
        raise argparse.ArgumentTypeError(f"--option must be KEY=VALUE, got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    except RecursionError:
        raise argparse.ArgumentTypeError(f"--option {key.strip()}: value nested too deeply") from None
    if isinstance(parsed, list):
        parsed = tuple(tuple(v) if isinstance(v, list) else v for v in parsed)
    return key.strip(), parsed


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda plan``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    add_input_file(
        parser, "map", metavar="MAP", help="map file: Moving AI .map, text grid, .npy (2-D/3-D) or PNG"
    )
    parser.add_argument("--start", type=_point("start"), help="start cell X,Y or X,Y,Z (x = column, y = row)")
    parser.add_argument("--goal", type=_point("goal"), help="goal cell X,Y or X,Y,Z")
    parser.add_argument(
        "--algorithm", "-a", choices=ALGORITHMS, default="de-mmaco", help="planner (default de-mmaco)"
    )
    parser.add_argument(
        "--heuristic",
        choices=("detour", "goal", "local", "cost-to-go", "field"),
        default=None,
        help="ant heuristic: detour (octile detour of a step; the default), goal (1/(d + octile)), "
        "local (paper, 1/d), cost-to-go (ORACLE, guided by an exact whole-map search; alias field)",
    )
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--option",
        "-o",
        type=_option,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="planner option (repeatable), e.g. -o n_ants=20",
    )
    parser.add_argument(
        "--max-iterations", type=positive_int, default=None, help="termination: iteration budget"
    )
    parser.add_argument(
        "--max-walks",
        type=positive_int,
        default=None,
        help="termination: ant walks (PSO-RRT: path constructions)",
    )
    parser.add_argument(
        "--inflate",
        type=nonnegative_float,
        default=0.0,
        metavar="R",
        help="grow obstacles by a robot radius R in cells (default 0)",
    )
    add_input_file(
        parser, "--scen", metavar="FILE", help="Moving AI scenario file to run instead of one query"
    )
    parser.add_argument(
        "--limit", type=positive_int, default=None, metavar="N", help="only the first N scenario lines"
    )
    add_output_file(
        parser, "--trajectory", metavar="FILE.json", help="write the time-parameterised reference (2-D)"
    )
    parser.add_argument(
        "--cell-size", type=positive_float, default=0.5, help="cell edge in metres for --trajectory (0.5)"
    )
    parser.add_argument(
        "--v-max", type=positive_float, default=0.5, help="speed limit m/s for --trajectory (0.5)"
    )
    parser.add_argument("--a-max", type=positive_float, default=0.5, help="acceleration limit m/s^2 (0.5)")
    parser.add_argument("--omega-max", type=positive_float, default=1.0, help="turn-rate limit rad/s (1.0)")
    add_output_file(parser, "--plot", metavar="FILE.png", help="write a figure of the map and the path")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _planner(args: argparse.Namespace) -> Any:
    from dmeda_ctrl.planners.base import planner

    options = dict(args.option)
    if args.heuristic is not None:
        if args.algorithm in ("astar", "pso-rrt"):
            raise ConfigError(f"--heuristic applies to the ant planners, not to {args.algorithm}")
        options["heuristic"] = args.heuristic
    algo = planner(args.algorithm, options)
    if args.max_iterations is not None:
        t = algo.termination
        algo.termination = dataclasses.replace(t, max_iterations=args.max_iterations)
    if args.max_walks is not None:
        algo.termination = dataclasses.replace(algo.termination, max_evaluations=args.max_walks)
    return algo


def _check_args(args: argparse.Namespace) -> None:
    """Refuse inconsistent options before anything is read or planned."""
    if args.scen and (args.start or args.goal):
        raise ConfigError("give either --scen or --start/--goal, not both")
    if not args.scen and (args.start is None or args.goal is None):
        raise ConfigError("--start and --goal are required (or --scen FILE)")
    if args.scen and (args.trajectory or args.plot):
        raise ConfigError("--trajectory and --plot apply to a single query, not to --scen")
    if args.limit is not None and not args.scen:
        raise ConfigError("--limit applies to --scen")
    if args.start is not None and args.goal is not None and len(args.start) != len(args.goal):
        raise ConfigError(f"--start {args.start} and --goal {args.goal} have different dimensions")
    if args.trajectory and args.start is not None and tuple(args.start) == tuple(args.goal):
        raise ConfigError("--start equals --goal: a path of one cell has no trajectory to write")


def run(args: argparse.Namespace) -> int:
    """Plan one query or run a scenario file, and report it.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status 0.
    """
    from dmeda_ctrl.planners.mapio import load_map

    _check_args(args)
    grid = load_map(args.map)
    if args.inflate:
        grid = grid.inflate(args.inflate)
    algo = _planner(args)
    if args.scen:
        return _run_scenarios(args, grid, algo, emit)
    return _run_single(args, grid, algo, emit)


def _run_scenarios(args: argparse.Namespace, grid: Any, algo: Any, emit: Any) -> int:
    import os

    from dmeda_ctrl.planners.benchmark import run_scenarios
    from dmeda_ctrl.planners.mapio import read_scenario

    problems = read_scenario(args.scen, map_name=os.path.basename(args.map), shape=grid.shape)
    if args.limit is not None:
        problems = problems[: args.limit]
    summary = run_scenarios(grid, problems, algo, seed=args.seed, where=args.scen)
    summary.pop("results", None)
    emit(args, summary)
    return 0


def _run_single(args: argparse.Namespace, grid: Any, algo: Any, emit: Any) -> int:
    from dmeda_ctrl.planners.base import PlanningProblem

    problem = PlanningProblem(grid, args.start, args.goal)
    algo.warm_up()
    result = algo.solve(problem, seed=args.seed)
    payload = result.to_dict()
    payload["map"] = grid.name
    payload["start"] = list(problem.start)
    payload["goal"] = list(problem.goal)
    if args.trajectory:
        if not result.found:
            raise ConfigError("no path found: cannot write --trajectory")
        from dmeda_ctrl.planners.trajectory import save_reference_json, trajectory_from_path

        traj = trajectory_from_path(
            result.path,
            cell_size=args.cell_size,
            v_max=args.v_max,
            a_max=args.a_max,
            omega_max=args.omega_max,
            grid=grid,
            waypoints=result.smoothed_path,
            meta={"map": grid.name, "algorithm": result.algorithm},
        )
        save_reference_json(traj, args.trajectory)
        payload["trajectory"] = {
            "file": args.trajectory,
            "duration": traj.duration,
            "length_m": traj.length,
            "collision_free": traj.collision_free,
        }
    if args.plot:
        from dmeda_ctrl.planners.plot import plot_paths, save_figure

        fig = plot_paths(
            grid,
            {result.algorithm: result} if result.found else {},
            problem.start,
            problem.goal,
            title=f"{grid.name}: {result.algorithm}",
            smoothed=True,
        )
        save_figure(fig, args.plot)
        payload["plot"] = args.plot

    def text() -> str:
        if not result.found:
            return f"no path from {problem.start} to {problem.goal} ({result.algorithm}, {result.time_ms:.1f} ms)"
        return (
            f"{result.algorithm} ({result.heuristic}): length {result.length:.6g}, smoothed "
            f"{result.smoothed_length:.6g}, {len(result.path)} cells, {result.time_ms:.1f} ms"
        )

    emit(args, payload, text)
    return 0
