"""``dmeda track --model``: the options of a loop's step response mapped onto its track recipe.

:mod:`~dmeda_ctrl.commands.track` runs one sequence for every model (options → recipe →
run → files and report, :mod:`dmeda_ctrl.models.track_recipe`); this module holds the
``--model`` recipe's checks and mapping (:func:`model_recipe` →
:func:`~dmeda_ctrl.models.track_recipe.loop_track`).  :func:`finite` and
:func:`check_period_args` (shared by every command with ``--period``) are
:mod:`~dmeda_ctrl.commands.model_options`'s, re-exported here.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import ConfigError
from ..models.choices import LOOP_DURATION
from .model_options import (
    DISCRETISATIONS,
    check_loop_scenario,
    check_period_args,
    check_robot_options,
    finite,
    model_from_args,
    period_settings,
)

__all__ = ["DISCRETISATIONS", "check_period_args", "finite", "model_recipe"]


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
    check_loop_scenario(args)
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
    from ..models.track_recipe import loop_track

    duration = _check_model_args(args)
    ml = model_from_args(args)
    sampled = period_settings(args) if args.period is not None else {}
    return loop_track(
        ml, duration=duration, dt=args.dt, setpoint=args.setpoint, disturbance=args.disturbance, **sampled
    )
