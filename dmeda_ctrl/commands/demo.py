"""``dmeda demo``: the whole pipeline end to end (plan → trajectory → track → analyse → FMU)."""

from __future__ import annotations

import argparse
import sys

from ..cli import emit
from . import config_from_args

HELP = "run the whole pipeline end to end and write its results into a folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda demo``."""
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (replaced atomically)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--quick", action="store_true", help="small budgets for a fast run")
    parser.add_argument(
        "--stages", metavar="LIST", default=None, help="comma-separated subset of stages to run"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> None:
    """Run :func:`dmeda_ctrl.demo.run_demo` and report where the results are."""
    from ..demo import headline, run_demo

    stages = [s.strip() for s in args.stages.split(",")] if args.stages else None
    quiet = args.json

    def progress(name: str) -> None:
        if not quiet:
            sys.stderr.write(f"dmeda demo: stage {name} ...\n")

    result = run_demo(
        args.out,
        seed=args.seed,
        quick=args.quick,
        config=config_from_args(args),
        stages=stages,
        progress=progress,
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
