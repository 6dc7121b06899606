"""The ``--model`` options every command shares, and their resolution into a closed loop.

:func:`add_model_arguments` adds, in one call::

    --model NAME|FILE.py:FUNC   robot (default), cartpole, or a user's model file
    --set NAME=VALUE            a parameter of the model (repeatable)
    --output NAME --control-input NAME --b0 X --controller-bandwidth W [--observer-bandwidth W]
                                close a model with linear ADRC
    --x0 NAME=VALUE --u0 NAME=VALUE [--trim]
                                the operating point (plant states / inputs), trim the control

and :func:`model_from_args` maps them (with the ``[controller]``, ``[parameters]``,
``[x0]``, ``[u0]`` tables of a user model's ``--config FILE.toml``; the command line wins)
onto :func:`dmeda_ctrl.models.entry.resolve_model`. For ``--model robot`` ``--config`` is
the robot configuration (:func:`dmeda_ctrl.config.load_config`).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..cli import finite_float, nonnegative_int, positive_float
from ..errors import ModelError
from ..models.entry import ModelLoop, model_names, resolve_model
from ..models.user_model import ControllerSpec, ModelConfig, load_model_config
from . import config_from_args

__all__ = [
    "DISCRETISATIONS",
    "add_model_arguments",
    "add_period_arguments",
    "model_from_args",
    "model_request",
    "controller_from_args",
    "is_robot_args",
    "RobotOption",
    "check_robot_options",
]


#: ``--method`` values that discretise the controller (``--period``).
DISCRETISATIONS = ("zoh", "tustin", "euler")


class RobotOption(argparse.Action):
    """An option of the robot model: stored as usual, and remembered as given.

    ``nargs=0`` makes it a flag (stores ``const``, default True). :func:`check_robot_options`
    refuses a given robot option with another ``--model``; the defaults stay the robot's.
    """

    def __init__(
        self, option_strings: Any, dest: str, nargs: Any = None, const: Any = None, **kw: Any
    ) -> None:
        if nargs == 0 and const is None:
            const = True
        super().__init__(option_strings, dest, nargs=nargs, const=const, **kw)

    def __call__(self, parser: Any, namespace: Any, values: Any, option_string: Any = None) -> None:
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)
        given = list(getattr(namespace, "_robot_options_given", ()))
        given.append(option_string or self.dest)
        namespace._robot_options_given = given


def check_robot_options(args: argparse.Namespace) -> None:
    """Refuse robot options (:class:`RobotOption`) given with a model that is not the robot.

    Parameters
    ----------
    args : argparse.Namespace

    Raises
    ------
    ModelError
        Naming the first such option.
    """
    given = getattr(args, "_robot_options_given", ())
    if given and not is_robot_args(args):
        raise ModelError(f"{given[0]} is an option of the robot model (--model robot), not of {args.model}")


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the shared model options to *parser* (one argument group).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        A command's parser (its ``--config`` option, if any, is read by :func:`model_from_args`).
    """
    g = parser.add_argument_group("model (your system)")
    g.add_argument(
        "--model",
        default="robot",
        metavar="NAME|FILE.py:FUNC",
        help=f"the system: a built-in ({', '.join(model_names())}; default robot) or FILE.py:FUNC "
        "returning a closed loop or a model",
    )
    g.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="a model parameter (repeatable)"
    )
    g.add_argument("--output", metavar="NAME", help="ADRC: the controlled state of a model")
    g.add_argument(
        "--control-input", metavar="NAME", help="ADRC: the input it drives (default: the only one)"
    )
    g.add_argument("--b0", type=finite_float, help="ADRC: nominal input gain of the channel")
    g.add_argument("--controller-bandwidth", type=positive_float, metavar="W", help="ADRC: w_c [rad/s]")
    g.add_argument(
        "--observer-bandwidth", type=positive_float, metavar="W", help="ADRC: w_o [rad/s] (default 5 w_c)"
    )
    g.add_argument(
        "--x0", action="append", default=[], metavar="NAME=VALUE", help="operating point: a plant state"
    )
    g.add_argument(
        "--u0", action="append", default=[], metavar="NAME=VALUE", help="operating point: a plant input"
    )
    g.add_argument(
        "--trim", action="store_true", help="solve the constant control input that holds --x0 at rest"
    )


