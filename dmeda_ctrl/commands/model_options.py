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
from typing import TYPE_CHECKING, Any

from ..errors import ConfigError, ModelError
from ..models.choices import FORMS as DISCRETE_FORMS
from ..models.choices import METHODS, MODEL_NAMES
from . import config_from_args
from .argtypes import finite_float, nonnegative_int, positive_float

if TYPE_CHECKING:  # models.entry and models.user_model load CasADi: imported when a command runs
    from ..models.entry import ModelLoop
    from ..models.user_model import ControllerSpec

__all__ = [
    "DEFAULT_DISCRETISATION",
    "DEFAULT_FORM",
    "DISCRETISATIONS",
    "FORMS",
    "add_model_arguments",
    "add_period_arguments",
    "period_settings",
    "model_from_args",
    "model_request",
    "controller_from_args",
    "is_robot_args",
    "RobotOption",
    "check_robot_options",
    "ROBOT_DISTURBANCE",
    "check_loop_scenario",
    "check_period_args",
    "check_robot_scenario",
    "finite",
    "robot_config",
    "robot_loop_options",
]


#: ``--method`` values that discretise the controller (``--period``), and the default.
DISCRETISATIONS = METHODS
DEFAULT_DISCRETISATION = "zoh"
#: ``--form`` values of the discrete observer, and the default.
FORMS = DISCRETE_FORMS
DEFAULT_FORM = "predictive"


#: The robot's ``--disturbance`` when none is given (a ``--model`` loop's default: no disturbance).
ROBOT_DISTURBANCE = "constant"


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
        help=f"the system: a built-in ({', '.join(MODEL_NAMES)}; default robot) or FILE.py:FUNC "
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
    parser: Any,
    period_help: str | None,
    method_help: str | bool | None = None,
    *,
    required: bool = False,
    repeat_method: bool = False,
) -> None:
    """Add ``--period T``, ``--method``, ``--form``, ``--delay-samples N`` of the discrete controller.

    The one definition every command uses (``track``, ``sweep``, ``codegen``, ``analyse loop``,
    ``analyse sampling``, ``fmu export``, ``fmu cosim``): the same names, types and help, and
    every default ``None`` (not given), so that a command can refuse them without
    ``--period`` (:func:`check_period_args`);
    :func:`period_settings` applies the defaults (:data:`DEFAULT_DISCRETISATION`,
    :data:`DEFAULT_FORM`, delay 0).  A command's own differences are the parameters.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
        Where the options go.
    period_help : str or None
        The help of ``--period`` (what the command does with the period); None: no
        ``--period`` (``analyse sampling`` sweeps the periods).
    method_help : str or bool, optional
        Given: also add ``--method zoh|tustin|euler``; True: with the standard help (the
        controller's discretisation), a string: with that help.  Not given: a command whose
        ``--method`` means something else too adds its own.
    required : bool
        ``--period`` must be given (``codegen``).
    repeat_method : bool
        ``--method`` may be repeated: a list of methods (``analyse sampling`` sweeps each).
    """
    # the options that only mean something with --period say so, where --period is optional
    pre = "with --period: " if period_help is not None and not required else ""
    if period_help is not None:
        parser.add_argument(
            "--period", type=positive_float, required=required, default=None, metavar="T", help=period_help
        )
    if method_help is True:
        method_help = (
            "a discretisation to sweep (repeatable; default all)"
            if repeat_method
            else f"{pre}the controller's discretisation, {DEFAULT_DISCRETISATION} (default), tustin or euler"
        )
    if method_help:
        parser.add_argument(
            "--method",
            choices=DISCRETISATIONS,
            default=None,
            action="append" if repeat_method else "store",
            help=method_help,
        )
    parser.add_argument(
        "--form",
        choices=FORMS,
        default=None,
        help=f"{pre}the discrete observer's form, {DEFAULT_FORM} (default) or current",
    )
    parser.add_argument(
        "--delay-samples",
        type=nonnegative_int,
        default=None,
        metavar="N",
        help=f"{pre}computation delay of N samples (default 0)",
    )


