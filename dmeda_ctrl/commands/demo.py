"""``dmeda demo``: the whole pipeline end to end (plan → trajectory → track → analyse → FMU)."""

from __future__ import annotations

import argparse

from ..cli import add_output_folder, emit, info
from . import config_from_args
from .argtypes import nonnegative_int

HELP = "run the whole pipeline end to end and write its results into a folder"

__all__ = ["HELP", "add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda demo``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    add_output_folder(parser, "output folder: new or empty (or earlier dmeda output with --force)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default 0)")
    parser.add_argument("--quick", action="store_true", help="small budgets for a fast run")
    parser.add_argument(
        "--stages", metavar="LIST", default=None, help="comma-separated subset of stages to run"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> None:
    """Run :func:`dmeda_ctrl.demo.run_demo` and report where the results are.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    """
    from ..demo import headline, run_demo

    stages = [s.strip() for s in args.stages.split(",")] if args.stages else None

    def progress(name: str) -> None:
        info(args, f"dmeda demo: stage {name} ...")

    result = run_demo(
        args.out,
        seed=args.seed,
        quick=args.quick,
        config=config_from_args(args),
        stages=stages,
        progress=progress,
        force=args.force,
    )

    def text() -> str:
        lines = [f"demo finished in {result.seconds:.1f} s; results in {result.out}"]
        for name, summary in result.stages.items():
            files = ", ".join(summary.get("files", []))
            lines.append(f"  {name}: {files}" if files else f"  {name}")
            line = headline(name, summary)
            if line:
                lines.append(f"      {line}")
        lines.append(f"  summary: {result.out / 'summary.json'}")
        return "\n".join(lines)

    emit(args, result.to_dict(), text)
