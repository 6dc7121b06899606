"""``dmeda sweep``: Monte Carlo robustness study of a tracking design, and a worst-case search.

Examples::

    dmeda sweep mass=normal(20,2) friction_theta=uniform(1.5,2.5) --runs 200 --out sweep
    dmeda sweep disturbance_x=scale(0.8,1.2) inertia=uniform(0.6,1.0) --reference line \\
        --disturbance square --duration 60 --worst-case 100 --out sweep --force
    dmeda sweep mass=normal(20,2) --runs 2000 --executor dask --scheduler tcp://host:8786 --out big
    dmeda sweep --model cartpole M=uniform(0.8,1.2) b_x=scale(0.5,2) --setpoint 0.5 \
        --disturbance F:step:0.2 --duration 5 --runs 64 --worst-case 40 --out cartpole-sweep

With ``--model`` other than ``robot`` (the default) the distributions are over the model
loop's parameters by name (their bounds from its parameter layout), every run is the step of
``dmeda track --model`` (``--setpoint``, ``--disturbance NAME:KIND:AMPLITUDE[:PERIOD]``) and
the metrics are its (``iae``, ``overshoot_percent``, ``settling_time_s``, ...); the robot's own
options (``--reference``, ``--controller``, ``--noise`` ...) are options of the robot model.
With ``--period T`` (``--method zoh|tustin|euler``, ``--form``, ``--delay-samples``) every run
is ``dmeda track [--model …] --period T``'s: the loop's ADRC controller (the robot's DME-DA)
discretised and held between samples on the continuous plant; a run the sampled loop makes
diverge is counted and listed as diverged like any other.  The robot's discrete controller
keeps the design of its configuration, so only the plant's parameters may vary.
"""

from __future__ import annotations

import argparse
import sys

from ..cli import emit
from ..errors import ConfigError
from ..io import check_output_directory, output_directory
from ..models.choices import LOOP_DURATION, ROBOT_DURATION
from .model_options import (
    RobotOption,
    add_model_arguments,
    add_period_arguments,
    check_loop_scenario,
    check_period_args,
    check_robot_options,
    check_robot_scenario,
    finite,
    is_robot_args,
    model_request,
    period_settings,
    robot_config,
    robot_loop_options,
)

HELP = "robustness study: Monte Carlo over parameter distributions (and a worst-case search)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda sweep``."""
    parser.add_argument(
        "distributions",
        nargs="+",
        metavar="NAME=DIST",
        help="parameter distributions by closed-loop parameter name (a --model loop's parameters): normal(mean,std), "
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
    _add_run_arguments(parser)
    _add_study_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_model_arguments(parser)


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """What each run simulates: the robot's scenario or a --model loop's step."""
    robot: dict = {"action": RobotOption}
    parser.add_argument(
        "--reference",
        default="circle",
        metavar="line|circle|PATH.json",
        help="robot: reference (default circle)",
        **robot,
    )
    parser.add_argument(
        "--controller",
        default="dme-da",
        metavar="NAME",
        help="robot: velocity controller (default dme-da)",
        **robot,
    )
    parser.add_argument(
        "--disturbance",
        default=None,
        metavar="none|constant|square|NAME:KIND:A[:T]",
        help="robot: none, constant (default) or square; --model: NAME:step|square|sine:AMPLITUDE[:PERIOD] "
        "on the input NAME of every run (default none)",
    )
    parser.add_argument(
        "--setpoint",
        type=float,
        default=None,
        metavar="VALUE",
        help="--model: every run steps the loop's reference to VALUE at t = 0 (default: no step)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="T",
        help=f"simulated time per run [s] (default {ROBOT_DURATION:g} for the robot, {LOOP_DURATION:g} for a --model)",
    )
    parser.add_argument("--dt", type=float, default=1e-3, help="fixed RK4 step [s] (default 1e-3)")
    add_period_arguments(
        parser,
        "run every run's controller (a --model loop's ADRC, the robot's DME-DA) discretely at sample "
        "period T [s], held between samples (ZOH) on the continuous plant, as track --period; --dt "
        "must divide T",
        True,
    )
    parser.add_argument(
        "--noise", type=float, default=0.0, metavar="FRACTION", help="robot: measurement noise", **robot
    )
    parser.add_argument(
        "--delay", type=float, default=0.0, metavar="SECONDS", help="robot: actuation delay [s]", **robot
    )
    parser.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        metavar="NM",
        help="robot: torque saturation [N·m]",
        **robot,
    )
    parser.add_argument(
        "--initial-offset",
        type=float,
        default=0.0,
        metavar="METRES",
        help="robot: initial lateral offset",
        **robot,
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="robot: threads of each task's mapped simulation (default 1)",
        **robot,
    )