def period_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The discrete controller's options of :func:`add_period_arguments`, the defaults applied.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (a ``--method`` that is not a discretisation, e.g. the robot's
        ``rk4``, counts as not given).

    Returns
    -------
    dict
        ``period`` (None: not given), ``discretisation``, ``form``, ``delay_samples``.
    """
    method = getattr(args, "method", None)
    return {
        "period": getattr(args, "period", None),
        "discretisation": method if method in DISCRETISATIONS else DEFAULT_DISCRETISATION,
        "form": getattr(args, "form", None) or DEFAULT_FORM,
        "delay_samples": getattr(args, "delay_samples", None) or 0,
    }


def finite(name: str, value: float | None, low: float | None = None, strict: bool = False) -> None:
    """Refuse an option that is not finite or not above (or at least) *low*.

    Parameters
    ----------
    name : str
        The option (``--dt``).
    value : float or None
        Its value (None: not given, accepted).
    low : float, optional
        Lower bound.
    strict : bool
        ``value > low`` rather than ``value >= low``.

    Raises
    ------
    ConfigError
        One line naming the option.
    """
    if value is None:
        return
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if low is not None and (value <= low if strict else value < low):
        raise ConfigError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value!r}")


def check_period_args(args: argparse.Namespace) -> None:
    """Refuse ``--form``/``--delay-samples``/a discretising ``--method`` without ``--period``,
    and with it a period that is not > 0 or an integrator (rk4, cvodes) as the method.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.

    Raises
    ------
    ConfigError
        One line naming the option.
    """
    if args.period is None:
        for name, value in (("--form", args.form), ("--delay-samples", args.delay_samples)):
            if value is not None:
                raise ConfigError(f"{name} is an option of the discrete controller: it needs --period T")
        if args.method in DISCRETISATIONS:
            raise ConfigError(f"--method {args.method} discretises the controller: it needs --period T")
        return
    finite("--period", args.period, 0.0, strict=True)
    if args.method not in (None, *DISCRETISATIONS):
        raise ConfigError(
            f"--method {args.method} with --period: the method is the controller's discretisation "
            f"({', '.join(DISCRETISATIONS)}); the plant runs fixed-step RK4 at --dt"
        )


def check_robot_scenario(args: argparse.Namespace) -> None:
    """The robot's ``--setpoint``/``--disturbance`` (``track``, ``sweep``): refused, defaulted, checked.

    The robot follows ``--reference`` (no ``--setpoint``); its ``--disturbance`` is one of
    its own (``none``, ``constant`` — the default, set on *args* — ``square``), not a
    ``--model`` loop's ``NAME:KIND:AMPLITUDE[:PERIOD]``.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments (``disturbance`` is set to :data:`ROBOT_DISTURBANCE` if None).

    Raises
    ------
    ConfigError
        One line naming the option (an unknown disturbance: with "did you mean").
    """
    from ..models.disturbance import disturbance_from_spec

    if getattr(args, "setpoint", None) is not None:
        raise ConfigError("--setpoint is an option of a --model loop; the robot follows --reference")
    if args.disturbance is None:
        args.disturbance = ROBOT_DISTURBANCE
    if ":" in str(args.disturbance):
        raise ConfigError(
            f"--disturbance {args.disturbance}: NAME:KIND:AMPLITUDE[:PERIOD] is for a --model loop; "
            "the robot's are none, constant, square"
        )
    disturbance_from_spec(args.disturbance)  # an unknown name: one line, before any work


def robot_config(args: argparse.Namespace) -> Any:
    """The robot's configuration of the arguments: ``--config`` with ``--set`` on its parameters.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments (``--model robot``).

    Returns
    -------
    Config
        What ``track``, ``sweep`` … run the robot with.
    """
    return model_from_args(args).config or config_from_args(args)


def robot_loop_options(args: argparse.Namespace) -> Any:
    """The robot's closed-loop options of the arguments (``track``, ``sweep``).

    Parameters
    ----------
    args : argparse.Namespace
        ``--torque-limit``, ``--delay``, ``--noise`` and, where the command has them,
        ``--no-eso`` and ``--delay-signal``.

    Returns
    -------
    ClosedLoopOptions
        Saturation, actuation delay, measurement noise, the ESO switch, the delayed signal.
    """
    from ..models.tracking_loop import ClosedLoopOptions

    return ClosedLoopOptions(
        torque_limit=args.torque_limit,
        delay=args.delay,
        noise=args.noise,
        use_eso=not getattr(args, "no_eso", False),
        delay_signal=getattr(args, "delay_signal", None) or "torque",
    )


def check_loop_scenario(args: argparse.Namespace) -> None:
    """A ``--model`` loop's ``--setpoint`` (finite) and ``--disturbance`` (parsed), before the model resolves.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.

    Raises
    ------
    ConfigError, ModelError
        A set-point that is not finite, a malformed ``NAME:KIND:AMPLITUDE[:PERIOD]``.
    """
    from ..models.input_disturbance import InputDisturbance

    finite("--setpoint", args.setpoint)
    if args.disturbance not in (None, "none"):
        InputDisturbance.parse(args.disturbance)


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
    from ..models.user_model import ControllerSpec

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
    from ..models.entry import resolve_model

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
    from ..models.user_model import ModelConfig, load_model_config

    path: Any = getattr(args, "config", None)
    cfg = load_model_config(path) if path else ModelConfig()
    return {
        "controller": cfg.controller.merged(controller_from_args(args)),
        "parameters": {**cfg.parameters, **_pairs(getattr(args, "set", None), "--set")},
        "x0": {**cfg.x0, **_pairs(getattr(args, "x0", None), "--x0")},
        "u0": {**cfg.u0, **_pairs(getattr(args, "u0", None), "--u0")},
        "trim": bool(getattr(args, "trim", False)),
    }
