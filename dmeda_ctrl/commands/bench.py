"""``dmeda bench``: reproduce the paper's Table 1, Figs. 7–11 and Table 2 (plus performance suites).

Examples::

    dmeda bench all --out bench-out                  # full budgets, 20 repeats, 2 local processes
    dmeda bench all --quick --out /tmp/bench-quick   # every experiment with tiny budgets
    dmeda bench table2 --runs 5 --seed 3 --out t2
    dmeda bench fig10 --executor dask --scheduler tcp://10.0.0.5:8786 --out f10

The folder gets ``summary.md``, ``index.html`` (self-contained), the figures
(``fig7_convergence.png`` …), ``tables/*.csv``, ``raw/*_runs.csv`` and ``results.json``;
it is written as a whole when the run succeeds (a new or empty folder, or earlier dmeda output
with ``--force``; never a folder holding other files).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..cli import add_output_folder, emit, info
from ..errors import ConfigError
from ..io import check_output_directory
from ..limits import check_limit
from .argtypes import nonnegative_int, positive_int

HELP = "reproduce the paper's tables and figures (Table 1, Figs. 7-11, Table 2) beside the paper's numbers"

CHOICES = (
    "all",
    "table1",
    "table2",
    "fig7",
    "fig8",
    "fig9",
    "fig10",
    "fig11",
    "speed",
    "planning",
    "fmu",
    "codegen",
    "model",
    "report",
    "sampling",
)

__all__ = ["HELP", "CHOICES", "add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda bench``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument(
        "experiments",
        nargs="+",
        choices=CHOICES,
        metavar="EXPERIMENT",
        help=f"one or more of {', '.join(CHOICES)}",
    )
    add_output_folder(parser, "output folder: new or empty (or earlier dmeda output with --force)")
    parser.add_argument("--quick", action="store_true", help="tiny budgets (smoke test of every experiment)")
    parser.add_argument(
        "--runs",
        type=positive_int,
        default=None,
        metavar="N",
        help="repeats of the repeated experiments, >= 2 (default: the paper's 20, Fig. 7 at most 5; "
        "with --quick: 2)",
    )
    parser.add_argument(
        "--seed", type=nonnegative_int, default=0, metavar="S", help="master seed (default 0)"
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        metavar="N",
        help="local worker processes (default 2; 1 = serial)",
    )
    parser.add_argument(
        "--executor",
        choices=("process", "dask"),
        default="process",
        help="process: local pool (default); dask: a dask.distributed cluster",
    )
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="dask scheduler address (with --executor dask)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _text(run: Any) -> str:
    lines = [f"dmeda bench: {', '.join(r.name for r in run.results)} in {run.seconds:.1f} s -> {run.out}"]
    for r in run.results:
        lines.append(f"  {r.name:<9} {r.seconds:7.1f} s  {r.title}")
    lines.append(f"summary: {run.out / 'summary.md'}   html: {run.out / 'index.html'}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the selected experiments and write the report folder.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status 0.
    """
    from ..bench.experiments import run_bench
    from ..bench.runner import Executor

    if getattr(args, "config", None):
        raise ConfigError(
            "dmeda bench reproduces the paper with the default configuration; "
            "--config is not supported here (use dmeda track/report for other settings)"
        )
    if args.runs is not None and args.runs < 2:
        raise ConfigError(f"--runs must be >= 2, got {args.runs}")
    if args.executor == "dask" and not args.scheduler:
        raise ConfigError("--executor dask needs --scheduler ADDRESS")
    if args.scheduler and args.executor != "dask":
        raise ConfigError("--scheduler needs --executor dask")
    if args.runs is not None:
        check_limit("batch", args.runs, f"--runs {args.runs}")
    check_limit("workers", args.workers, f"--workers {args.workers}")
    check_output_directory(args.out, args.force)  # before any worker starts
    show = not args.json and not getattr(args, "quiet", False) and sys.stderr.isatty()

    def progress(name: str) -> None:
        if show:
            info(args, f"[dmeda bench] {name} ...")

    with Executor(args.executor, args.workers, args.scheduler, progress=show) as ex:
        result = run_bench(
            args.experiments,
            args.out,
            quick=args.quick,
            runs=args.runs,
            seed=args.seed,
            executor=ex,
            progress=progress,
            force=args.force,
        )
    emit(args, result.to_dict(), lambda: _text(result))
    return 0
