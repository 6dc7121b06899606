"""``dmeda analyse``: linear analysis from the command line (:ref:`model-analysis`).

Sub-commands::

    dmeda analyse observer  [--beta1 B1 --beta2 B2 | --bandwidth W] [--alpha A --delta D]
                            [--sample-time T] [--sweep-bandwidth LO:HI:N] [--simulate] [--json]
    dmeda analyse kinematic --v-ref V [--omega-ref W] [--kx --ky --ktheta] [--json]
    dmeda analyse loop      [--v-ref V] [--eso paper|recommended|config | --eso-beta1 B1 --eso-beta2 B2
                            | --eso-bandwidth W] [--coordinates acceleration|torque] [--outer-loop] [--json]
    dmeda analyse loop      [--model M] --period T [--method zoh|tustin|euler] [--form predictive|current]
                            [--delay-samples N] [--json]            (the sampled loop; the robot's too)
    dmeda analyse sampling  [--model M] [--periods LO:HI:N] [--method ...] [--form ...] [--delay-samples N]
                            [--max-phase-loss DEG] [--figure FILE] [--json]   (the robot's too)

``loop``, ``observer`` and ``sampling`` take the shared model options (:mod:`.model_options`):
``--model robot`` (the default: the paper's robot; the options above are its options) or
``--model cartpole`` / ``--model FILE.py:FUNC`` with ``--set``, ``--output``, ``--b0``,
``--controller-bandwidth`` ..., ``--x0``, ``--u0``, ``--trim``.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..cli import ArgumentParser, add_input_file, emit
from ..errors import AnalysisError
from . import config_from_args
from .analyse_sampled import add_sampled_arguments, add_sampling_parser, check_sampled_arguments
from .argtypes import finite_float, positive_float
from .model_options import (
    RobotOption,
    add_model_arguments,
    check_robot_options,
    is_robot_args,
    model_from_args,
)

HELP = "linear analysis: ESO gain study, kinematic error model, loop margins (any --model)"

#: Square-wave errors below this [m/s^2] print as "< floor" in the sweep table (the exact
#: linear error of a fast ESO falls to 1e-250 and below: no meaning at that level).
SQUARE_WAVE_PRINT_FLOOR = 1e-12


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="show tracebacks"
    )
    parser.add_argument(
        "-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="no information on stderr"
    )
    add_input_file(
        parser,
        "--config",
        metavar="FILE",
        default=argparse.SUPPRESS,
        help="TOML configuration file (sections robot, kinematic, dynamic, eso)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Sub-commands and options of ``dmeda analyse``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    sub = parser.add_subparsers(dest="analysis", metavar="ANALYSIS", parser_class=ArgumentParser)
    sub.required = True

    _add_observer_parser(sub)
    _add_kinematic_parser(sub)
    _add_loop_parser(sub)
    add_sampling_parser(sub, _common, add_model_arguments)


def _add_observer_parser(sub: Any) -> None:
    """``dmeda analyse observer``: one ESO gain choice or a bandwidth sweep."""
    p = sub.add_parser(
        "observer",
        help="ESO gains: poles, disturbance bandwidth, noise gains, square-wave error",
        description="Analyse one ESO gain choice (default: the configuration's) or sweep the "
        "bandwidth parameterisation beta1 = 2 w, beta2 = w^2 (robot); the ESO of the --model loop.",
    )
    robot = {"action": RobotOption, "type": positive_float}
    p.add_argument("--beta1", **robot, help="robot: velocity-estimate gain beta1 [1/s]")
    p.add_argument("--beta2", **robot, help="robot: disturbance-estimate gain beta2 [1/s^2]")
    p.add_argument(
        "--bandwidth",
        type=positive_float,
        help="observer bandwidth w_o [rad/s] (robot: beta1 = 2 w_o, beta2 = w_o^2; a model: its ESO re-designed)",
    )
    p.add_argument("--alpha", **robot, default=None, help="robot: fal exponent in (0, 1] (1 = linear ESO)")
    p.add_argument("--delta", **robot, default=None, help="robot: fal linear-zone half width > 0")
    p.add_argument(
        "--sample-time",
        type=positive_float,
        default=None,
        help="also check the forward-Euler discretisation with this step [s]",
    )
    p.add_argument(
        "--sweep-bandwidth",
        metavar="LO:HI:N",
        help="sweep N log-spaced bandwidths from LO to HI instead of one gain choice",
    )
    p.add_argument(
        "--simulate",
        action=RobotOption,
        nargs=0,
        default=False,
        help="robot: also run the nonlinear square-wave scenario (300 s closed-loop simulation)",
    )
    p.add_argument("--duration", **robot, default=300.0, help="robot: square-wave simulation length [s]")
    _common(p)
    add_model_arguments(p)
    p.set_defaults(_analysis=_observer)


def _add_kinematic_parser(sub: Any) -> None:
    """``dmeda analyse kinematic``: the kinematic error model."""
    p = sub.add_parser(
        "kinematic",
        help="straight-line / circle kinematic error model: poles, damping",
        description="Linearise the Kanayama law + unicycle in error coordinates at constant "
        "reference velocities (omega-ref 0: straight line).",
    )
    p.add_argument("--v-ref", type=finite_float, default=0.5, help="reference speed v_r [m/s] (default 0.5)")
    p.add_argument(
        "--omega-ref", type=finite_float, default=0.0, help="reference yaw rate w_r [rad/s] (default 0)"
    )
    p.add_argument("--kx", type=positive_float, default=None, help="longitudinal gain k_x")
    p.add_argument("--ky", type=positive_float, default=None, help="lateral gain k_y")
    p.add_argument("--ktheta", type=positive_float, default=None, help="heading gain k_theta")
    _common(p)
    p.set_defaults(_analysis=_kinematic)


def _add_loop_parser(sub: Any) -> None:
    """``dmeda analyse loop``: any closed loop broken at its control inputs (the robot's velocity loops)."""
    p = sub.add_parser(
        "loop",
        help="any closed loop broken at its control inputs: poles, margins, Ms, Mt, bandwidths",
        description="Linearise the closed loop of --model at its operating point: named A/B/C/D, "
        "poles, the stability verdict and its reason, and loop-at-a-time margins per control input. "
        "For the robot (the default): the DME-DA velocity loops on the straight line.",
    )
    robot = {"action": RobotOption}
    p.add_argument(
        "--v-ref",
        **robot,
        type=finite_float,
        default=0.5,
        help="robot: reference speed v_r [m/s] (default 0.5)",
    )
    p.add_argument(
        "--omega-ref",
        **robot,
        type=finite_float,
        default=0.0,
        help="robot: reference yaw rate [rad/s] (default 0)",
    )
    p.add_argument(
        "--eso",
        **robot,
        choices=("paper", "recommended", "config"),
        default="config",
        help="robot: observer gains (default: the configuration's)",
    )
    p.add_argument(
        "--eso-beta1", **robot, type=positive_float, help="robot: explicit beta1 (with --eso-beta2)"
    )
    p.add_argument(
        "--eso-beta2", **robot, type=positive_float, help="robot: explicit beta2 (with --eso-beta1)"
    )
    p.add_argument(
        "--eso-bandwidth", **robot, type=positive_float, help="robot: explicit observer bandwidth w_o [rad/s]"
    )
    p.add_argument(
        "--coordinates",
        **robot,
        choices=("acceleration", "torque"),
        default="acceleration",
        help="robot: cut at the decoupled control accelerations (default) or at the wheel torques",
    )
    p.add_argument(
        "--outer-loop",
        **robot,
        nargs=0,
        default=False,
        help="robot: keep the kinematic loop closed (full tracking loop)",
    )
    _common(p)
    add_model_arguments(p)
    add_sampled_arguments(p)
    p.set_defaults(_analysis=_loop)


def _observer_gains(args: argparse.Namespace, config: Any):
    from ..analysis.observer_linear import eso_gains

    base = config.eso
    alpha = base.alpha if args.alpha is None else args.alpha
    delta = base.delta if args.delta is None else args.delta
    if args.beta1 is None and args.beta2 is None and args.bandwidth is None:
        return eso_gains(base.beta1, base.beta2, alpha=alpha, delta=delta)
    return eso_gains(args.beta1, args.beta2, bandwidth=args.bandwidth, alpha=alpha, delta=delta)


def _observer_text(d: dict[str, Any]) -> str:
    poles = ", ".join(f"{re:.6g}{im:+.6g}j" if im else f"{re:.6g}" for re, im in d["poles"])
    lines = [
        f"ESO beta1={d['beta1']:g} beta2={d['beta2']:g} alpha={d['alpha']:g} delta={d['delta']:g}"
        f" (linear-zone beta2={d['linear_zone_beta2']:.6g})",
        f"poles: {poles}  ->  {'stable' if d['stable'] else 'UNSTABLE'}",
        f"damping {d['damping']:.4g}, slowest time constant {d['slowest_time_constant_s']:.4g} s, "
        f"2% settling {d['settling_time_2pct_s']:.4g} s",
        f"disturbance bandwidth {d['disturbance_bandwidth_rad_s']:.6g} rad/s "
        f"(closed form {d['disturbance_bandwidth_analytic_rad_s']:.6g})",
        f"noise gain y->z2: peak {d['noise_gain_peak']:.4g} 1/s at {d['noise_gain_peak_frequency_rad_s']:.4g} rad/s,"
        f" H2 {d['noise_gain_h2']:.4g}",
        f"square-wave error outside 2 s windows (linear): {d['square_wave_error_max_linear']:.4g} m/s^2",
    ]
    if d.get("square_wave_error_max_simulated") is not None:
        lines.append(
            f"square-wave error outside 2 s windows (simulation): {d['square_wave_error_max_simulated']:.4g} m/s^2"
        )
    lines.extend(f"note: {n}" for n in d.get("notes", []))
    return "\n".join(lines)


def _sweep_text(values: list[float], analyses: Any, recommended: float | None) -> str:
    """The sweep table: the recommended bandwidth marked, errors below the floor as "< floor"."""
    rows = ["  w_o [rad/s]  w_b [rad/s]  noise peak  noise H2  sq.err [m/s^2]  stable"]
    for w, a in zip(values, analyses):
        d = a.to_dict()
        err = d["square_wave_error_max_linear"]
        err_text = f"< {SQUARE_WAVE_PRINT_FLOOR:g}" if err < SQUARE_WAVE_PRINT_FLOOR else f"{err:.4g}"
        mark = "*" if recommended is not None and abs(w - recommended) <= 1e-9 * recommended else " "
        rows.append(
            f"{mark} {w:11.4g}  {d['disturbance_bandwidth_rad_s']:11.4g}  {d['noise_gain_peak']:10.4g}  "
            f"{d['noise_gain_h2']:8.4g}  {err_text:>14s}  {d['stable']}"
        )
    if recommended is not None:
        inside = any(abs(w - recommended) <= 1e-9 * recommended for w in values)
        rows.append(
            f"recommended w_o = {recommended:g} rad/s (smallest candidate meeting the four observer design "
            f"rules{'; marked *' if inside else '; not in this sweep'}): dmeda analyse observer --bandwidth "
            f"{recommended:g}"
        )
    rows.append(
        f"square-wave errors below {SQUARE_WAVE_PRINT_FLOOR:g} m/s^2 print as '< {SQUARE_WAVE_PRINT_FLOOR:g}'"
    )
    return "\n".join(rows)


def _observer(args: argparse.Namespace, config: Any) -> None:
    from ..analysis.observer import analyse_observer, observer_sweep, parse_sweep_range, recommend_bandwidth

    check_robot_options(args)
    if not is_robot_args(args):
        from .analyse_model import model_observer

        model_observer(args, model_from_args(args))
        return
    config = model_from_args(args).config
    if args.sweep_bandwidth is not None:
        if args.beta1 is not None or args.beta2 is not None or args.bandwidth is not None:
            raise AnalysisError("--sweep-bandwidth cannot be combined with --beta1/--beta2/--bandwidth")
        values = [float(w) for w in parse_sweep_range(args.sweep_bandwidth)]
        sweep = observer_sweep(
            values,
            alpha=config.eso.alpha if args.alpha is None else args.alpha,
            delta=config.eso.delta if args.delta is None else args.delta,
            sample_time=args.sample_time,
        )
        recommended = recommend_bandwidth(config).bandwidth
        payload = {
            "sweep": [a.to_dict() for a in sweep.analyses],
            "bandwidths_rad_s": values,
            "recommended_bandwidth_rad_s": recommended,
        }
        emit(args, payload, lambda: _sweep_text(values, sweep.analyses, recommended))
        return
    gains = _observer_gains(args, config)
    result = analyse_observer(gains, sample_time=args.sample_time)
    payload = result.to_dict()
    if args.simulate:
        from ..analysis.observer_sim import simulated_square_wave_error

        sim, _ = simulated_square_wave_error(gains, config, duration=args.duration)
        payload["square_wave_error_max_simulated"] = sim.max_outside_windows
        payload["square_wave_error_rms_simulated"] = sim.rms
    emit(args, payload, lambda: _observer_text(payload))


def _kinematic(args: argparse.Namespace, config: Any) -> None:
    import dataclasses

    import numpy as np

    from ..analysis.error_models import kinematic_error_model, straight_line_kinematic_poles
    from ..analysis.stability_analysis import stability

    k = config.kinematic
    gains = dataclasses.replace(
        k, **{n: getattr(args, n) for n in ("kx", "ky", "ktheta") if getattr(args, n) is not None}
    )
    lin = kinematic_error_model(gains, args.v_ref, args.omega_ref)
    st = stability(lin)
    payload = st.to_dict()
    payload.update(
        {
            "v_ref": args.v_ref,
            "omega_ref": args.omega_ref,
            "kx": gains.kx,
            "ky": gains.ky,
            "ktheta": gains.ktheta,
            "A": lin.A,
            "states": list(lin.state_names),
        }
    )
    if args.omega_ref == 0.0:
        cf = straight_line_kinematic_poles(gains, args.v_ref)
        payload["closed_form_poles"] = [[float(p.real), float(p.imag)] for p in cf]
    poles = ", ".join(f"{p.real:.6g}{p.imag:+.6g}j" if p.imag else f"{p.real:.6g}" for p in st.eigenvalues)
    emit(
        args,
        payload,
        lambda: (
            f"kinematic loop at v_r={args.v_ref:g} m/s, omega_r={args.omega_ref:g} rad/s "
            f"(kx={gains.kx:g}, ky={gains.ky:g}, ktheta={gains.ktheta:g})\n"
            f"poles: {poles}\nverdict: {st.verdict}; min damping {st.min_damping:.4g}; "
            f"2% settling {st.settling_time_2pct:.4g} s"
            + ("" if np.isfinite(st.settling_time_2pct) else " (not settling)")
        ),
    )


def _loop(args: argparse.Namespace, config: Any) -> None:
    from ..analysis.loops import loop_analysis
    from ..analysis.observer_linear import eso_gains
    from ..analysis.report import eso_choice

    check_robot_options(args)
    sampled = check_sampled_arguments(args)
    ml = model_from_args(args)
    if not ml.is_robot:
        from .analyse_model import model_loop
        from .analyse_sampled import sampled_loop

        (sampled_loop if sampled else model_loop)(args, ml)
        return
    config = ml.config

    if args.eso_beta1 is not None or args.eso_beta2 is not None or args.eso_bandwidth is not None:
        gains = eso_gains(args.eso_beta1, args.eso_beta2, bandwidth=args.eso_bandwidth)
    else:
        gains = eso_choice(args.eso, config)
    if sampled:
        from .analyse_sampled_robot import sampled_robot_loop

        sampled_robot_loop(args, config, gains)
        return
    res = loop_analysis(
        config,
        v_ref=args.v_ref,
        omega_ref=args.omega_ref,
        eso=gains,
        outer_loop=args.outer_loop,
        coordinates=args.coordinates,
    )
    payload = res.to_dict()

    def text() -> str:
        rows = [
            f"closed loop: {res.closed_loop.verdict}; ESO beta1={gains.beta1:g} beta2={gains.beta2:g}; "
            f"cut at {res.coordinates}{' (kinematic loop closed)' if res.outer_loop else ''}",
            "channel   GM        PM [deg]  w_gc [rad/s]  delay margin [ms]  Ms      Mt      BW(T) [rad/s]",
        ]
        for c in res.channels:
            d = c.to_dict()
            rows.append(
                f"{c.channel:8s}  {c.gain_margin:<8.4g}  {d['phase_margin_deg']:<8.4g}  "
                f"{d['gain_crossover_rad_s']:<12.4g}  {d['delay_margin_s'] * 1e3:<17.4g}  {d['Ms']:<6.4g}  "
                f"{d['Mt']:<6.4g}  {d['bandwidth_rad_s']:.4g}"
            )
        rows.extend(
            f"note: L_{c.channel} has {c.open_loop_rhp_poles} open-loop RHP pole(s): the closed loop "
            f"needs that many counter-clockwise encirclements of -1; read PM/GM with the Nyquist plot"
            for c in res.channels
            if c.open_loop_rhp_poles
        )
        rows.extend(f"note: {n}" for n in res.notes)
        return "\n".join(rows)

    emit(args, payload, text)


def run(args: argparse.Namespace) -> int:
    """Run the selected analysis and report it.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status 0.
    """
    # loop and observer read --config through the model options (a user model's TOML file)
    config = None if hasattr(args, "model") else config_from_args(args)
    args._analysis(args, config)
    return 0
