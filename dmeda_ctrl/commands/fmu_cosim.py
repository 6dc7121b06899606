"""``dmeda fmu cosim FILE.fmu``'s helpers: the discrete controller of ``--period`` and ``--compare``.

Thin: :func:`discrete_controller` maps ``--period``/``--method``/``--form``/``--delay-samples``
onto :func:`~dmeda_ctrl.models.discrete_robot.discretise_dme_da` (the controller
``dmeda track --period`` runs) after the checks that need no FMU; :func:`compare_native`
runs the native counterpart of a co-simulation and measures the difference.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import FMUInputError
from .model_options import period_settings

__all__ = ["compare_native", "discrete_controller"]


def discrete_controller(args: argparse.Namespace, config: Any, step: float) -> Any:
    """``cosim --period``: the discrete DME-DA (``track --period``'s), refused before any FMU opens.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.
    config : Config
        The robot's configuration.
    step : float
        The communication step [s].

    Returns
    -------
    DiscreteDmeDa or None
        None without ``--period``.

    Raises
    ------
    FMUInputError
        Stage coupling, or a step that does not divide the period (exit 2).
    """
    if args.period is None:
        return None
    from ..fmu.sampled_block import steps_per_sample
    from ..models.discrete_robot import discretise_dme_da

    if args.coupling != "zoh":
        raise FMUInputError("--period samples the controller at communication points: --coupling zoh")
    steps_per_sample(args.period, step)
    opts = period_settings(args)
    return discretise_dme_da(
        args.period,
        opts["discretisation"],
        opts["form"],
        config=config,
        delay_samples=opts["delay_samples"],
    )


def compare_native(
    loop: Any, ctrl: Any, res: Any, step: float, me_step: float | None = None
) -> dict[str, Any]:
    """``--compare``: the native run (continuous, or with ``--period`` ``track --period``'s) and
    the largest position difference at the points both have (the samples with ``--period``).

    Parameters
    ----------
    loop : ClosedLoop
        The co-simulated loop.
    ctrl : DiscreteDmeDa or None
        The discrete controller of ``--period``.
    res : SimulationResult
        The co-simulation.
    step : float
        Its communication step [s].
    me_step : float, optional
        The ME plant's RK4 sub-step [s] (default *step*): with ``--period`` the native plant
        takes RK4 steps of that length within a sample (T / me_step of them, rounded).

    Returns
    -------
    dict
        ``native_max_position_difference`` [m] and the native ``native_position_error_max``.
    """
    import numpy as np

    duration = res.t[-1] - res.t[0]
    if ctrl is None:
        from ..models.simulation import simulate

        nat, stride = simulate(loop, duration, step, method="rk4"), 1
    else:
        from ..fmu.sampled_block import steps_per_sample
        from ..models.sampled_robot import sampled_robot_result, simulate_sampled_robot

        stride = steps_per_sample(ctrl.period, step)  # communication steps per sample
        substeps = max(1, int(round(ctrl.period / (me_step or step))))
        run = simulate_sampled_robot(loop, ctrl, duration, substeps=substeps)
        nat = sampled_robot_result(loop, ctrl, run, {})
    t, states = res.t[::stride], res.states[::stride]
    n = min(nat.t.size, t.size)
    # the points both runs have: the native fixed-step run does not shorten its last step
    same = np.abs(nat.t[:n] - t[:n]) <= 1e-9 * step
    d = nat.states[:n][same] - states[:n][same]
    return {
        "native_max_position_difference": float(np.max(np.hypot(d[:, 0], d[:, 1]))),
        "native_position_error_max": nat.metrics.position_error_max,
    }
