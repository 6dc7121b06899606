"""``dmeda sweep``: Monte Carlo robustness study of a tracking design, and a worst-case search.

Examples::

    dmeda sweep mass=normal(20,2) friction_theta=uniform(1.5,2.5) --runs 200 --out sweep
    dmeda sweep disturbance_x=scale(0.8,1.2) inertia=uniform(0.6,1.0) --reference line \\
        --disturbance square --duration 60 --worst-case 100 --out sweep --force
    dmeda sweep mass=normal(20,2) --runs 2000 --executor dask --scheduler tcp://host:8786 --out big
"""

from __future__ import annotations

import argparse
import math
import sys

from ..cli import emit
from ..errors import ConfigError
from ..io import check_output_directory, output_directory
from . import config_from_args

HELP = "robustness study: Monte Carlo over parameter distributions (and a worst-case search)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda sweep``."""
    parser.add_argument(
        "distributions",
        nargs="+",
        metavar="NAME=DIST",
        help="parameter distributions by closed-loop parameter name: normal(mean,std), "
        "truncnormal(mean,std[,low,high]) (truncated to the parameter's physical bounds, or to "
        "[low,high] within them), uniform(low,high), scale(low,high) (factor on the nominal), "
        "loguniform(low,high); a distribution leaving the physical bounds (mass > 0, ...) is refused",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output folder (runs.csv, summary.json, plots, index.html)",
    )
    parser.add_argument("--force", action="store_true", help="replace an earlier dmeda output folder")
    parser.add_argument("--runs", type=int, default=100, metavar="N", help="number of runs (default 100)")
    parser.add_argument(
        "--sampling", default="lhs", choices=("lhs", "sobol", "random"), help="design (default lhs)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the design and the noise (default 0)")
    parser.add_argument(
        "--reference", default="circle", metavar="line|circle|PATH.json", help="reference (default circle)"
    )
    parser.add_argument(
        "--controller", default="dme-da", metavar="NAME", help="velocity controller (default dme-da)"
    )
    parser.add_argument("--disturbance", default="constant", choices=("none", "constant", "square"))
    parser.add_argument(
        "--duration", type=float, default=30.0, metavar="T", help="simulated time per run [s]"
    )
    parser.add_argument("--dt", type=float, default=1e-3, help="fixed RK4 step [s] (default 1e-3)")
    parser.add_argument("--noise", type=float, default=0.0, metavar="FRACTION", help="measurement noise")
    parser.add_argument("--delay", type=float, default=0.0, metavar="SECONDS", help="actuation delay [s]")
    parser.add_argument(
        "--torque-limit", type=float, default=None, metavar="NM", help="torque saturation [N·m]"
    )
    parser.add_argument(
        "--initial-offset", type=float, default=0.0, metavar="METRES", help="initial lateral offset"
    )
    parser.add_argument(
        "--metric",
        default="position_error_max",
        help="ranking / worst-case metric (default position_error_max)",
    )
    parser.add_argument(
        "--worst-case",
        type=int,
        default=0,
        metavar="EVALUATIONS",
        help="also search the worst case (budget; 0: no)",
    )
    parser.add_argument("--algorithm", default="pso", help="optimiser of the worst-case search (default pso)")
    parser.add_argument(
        "--executor",
        default="serial",
        choices=("serial", "thread", "process", "dask"),
        help="where runs execute",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="threads / processes of a local pool (default 2; at most one per task of 32 runs, "
        "at most DMEDA_MAX_WORKERS, 64)",
    )
    parser.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="dask.distributed scheduler (--executor dask)"
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="threads of each task's mapped simulation (default 1)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _check(args: argparse.Namespace) -> None:
    for name in ("duration", "dt", "noise", "delay", "initial_offset"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise ConfigError(f"--{name.replace('_', '-')} must be finite, got {value!r}")
    for name in ("duration", "dt"):
        if getattr(args, name) <= 0:
            raise ConfigError(f"--{name} must be > 0, got {getattr(args, name)!r}")
    for name in ("noise", "delay"):
        if getattr(args, name) < 0:
            raise ConfigError(f"--{name} must be >= 0, got {getattr(args, name)!r}")
    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    if args.worst_case < 0:
        raise ConfigError(f"--worst-case must be >= 0, got {args.worst_case}")
    if args.executor == "dask" and not args.scheduler:
        raise ConfigError("--executor dask needs --scheduler ADDRESS")


def _spec(args: argparse.Namespace):
    from ..analysis.robustness import LoopSpec
    from ..models.closed_loop import ClosedLoopOptions

    options = ClosedLoopOptions(torque_limit=args.torque_limit, delay=args.delay, noise=args.noise)
    return LoopSpec(
        config_from_args(args),
        args.reference,
        args.controller,
        args.disturbance,
        options,
        reference_span=args.duration,  # a file reference: only the samples the runs need
    )


def _text(payload: dict) -> str:
    s = payload["summary"]
    lines = [
        f"{s['runs']} runs, {s['diverged']} diverged ({100 * s['diverged_share']:.1f} %); {payload['out']}"
    ]
    for name, cut in s.get("truncated", {}).items():
        lines.append(
            f"{name}: {s['distributions'][name]}, truncated to [{cut['low']:g}, {cut['high']:g}] "
            f"(keeps {100 * cut['kept_probability']:.3g} % of the normal)"
        )
    for name in ("position_error_max", "steady_position_error_max", payload["metric"]):
        st = s["metrics"].get(name)
        if st and st["n"]:
            lines.append(
                f"{name:28s} mean {st['mean']:.4g}  p50 {st['p50']:.4g}  p95 {st['p95']:.4g}  max {st['max']:.4g}"
            )
    w = s.get("worst_case")
    if w:
        where = ", ".join(f"{k}={v:.4g}" for k, v in w["parameters"].items())
        lines.append(
            f"worst case {w['metric']} = {'diverged' if w['diverged'] else format(w['value'], '.4g')} at {where}"
        )
    return "\n".join(dict.fromkeys(lines))


def run(args: argparse.Namespace) -> int:
    """Run the study, write the output folder and report the summary."""
    _check(args)
    import dataclasses

    from ..analysis.robustness import parse_distributions, robustness_study, worst_case_search
    from ..analysis.robustness_report import write_study
    from ..analysis.robustness_tasks import TASK_RUNS, check_executor
    from ..limits import check_limit
    from ..models.batch import METRIC_NAMES
    from ..models.simulate import check_run

    check_executor(args.executor, args.workers, TASK_RUNS, args.runs)  # before any worker starts
    check_limit("workers", args.threads, f"--threads {args.threads}")
    check_output_directory(args.out, args.force)
    spec = _spec(args)
    check_run(args.duration, args.dt, "rk4", args.delay)
    loop = spec.build()
    dists = parse_distributions(args.distributions, loop)
    if args.metric not in METRIC_NAMES:
        import difflib

        close = difflib.get_close_matches(args.metric, METRIC_NAMES, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"unknown --metric {args.metric!r}{hint}")
    with output_directory(args.out, "dmeda sweep", args.force) as tmp:
        result = robustness_study(
            spec, dists, args.runs, args.duration, args.dt, args.sampling, args.seed,
            args.executor, args.workers, args.scheduler, threads=args.threads, initial_offset=args.initial_offset,
        )  # fmt: skip
        if args.worst_case:
            worst = worst_case_search(
                spec, dists, args.metric, args.worst_case, args.duration, args.dt, args.algorithm, args.seed,
                threads=args.threads, initial_offset=args.initial_offset,
            )  # fmt: skip
            result = dataclasses.replace(result, worst_case=worst)
        files = write_study(tmp, spec, result, args.metric)
    payload = {"out": str(args.out), "files": files, "metric": args.metric, "summary": result.summary()}
    emit(args, payload, lambda: _text(payload))
    if result.batch.diverged.any():
        sys.stderr.write(
            f"dmeda sweep: {int(result.batch.diverged.sum())} run(s) diverged (listed in summary.json)\n"
        )
    return 0