def add_period_arguments(
    parser: argparse.ArgumentParser, period_help: str, method_help: str | None = None
) -> None:
    """Add ``--period T``, ``--form``, ``--delay-samples N`` (and ``--method``) of the discrete controller.

    All default to ``None`` (not given), so that a command can refuse them without
    ``--period`` (:func:`dmeda_ctrl.commands.track_model.check_period_args`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        A command's parser.
    period_help : str
        The help of ``--period`` (what the command does with the period).
    method_help : str, optional
        Given: also add ``--method zoh|tustin|euler`` with this help (a command whose
        ``--method`` means something else too adds its own).
    """
    parser.add_argument("--period", type=float, default=None, metavar="T", help=period_help)
    if method_help is not None:
        parser.add_argument("--method", choices=DISCRETISATIONS, default=None, help=method_help)
    parser.add_argument(
        "--form",
        choices=("predictive", "current"),
        default=None,
        help="with --period: the discrete observer's form (default predictive)",
    )
    parser.add_argument(
        "--delay-samples",
        type=nonnegative_int,
        default=None,
        metavar="N",
        help="with --period: computation delay of N samples (default 0)",
    )


def _pairs(items: list[str] | None, what: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not math.isfinite(number):
            raise ModelError(f"{what} must be NAME=VALUE with a finite number, got {item!r}")
        out[name] = number
    return out


def controller_from_args(args: argparse.Namespace) -> ControllerSpec:
    """The ADRC settings given on the command line (absent ones ``None``).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    ControllerSpec
        Only the options given on the command line are set.
    """
    return ControllerSpec(
        output=getattr(args, "output", None),
        control_input=getattr(args, "control_input", None),
        b0=getattr(args, "b0", None),
        controller_bandwidth=getattr(args, "controller_bandwidth", None),
        observer_bandwidth=getattr(args, "observer_bandwidth", None),
    )


def is_robot_args(args: argparse.Namespace) -> bool:
    """True if the command runs on the paper's robot (``--model robot``, the default).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    bool
        False for any other ``--model``.
    """
    return getattr(args, "model", "robot") == "robot"


def model_from_args(args: argparse.Namespace) -> ModelLoop:
    """Resolve the shared model options (:func:`~dmeda_ctrl.models.entry.resolve_model`).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of a parser set up by :func:`add_model_arguments`.

    Returns
    -------
    ModelLoop
        The closed loop and its operating point.

    Raises
    ------
    ModelError
        Bad options, a bad model file or configuration (exit status 2).
    """
    if is_robot_args(args):
        return resolve_model(
            "robot",
            controller=controller_from_args(args),
            parameters=_pairs(getattr(args, "set", None), "--set"),
            x0=_pairs(getattr(args, "x0", None), "--x0"),
            u0=_pairs(getattr(args, "u0", None), "--u0"),
            trim=bool(getattr(args, "trim", False)),
            config=config_from_args(args),
        )
    return resolve_model(args.model, **model_request(args))


def model_request(args: argparse.Namespace) -> dict[str, Any]:
    """The keywords of :func:`~dmeda_ctrl.models.entry.resolve_model` for a model other than the robot.

    The ``[controller]``, ``[parameters]``, ``[x0]``, ``[u0]`` tables of ``--config`` merged
    with the options (the command line wins): what a recipe re-resolving the loop in a
    worker process needs (:class:`~dmeda_ctrl.analysis.model_sweep.ModelLoopSpec`).

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    dict
        ``controller``, ``parameters``, ``x0``, ``u0``, ``trim``.
    """
    path: Any = getattr(args, "config", None)
    cfg = load_model_config(path) if path else ModelConfig()
    return {
        "controller": cfg.controller.merged(controller_from_args(args)),
        "parameters": {**cfg.parameters, **_pairs(getattr(args, "set", None), "--set")},
        "x0": {**cfg.x0, **_pairs(getattr(args, "x0", None), "--x0")},
        "u0": {**cfg.u0, **_pairs(getattr(args, "u0", None), "--u0")},
        "trim": bool(getattr(args, "trim", False)),
    }
