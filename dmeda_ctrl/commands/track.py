"""``dmeda track``: closed-loop tracking of a reference with DME-DA or a baseline controller.

Examples::

    dmeda track --reference circle --controller dme-da --json
    dmeda track --reference line --disturbance square --duration 300 --eso-beta1 160 --eso-beta2 110
    dmeda track --reference plan.json --noise 0.2 --seed 1 --plot tracking.png
    dmeda track --model cartpole --setpoint 0.5 --disturbance F:step:0.2 --csv run.csv --json
    dmeda track --model motor.py:motor --output theta --b0 50 --controller-bandwidth 20 \
        --setpoint 1 --disturbance load:square:0.1:2
    dmeda track --model cartpole --setpoint 0.5 --period 0.01 --dt 2e-3 --method tustin
    dmeda track --reference line --period 2e-3 --dt 1e-3 --delay-samples 1

With ``--model`` other than ``robot`` (the default) the loop of the model
(:func:`dmeda_ctrl.models.entry.resolve_model`) runs from its operating point with the
reference stepped to ``--setpoint`` at t = 0 and a ``--disturbance NAME:KIND:AMPLITUDE[:PERIOD]``
on one of its inputs (:func:`dmeda_ctrl.models.loop_run.simulate_loop`); the robot's own
options (``--reference``, ``--controller``, the ESO gains ...) are options of the robot model.
``--period T`` runs the controller in discrete time, held between samples on the continuous
plant (:func:`dmeda_ctrl.models.sampled_loop.simulate_sampled_loop`; the robot's DME-DA:
:func:`dmeda_ctrl.models.sampled_robot.simulate_sampled_robot`), with the same outputs.

One code path for every model: :func:`run` maps the options onto a track recipe — the
robot's (:func:`robot_recipe` → :func:`dmeda_ctrl.models.robot_track.robot_track`) or a
loop's (:func:`~dmeda_ctrl.commands.track_model.model_recipe` →
:func:`dmeda_ctrl.models.track_recipe.loop_track`) — runs it, and writes what its
:class:`~dmeda_ctrl.models.track_recipe.TrackResult` gives (CSV, JSON, figure, text).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from typing import Any

from ..cli import add_input_file, add_output_file, emit
from ..config import ESOGains
from ..errors import ConfigError
from ..limits import check_limit
from ..models.choices import ROBOT_DURATION as _DEFAULT_DURATION
from .argtypes import nonnegative_int
from .model_options import (
    DISCRETISATIONS,
    RobotOption,
    add_model_arguments,
    add_period_arguments,
    check_period_args,
    check_robot_scenario,
    is_robot_args,
    period_settings,
    robot_config,
    robot_loop_options,
)
from .model_options import finite as _finite
from .track_model import model_recipe

HELP = "simulate closed-loop trajectory tracking (DME-DA or a baseline) and report the errors"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda track``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    _add_scenario_arguments(parser)
    _add_eso_arguments(parser)
    _add_run_arguments(parser)
    add_model_arguments(parser)
    parser.add_argument(
        "--setpoint",
        type=float,
        default=None,
        metavar="VALUE",
        help="--model: step of the loop's reference to VALUE at t = 0 (default: no step)",
    )


def _add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """Reference, controller, duration, disturbance, noise, delay and saturation."""
    add_input_file(
        parser,
        "--reference",
        default="circle",
        action=RobotOption,
        metavar="line|circle|PATH.json",
        help="reference trajectory (default: circle)",
    )
    parser.add_argument(
        "--controller",
        default="dme-da",
        action=RobotOption,
        metavar="NAME",
        help="velocity controller: dme-da (default), pso-ga-pid, aco-nn, ga-smc",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="T",
        help=f"simulated time [s] (default: a file reference's duration, else {_DEFAULT_DURATION:g})",
    )
    parser.add_argument(
        "--disturbance",
        default=None,
        metavar="none|constant|square|NAME:KIND:A[:T]",
        help="robot: none, the paper's constant disturbance (default), or constant + the "
        "±10 m/s² / 100 s square wave on the v channel; --model: NAME:step|square|sine:AMPLITUDE[:PERIOD] "
        "on the input NAME (the control input's disturbance enters the plant)",
    )
    parser.add_argument(
        "--noise",
        type=float,
        default=0.0,
        action=RobotOption,
        metavar="FRACTION",
        help="multiplicative uniform noise on the measured velocities (e.g. 0.2)",
    )
    parser.add_argument(
        "--delay",
        type=float,
        default=0.0,
        action=RobotOption,
        metavar="SECONDS",
        help="actuation delay [s] (exact shift register with --method rk4)",
    )
    parser.add_argument(
        "--delay-signal",
        choices=("torque", "command"),
        default=None,
        action=RobotOption,
        help="what --delay acts on: the wheel torques (default) or the kinematic "
        "velocity command on its way to the velocity controller (needs --delay)",
    )
    parser.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        action=RobotOption,
        metavar="NM",
        help="wheel torque saturation [N·m] (default: none)",
    )


def _add_eso_arguments(parser: argparse.ArgumentParser) -> None:
    """The observer's gains (or bandwidth) and its switch."""
    robot: dict[str, Any] = {"action": RobotOption, "default": None}
    parser.add_argument("--eso-beta1", type=float, metavar="B1", help="ESO gain β1", **robot)
    parser.add_argument("--eso-beta2", type=float, metavar="B2", help="ESO gain β2", **robot)
    parser.add_argument(
        "--eso-bandwidth",
        type=float,
        **robot,
        metavar="W",
        help="ESO bandwidth ω_o [rad/s]: β1 = 2ω_o, β2 = ω_o²",
    )
    parser.add_argument(
        "--no-eso", action=RobotOption, nargs=0, default=False, help="disable the ESO compensation"
    )


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Initial offset, integration, seed and the outputs."""
    parser.add_argument(
        "--initial-offset",
        type=float,
        default=0.0,
        action=RobotOption,
        metavar="METRES",
        help="initial lateral offset from the reference, positive to the left",
    )
    parser.add_argument(
        "--dt", type=float, default=1e-3, help="fixed step / output interval [s] (default 1e-3)"
    )
    parser.add_argument(
        "--method",
        choices=("rk4", "cvodes", *DISCRETISATIONS),
        default=None,
        help="robot: rk4 compiled fixed step (fast, default) or cvodes adaptive (accurate); "
        "with --period: the controller's discretisation zoh (default), tustin or euler",
    )
    add_period_arguments(
        parser,
        "run the controller (a --model loop's ADRC, the robot's DME-DA) discretely at sample "
        "period T [s], held between samples (ZOH) on the continuous plant; --dt must divide T",
    )
    parser.add_argument(
        "--seed",
        type=nonnegative_int,
        default=0,
        action=RobotOption,
        help="seed of the measurement noise (default 0)",
    )
    add_output_file(
        parser, "--plot", metavar="FILE", default=None, help="write the tracking figure (PNG/SVG/PDF)"
    )
    add_output_file(parser, "--csv", metavar="FILE", default=None, help="write the time series as CSV")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _reference_duration(spec: str) -> float | None:
    """Duration of a reference file (``None`` for a built-in reference or a missing file)."""
    import os

    if spec in ("line", "circle") or not os.path.exists(spec):
        return None
    from ..reference_table import ReferenceTable

    return ReferenceTable.load(spec).duration


def _check_args(args: argparse.Namespace) -> None:
    """Refuse bad or inconsistent options, and runs over the sample limit, before any work."""
    _finite("--duration", args.duration, 0.0, strict=True)
    _finite("--noise", args.noise, 0.0)
    _finite("--delay", args.delay, 0.0)
    _finite("--torque-limit", args.torque_limit, 0.0, strict=True)
    _finite("--eso-beta1", args.eso_beta1, 0.0, strict=True)
    _finite("--eso-beta2", args.eso_beta2, 0.0, strict=True)
    _finite("--eso-bandwidth", args.eso_bandwidth, 0.0, strict=True)
    _finite("--initial-offset", args.initial_offset)
    _finite("--dt", args.dt, 0.0, strict=True)
    if (args.eso_beta1 is None) != (args.eso_beta2 is None):
        raise ConfigError("--eso-beta1 and --eso-beta2 must be given together")
    if args.eso_bandwidth is not None and args.eso_beta1 is not None:
        raise ConfigError("give either --eso-beta1/--eso-beta2 or --eso-bandwidth, not both")
    if args.delay_signal is not None and not args.delay > 0:
        raise ConfigError("--delay-signal needs --delay SECONDS > 0: without a delay it acts on nothing")
    if args.noise > 0 and args.method == "cvodes":
        raise ConfigError("--noise needs --method rk4 (noise is sampled per fixed step)")
    duration, what = args.duration, "" if args.duration is None else f"--duration {args.duration:g} s"
    if duration is None:
        duration, what = _reference_duration(str(args.reference)), "the reference's"
    if duration is None:
        duration, what = _DEFAULT_DURATION, "the default"
    if args.duration is None:
        what = f"{what} {duration:g} s"
    if args.dt >= duration:
        raise ConfigError(f"--dt {args.dt:g} s must be smaller than the simulated time ({what})")
    if args.delay >= duration:
        raise ConfigError(f"--delay {args.delay:g} s must be smaller than the simulated time ({what})")
    check_limit("samples", duration / args.dt, f"{what} at --dt {args.dt:g} s")


def _config(args: argparse.Namespace):
    config = robot_config(args)  # --config, --set on the robot's parameters
    eso = config.eso
    if args.eso_bandwidth is not None:
        eso = ESOGains.from_bandwidth(args.eso_bandwidth, alpha=eso.alpha, delta=eso.delta)
    elif args.eso_beta1 is not None:
        eso = ESOGains(beta1=args.eso_beta1, beta2=args.eso_beta2, alpha=eso.alpha, delta=eso.delta)
    return dataclasses.replace(config, eso=eso)


def _check_robot_period_args(args: argparse.Namespace) -> None:
    """The robot with ``--period``: the discrete DME-DA; refuse what it does not model."""
    refused = (
        (
            "--controller " + str(args.controller),
            args.controller != "dme-da",
            "the discrete controller is DME-DA",
        ),
        ("--no-eso", bool(args.no_eso), "the discrete DME-DA always compensates with its ESO"),
        ("--noise", bool(args.noise), "the discrete run has no measurement noise"),
        ("--delay", bool(args.delay) or args.delay_signal is not None, "use --delay-samples N"),
    )
    for name, bad, why in refused:
        if bad:
            raise ConfigError(f"{name} is not an option of --period ({why})")


def robot_recipe(args: argparse.Namespace) -> Any:
    """The robot's recipe: its options checked and mapped onto :func:`~dmeda_ctrl.models.robot_track.robot_track`.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.

    Returns
    -------
    RobotTrack
        Continuous, or with ``--period`` the discrete DME-DA.
    """
    from ..models.robot_track import robot_track

    check_robot_scenario(args)
    check_period_args(args)
    sampled: dict[str, Any] = {}
    if args.period is not None:
        _check_robot_period_args(args)
        sampled = period_settings(args)  # --method is the discretisation here
    args.method = "rk4" if sampled else (args.method or "rk4")  # the plant's integrator with --period
    _check_args(args)
    return robot_track(
        _config(args),
        args.reference,
        args.controller,
        args.disturbance,
        robot_loop_options(args),
        duration=args.duration,
        dt=args.dt,
        method=args.method,
        seed=args.seed,
        initial_offset=args.initial_offset,
        **sampled,
    )


def run(args: argparse.Namespace) -> int:
    """Track: one sequence for every model (options → recipe → run → files and report).

    The recipe is the robot's (:func:`robot_recipe`) or a ``--model`` loop's
    (:func:`~dmeda_ctrl.commands.track_model.model_recipe`); bad input raises while it is
    built, before any simulation (exit 2).  A diverged run
    (:class:`~dmeda_ctrl.errors.DivergenceError`) exits 1 with one line on stderr, writes no
    plot or CSV, and with ``--json`` still prints one JSON object (``"diverged": true``, the
    reason and the time).
    """
    start = time.perf_counter()
    recipe = robot_recipe(args) if is_robot_args(args) else model_recipe(args)
    result = recipe.run()
    if result.diverged:
        failed = dict(result.to_dict(), wall_time_s=time.perf_counter() - start)
        if args.json:
            emit(args, failed)
        sys.stderr.write(f"dmeda track: error: {result.error}\n")
        return 1
    payload: dict[str, Any] = dict(result.to_dict(), **result.write(plot=args.plot, csv=args.csv))
    payload["wall_time_s"] = time.perf_counter() - start
    emit(args, payload, lambda: result.text(payload))
    return 0