def _add_study_arguments(parser: argparse.ArgumentParser) -> None:
    """The ranking metric, the worst-case search and where the runs execute."""
    parser.add_argument(
        "--metric",
        default=None,
        help="ranking / worst-case metric (default position_error_max for the robot, iae for a --model)",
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


def _check(args: argparse.Namespace) -> None:
    """The options every recipe shares (a recipe's own: :func:`_robot_spec`, :func:`_model_spec`)."""
    check_robot_options(args)
    check_period_args(args)
    finite("--duration", args.duration, 0.0, strict=True)
    finite("--dt", args.dt, 0.0, strict=True)
    finite("--noise", args.noise, 0.0)
    finite("--delay", args.delay, 0.0)
    finite("--initial-offset", args.initial_offset)
    if args.runs < 1:
        raise ConfigError(f"--runs must be >= 1, got {args.runs}")
    if args.worst_case < 0:
        raise ConfigError(f"--worst-case must be >= 0, got {args.worst_case}")
    if args.executor == "dask" and not args.scheduler:
        raise ConfigError("--executor dask needs --scheduler ADDRESS")


def _robot_spec(args: argparse.Namespace):
    """The robot's recipe (its scenario options checked as ``track``'s)."""
    from ..analysis.robustness import LoopSpec

    check_robot_scenario(args)
    if args.duration is None:
        args.duration = ROBOT_DURATION
    sampled = period_settings(args)
    return LoopSpec(
        robot_config(args),  # --config, --set on the robot's parameters
        args.reference,
        args.controller,
        args.disturbance,
        robot_loop_options(args),
        reference_span=args.duration,  # a file reference: only the samples the runs need
        period=sampled["period"],
        method=sampled["discretisation"],
        form=sampled["form"],
        delay_samples=sampled["delay_samples"],
    )


def _model_spec(args: argparse.Namespace):
    """The recipe of a --model loop (a model file by its absolute path, for workers elsewhere)."""
    import os

    from ..analysis.model_sweep import ModelLoopSpec

    check_loop_scenario(args)  # a malformed disturbance: one line, before any work
    if args.duration is None:
        args.duration = LOOP_DURATION
    model = str(args.model)
    path, sep, func = model.rpartition(":")
    if sep and path.endswith(".py") and os.path.isfile(path):
        model = f"{os.path.abspath(path)}:{func}"
    req, sampled = model_request(args), period_settings(args)
    return ModelLoopSpec(
        model,
        req["controller"],
        tuple(req["parameters"].items()),
        tuple(req["x0"].items()),
        tuple(req["u0"].items()),
        req["trim"],
        args.setpoint,
        args.disturbance,
        period=sampled["period"],
        method=sampled["discretisation"],
        form=sampled["form"],
        delay_samples=sampled["delay_samples"],
    )


def _text(payload: dict, main: tuple[str, ...]) -> str:
    s = payload["summary"]
    lines = [
        f"{s['runs']} runs, {s['diverged']} diverged ({100 * s['diverged_share']:.1f} %); {payload['out']}"
    ]
    for name, cut in s.get("truncated", {}).items():
        lines.append(
            f"{name}: {s['distributions'][name]}, truncated to [{cut['low']:g}, {cut['high']:g}] "
            f"(keeps {100 * cut['kept_probability']:.3g} % of the normal)"
        )
    for name in (*main, payload["metric"]):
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

    from ..analysis.robustness import check_metric, parse_distributions, robustness_study, worst_case_search
    from ..analysis.robustness_report import write_study
    from ..analysis.robustness_tasks import TASK_RUNS, check_executor
    from ..limits import check_limit
    from ..models.simulation import check_run

    check_executor(args.executor, args.workers, TASK_RUNS, args.runs)  # before any worker starts
    check_limit("workers", args.threads, f"--threads {args.threads}")
    check_output_directory(args.out, args.force)
    spec = _robot_spec(args) if is_robot_args(args) else _model_spec(args)  # the one choice: the recipe
    check_run(args.duration, args.dt, "rk4", args.delay)
    loop = spec.build()
    dists = parse_distributions(args.distributions, loop)
    if args.metric is None:
        args.metric = spec.default_metric
    check_metric(spec, args.metric)
    spec.check_runs(args.duration, args.dt, list(dists))  # times, disturbance input, the discrete controller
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
    emit(args, payload, lambda: _text(payload, spec.summary_metrics))
    if result.batch.diverged.any():
        sys.stderr.write(
            f"dmeda sweep: {int(result.batch.diverged.sum())} run(s) diverged (listed in summary.json)\n"
        )
    return 0
