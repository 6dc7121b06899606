"""``dmeda track --model``: the options of a loop's step response mapped onto its track recipe.

:mod:`~dmeda_ctrl.commands.track` runs one sequence for every model (options → recipe →
run → files and report, :mod:`dmeda_ctrl.models.track_recipe`); this module holds the
``--model`` recipe's checks and mapping (:func:`model_recipe` →
:func:`~dmeda_ctrl.models.track_recipe.loop_track`) and the checks both recipes (and other
commands) share: finite options, ``--period`` and its options.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..errors import ConfigError
from ..models.track_recipe import LOOP_DURATION
from .model_options import DISCRETISATIONS, check_robot_options, model_from_args, period_settings

__all__ = ["DISCRETISATIONS", "check_period_args", "finite", "model_recipe"]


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


def _check_model_args(args: argparse.Namespace) -> float:
    """Refuse the robot's options with another model; the simulated time."""
    check_robot_options(args)
    check_period_args(args)
    if args.period is None and args.method not in (None, "rk4"):
        raise ConfigError(
            f"--method {args.method} is an option of the robot model (--model robot), not of {args.model}: "
            "a --model loop runs fixed-step RK4 (--dt)"
        )
    finite("--duration", args.duration, 0.0, strict=True)
    finite("--dt", args.dt, 0.0, strict=True)
    finite("--setpoint", args.setpoint)
    return LOOP_DURATION if args.duration is None else float(args.duration)


def model_recipe(args: argparse.Namespace) -> Any:
    """``track --model``'s recipe: the loop's step response with a disturbance, continuous or at ``--period``.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.

    Returns
    -------
    LoopTrack
        :func:`~dmeda_ctrl.models.track_recipe.loop_track` of the resolved loop.
    """
    from ..models.loop_run import InputDisturbance
    from ..models.track_recipe import loop_track

    duration = _check_model_args(args)
    if args.disturbance not in (None, "none"):
        InputDisturbance.parse(args.disturbance)  # a malformed one: one line, before the model resolves
    ml = model_from_args(args)
    sampled = period_settings(args) if args.period is not None else {}
    return loop_track(
        ml, duration=duration, dt=args.dt, setpoint=args.setpoint, disturbance=args.disturbance, **sampled
    )
