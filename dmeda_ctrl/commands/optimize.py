"""``dmeda optimize``: minimise a continuous test function with DE-MMACO or a baseline.

``dmeda optimize FUNCTION --dim D --iterations N --ants M [--algorithm A] [--seed S] [--json]``
prints ``{"best", "evaluations", "history", "x_best", "algorithm", "time_s", ...}``.
Every algorithm gets the same budget of N × M objective evaluations; population-based
algorithms use M individuals per iteration (CMA-ES keeps pycma's default population).
"""

from __future__ import annotations

import argparse

from ..cli import emit
from ..errors import ConfigError
from ..limits import check_limit
from .argtypes import nonnegative_int, positive_int

HELP = "minimise a continuous test function (paper Table 1 / Fig. 7) with DE-MMACO or a baseline"

ALGORITHM_CHOICES = ("de-mmaco", "acor", "iaco", "pso", "ga", "pso-ga", "scipy-de", "cma-es", "random-search")

__all__ = ["HELP", "add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda optimize``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument(
        "function",
        metavar="FUNCTION",
        help="schwefel12, quartic, bent_cigar, discus, sphere, rastrigin, rosenbrock, ackley",
    )
    parser.add_argument("--dim", type=positive_int, default=30, help="dimension D (default 30)")
    parser.add_argument("--iterations", type=positive_int, default=500, help="iterations N (default 500)")
    parser.add_argument(
        "--ants",
        type=positive_int,
        default=50,
        help="ants / individuals per iteration M (default 50); budget = N x M evaluations",
    )
    parser.add_argument(
        "--algorithm",
        default="de-mmaco",
        metavar="NAME",
        help=f"one of {', '.join(ALGORITHM_CHOICES)} (default de-mmaco)",
    )
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default 0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _check_args(args: argparse.Namespace) -> None:
    """Every size checked against its limit before anything is allocated."""
    for name in ("dim", "iterations", "ants"):
        value = getattr(args, name)
        if value < 1:
            raise ConfigError(f"--{name} must be >= 1, got {value}")
    check_limit("population", args.dim, f"--dim {args.dim}")
    check_limit("population", args.ants * args.dim, f"--ants {args.ants} in --dim {args.dim}")
    check_limit("batch", args.iterations, f"--iterations {args.iterations} (one history entry each)")


def run(args: argparse.Namespace) -> int:
    """Run one optimisation and report it.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status 0.
    """
    from ..bench.continuous import protocol_options
    from ..optim import Termination, optimizer, problem

    _check_args(args)
    prob = problem(args.function, args.dim)
    opt = optimizer(args.algorithm, protocol_options(args.algorithm, args.ants))
    budget = args.iterations * args.ants
    res = opt.minimize(prob, Termination(max_evaluations=budget), seed=args.seed)
    d = res.to_dict()
    payload = {
        "best": d["best"],
        "evaluations": d["evaluations"],
        "history": d["history"],
        "x_best": d["x_best"],
        "algorithm": d["algorithm"],
        "time_s": d["time_s"],
        "function": prob.name,
        "dim": prob.dim,
        "iterations": args.iterations,
        "ants": args.ants,
        "budget": budget,
        "best_true": d["best_true"],
        "seed": args.seed,
    }

    def text() -> str:
        noise = f" (noise-free {res.f_true:.6g})" if prob.noisy else ""
        return (
            f"{res.algorithm} on {prob.name} (D={prob.dim}): best {res.f_best:.6g}{noise} "
            f"after {res.evaluations} evaluations, {res.iterations} iterations, {res.time_s:.2f} s"
        )

    emit(args, payload, text)
    return 0
