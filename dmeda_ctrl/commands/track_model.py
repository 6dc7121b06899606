"""``dmeda track --model``: a loop's step response with a disturbance, continuous or sampled.

The ``--model`` half of :mod:`~dmeda_ctrl.commands.track` (which runs the robot) and the
pieces both halves share: the checks of ``--period`` and its options, and the report of a
diverged run.  With ``--period T`` the loop's ADRC controller runs in discrete time
(:func:`dmeda_ctrl.models.sampled_loop.simulate_sampled_loop`), otherwise in continuous time
(:func:`dmeda_ctrl.models.loop_run.simulate_loop`); both give the same report, CSV and plot.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from ..cli import emit
from ..errors import ConfigError, DivergenceError
from .model_options import DISCRETISATIONS, check_robot_options, model_from_args, period_settings

__all__ = ["DISCRETISATIONS", "check_period_args", "diverged", "finite", "run_model"]

#: Simulated time of a ``--model`` loop without ``--duration`` [s].
_DEFAULT_MODEL_DURATION = 10.0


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


def diverged(args: argparse.Namespace, settings: dict, exc: DivergenceError, start: float) -> int:
    """Exit 1 for a diverged run: one line on stderr, the JSON (``"diverged": true``), no files.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments (``--json``).
    settings : dict
        The run's settings, reported with the failure.
    exc : DivergenceError
        The failure.
    start : float
        ``time.perf_counter()`` at the start of the run.

    Returns
    -------
    int
        1.
    """
    failed = dict(settings, diverged=True, reason=exc.reason, diverged_at_s=exc.t, error=str(exc))
    failed["wall_time_s"] = time.perf_counter() - start
    if getattr(args, "json", False):
        emit(args, failed)
    sys.stderr.write(f"dmeda track: error: {exc}\n")
    return 1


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
    return _DEFAULT_MODEL_DURATION if args.duration is None else float(args.duration)


def _model_text(payload: dict) -> str:
    def fmt(key: str, unit: str = "") -> str:
        v = payload.get(key)
        return "n/a" if v is None else f"{v:.6g}{unit}"

    head = (
        f"{payload['model']}: {payload['output']} to set-point {payload['setpoint']:g} for "
        f"{payload['duration']:g} s (disturbance {payload['disturbance'] or 'none'})"
    )
    lines = [
        head,
        f"rise time          {fmt('rise_time_s', ' s')}",
        f"settling time (2%) {fmt('settling_time_s', ' s')}",
        f"overshoot          {fmt('overshoot_percent', ' %')}",
        f"IAE / ITAE         {fmt('iae')} / {fmt('itae')}",
        f"control effort     {fmt('control_effort')} (peak {fmt('control_peak')})",
        f"estimation error   {fmt('estimation_error_max')} (peak, total disturbance)",
    ]
    if payload.get("period") is not None:
        lines.insert(
            1,
            f"discrete controller: {payload['discretisation']} {payload['form']} observer at T = "
            f"{payload['period']:g} s, delay {payload['delay_samples']} samples "
            f"(largest observer |pole| {payload['observer_poles_max']:.4g})",
        )
    return "\n".join(lines + [f"{k}: {payload[k]}" for k in ("plot", "csv") if payload.get(k)])


def run_model(args: argparse.Namespace) -> int:
    """``track --model``: the loop's step response with a disturbance, continuous or at ``--period``.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.

    Returns
    -------
    int
        0, or 1 for a diverged run (its JSON, no files).
    """
    from ..models.loop_run import InputDisturbance, simulate_loop
    from ..models.sampled_loop import simulate_sampled_loop

    duration = _check_model_args(args)
    given = args.disturbance not in (None, "none")
    disturbance = InputDisturbance.parse(args.disturbance) if given else None
    start = time.perf_counter()
    ml = model_from_args(args)
    settings = dict(
        model=ml.name, setpoint=args.setpoint, disturbance=args.disturbance, duration=duration, dt=args.dt
    )
    if args.period is not None:
        settings.update(period_settings(args))
    try:
        if args.period is None:
            result = simulate_loop(ml, duration, args.dt, setpoint=args.setpoint, disturbance=disturbance)
        else:
            result = simulate_sampled_loop(
                ml,
                duration,
                args.dt,
                args.period,
                method=settings["discretisation"],
                form=settings["form"],
                delay_samples=settings["delay_samples"],
                setpoint=args.setpoint,
                disturbance=disturbance,
            )
    except DivergenceError as exc:
        return diverged(args, settings, exc, start)
    payload: dict[str, Any] = dict(result.to_dict(), diverged=False)
    if args.plot:
        result.plot(args.plot)
        payload["plot"] = str(args.plot)
    if args.csv:
        result.save_csv(args.csv)
        payload["csv"] = str(args.csv)
    payload["wall_time_s"] = time.perf_counter() - start
    emit(args, payload, lambda: _model_text(payload))
    return 0
