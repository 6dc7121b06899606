"""``dmeda fmu``: export, validate, simulate and co-simulate FMUs.

::

    dmeda fmu export --kind plant|closed-loop|controller [--fmi 3|2] [--interface me|cs]
                     [--reference line|circle|FILE] --out FILE.fmu
    dmeda fmu export --model FILE.py:FUNC [--fmi 3|2] [--interface me|cs] --out FILE.fmu
    dmeda fmu export --model NAME|FILE.py:FUNC --kind plant|closed-loop|controller [--output ... --b0 ...]
                     --out FILE.fmu
    dmeda fmu export [--model NAME|FILE.py:FUNC] --kind controller --period T [--method zoh|tustin|euler]
                     [--form predictive|current] [--delay-samples N] [--fmi 3|2] --out FILE.fmu
    dmeda fmu validate FILE.fmu [--json]
    dmeda fmu simulate FILE.fmu [--interface me|cs] [--duration T] [--step H] [--solver CVode|Euler]
                                [--tolerance TOL] [--timeout S] [--set NAME=VALUE ...] [--csv F] [--json]
    dmeda fmu cosim FILE.fmu [--duration T] [--step H] [--reference ...] [--map NAME=FMUNAME ...]
                             [--solver rk4|cvode] [--tolerance TOL] [--me-step H] [--timeout S] [--json]
                             [--period T [--method zoh|tustin|euler] [--form ...] [--delay-samples N]]
    dmeda fmu cosim --system FILE.toml|.ssd|.ssp [--duration T] [--step H] [--order ...] [--record PATTERN ...]
                    [--csv FILE.csv|.npz|.mat] [--plot FILE.png|.svg] [--out DIR [--force]]
                    [--export-ssp OUT.ssp [--export-ssp-flat]] [--json]
"""

from __future__ import annotations

import argparse
from typing import Any

from ..cli import ArgumentParser, _common_options, add_output_file, emit
from ..errors import FMUInputError
from . import config_from_args
from .argtypes import nonnegative_float, positive_float
from .fmu_cosim import compare_native, discrete_controller
from .fmu_system import check_result_file, output_arguments, run_system, show_value, write_csv
from .model_options import (
    RobotOption,
    add_model_arguments,
    add_period_arguments,
    check_period_args,
    check_robot_options,
    controller_from_args,
    is_robot_args,
    model_from_args,
    period_settings,
)

HELP = "export the plant / closed loop as FMUs, validate, simulate and co-simulate them"

__all__ = ["HELP", "add_arguments", "run"]

#: Default wall-time limit of ``dmeda fmu simulate`` [s] (``--timeout 0`` lifts it).
DEFAULT_SIMULATE_TIMEOUT = 300.0


def _pairs(items, what: str) -> dict[str, str]:
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise FMUInputError(f"{what} must be NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``export``, ``validate``, ``simulate`` and ``cosim`` actions to *parser*.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The ``dmeda fmu`` parser.
    """
    common = _common_options()
    sub = parser.add_subparsers(dest="fmu_command", metavar="ACTION", parser_class=ArgumentParser)
    sub.required = True

    p = sub.add_parser(
        "export",
        parents=[common],
        help="write a validated FMU (atomically)",
        description="Export the robot's plant, its closed loop (with the planned reference) or its "
        "controller — or your own model (--model) — as an FMI 3.0 or 2.0 FMU, Model Exchange or "
        "Co-Simulation, checked with FMPy's validation before it is written.",
    )
    p.add_argument(
        "--kind",
        choices=("plant", "closed-loop", "controller", "model"),
        default=None,
        help="what to export (default: plant; 'model' with --model FILE.py:FUNC: what FUNC returns, "
        "as it is); with --model, plant = your model, closed-loop = its ADRC loop (inputs: the "
        "reference and the other inputs), controller = the ADRC controller alone (inputs y, r; output u)",
    )
    add_model_arguments(p)
    p.add_argument("--fmi", type=int, choices=(3, 2), default=3, help="FMI version 3.0 (default) or 2.0")
    p.add_argument(
        "--interface",
        choices=("me", "cs"),
        default=None,
        help="me: Model Exchange, cs: Co-Simulation (default: me for --fmi 3, cs for --fmi 2)",
    )
    p.add_argument(
        "--reference",
        default=None,
        action=RobotOption,
        help="robot: line, circle (default) or a reference JSON file (closed loop, controller)",
    )
    p.add_argument(
        "--disturbance",
        choices=("constant", "none", "square"),
        default=None,
        action=RobotOption,
        help="robot: plant disturbance inside the closed-loop FMU (default constant; closed loop only)",
    )
    add_period_arguments(
        p,
        "--kind controller: export the discrete controller (a --model ADRC loop's, or the robot's "
        "DME-DA) at sample period T [s], a Co-Simulation FMU whose communication step is T",
        True,
    )
    p.add_argument(
        "--fixed-step",
        type=float,
        default=None,
        help="internal RK4 step of CS FMUs [s] (default 1e-3; not with --period: the step is T)",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.fmu",
        help="the FMU file to write (written atomically: complete or not at all)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    _simulation_arguments(sub, common)


def _simulation_arguments(sub: Any, common: argparse.ArgumentParser) -> None:
    """Arguments of ``validate``, ``simulate`` and (:func:`_cosim_arguments`) ``cosim``."""
    plain = _common_options(config=False)  # validate and simulate read no configuration
    p = sub.add_parser("validate", parents=[plain], help="check an FMU (CRCs, limits, fmpy.validation)")
    p.add_argument("fmu", metavar="FILE.fmu")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    p = sub.add_parser("simulate", parents=[plain], help="simulate any FMU with FMPy")
    p.add_argument("fmu", metavar="FILE.fmu")
    p.add_argument("--interface", type=str.upper, choices=("AUTO", "ME", "CS"), default="AUTO")
    p.add_argument("--duration", type=float, default=None, help="stop time minus start time [s]")
    p.add_argument("--step", type=float, default=None, help="output interval / CS step / Euler step [s]")
    p.add_argument("--solver", choices=("CVode", "Euler"), default=None, help="ME solver (default CVode)")
    p.add_argument(
        "--tolerance",
        type=positive_float,
        default=None,
        help="relative tolerance (CVode; passed to CS FMUs)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_SIMULATE_TIMEOUT,
        help="wall-time limit [s] (default 300; 0: none)",
    )
    p.add_argument(
        "--set", action="append", metavar="NAME=VALUE", help="start value (repeatable; arrays: 1,2,3)"
    )
    add_output_file(
        p, "--csv", metavar="FILE", help="write the result table: .csv, .npz or .mat (by the suffix)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _cosim_arguments(sub, common)


def _cosim_arguments(sub: Any, common: argparse.ArgumentParser) -> None:
    """Arguments of ``cosim``."""
    p = sub.add_parser(
        "cosim", parents=[common], help="co-simulate a system file, or a plant FMU with DME-DA"
    )
    p.add_argument("fmu", metavar="FILE.fmu", nargs="?", help="plant FMU driven by the DME-DA controller")
    p.add_argument("--system", metavar="FILE", help="system file (.toml, .ssd or .ssp)")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default 10)")
    p.add_argument("--step", type=float, default=None, help="communication step [s] (default 1e-3)")
    p.add_argument("--order", choices=("jacobi", "gauss-seidel"), default=None)
    p.add_argument("--solver", choices=("rk4", "cvode"), default=None, help="master-side ME solver")
    p.add_argument(
        "--me-step",
        type=positive_float,
        default=None,
        help="sub-step of ME FMUs [s] (RK4 step, CVODE's largest step; at most --step)",
    )
    p.add_argument(
        "--tolerance", type=positive_float, default=None, help="CVODE relative tolerance (--solver cvode)"
    )
    p.add_argument(
        "--timeout",
        type=nonnegative_float,
        default=None,
        help="wall-time limit [s]: the run stops with exit 1 beyond it (default and 0: none)",
    )
    p.add_argument("--reference", default="circle", help="line, circle or a reference JSON file (plant mode)")
    p.add_argument("--disturbance", choices=("constant", "none", "square"), default="constant")
    p.add_argument("--coupling", choices=("zoh", "stage"), default="zoh")
    p.add_argument("--interface", choices=("auto", "ME", "CS"), default="auto")
    add_period_arguments(
        p,
        "plant mode: run the discrete DME-DA controller at sample period T [s], held between samples "
        "(as dmeda track --period); --step must divide T (default step T)",
        True,
    )
    # None = not given: --system refuses the plant-mode options given to it; the plant mode
    # applies the defaults (circle, constant, auto) itself
    p.set_defaults(reference=None, disturbance=None, interface=None)
    p.add_argument(
        "--map",
        action="append",
        metavar="NAME=FMUNAME",
        help="map a canonical name (x, tau_r, mass, ...) to the FMU's (repeatable)",
    )
    p.add_argument(
        "--compare", action="store_true", help="also run the native simulation and report the difference"
    )
    output_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _export(args: argparse.Namespace) -> int:
    """``dmeda fmu export``: the options mapped to :func:`~dmeda_ctrl.fmu.loop_export.export_loop_fmu`."""
    from ..fmu.loop_export import check_export_options, export_loop_fmu

    robot = is_robot_args(args)
    ml = model_from_args(args) if robot else None  # the robot's configuration with its --set parameters
    kind = args.kind or ("model" if not robot and ":" in args.model else "plant")
    if kind == "model" and (robot or ":" not in args.model):
        which = "the robot" if robot else f"the built-in {args.model!r}"
        raise FMUInputError(
            f"--kind model exports what --model FILE.py:FUNC returns, as it is; {which} is exported "
            "with --kind plant, closed-loop or controller"
        )
    check_export_options(
        kind,
        period=args.period,
        interface=args.interface,
        fixed_step=args.fixed_step,
        reference=args.reference,
        disturbance=args.disturbance,
    )
    check_robot_options(args)  # --reference/--disturbance with another model (kind model: refused above)
    check_period_args(args)  # --method/--form/--delay-samples without --period; the period > 0
    if kind == "model":
        return _report_export(args, _export_as_it_is(args))
    if ml is None:
        ml = _plant_model(args) if kind == "plant" else model_from_args(args)
    period: dict[str, Any] = {}
    if args.period is not None:
        period = period_settings(args)  # the defaults of add_period_arguments applied
        period["method"] = period.pop("discretisation")
    res = export_loop_fmu(
        ml,
        kind,
        args.out,
        fmi=args.fmi,
        interface=args.interface,
        fixed_step=args.fixed_step,
        reference=args.reference,
        disturbance=args.disturbance,
        **period,
    )
    return _report_export(args, res)


def _export_as_it_is(args: argparse.Namespace) -> Any:
    """``--kind model``: what ``FILE.py:FUNC`` returns, exported as it is (:func:`export_model`)."""
    from ..fmu.build import DEFAULT_FIXED_STEP
    from ..fmu.export import export_model, load_model

    if args.set or controller_from_args(args).given or args.x0 or args.u0 or args.trim:
        raise FMUInputError(
            "--kind model exports what FUNC returns as it is: --set/--output/--b0/... go with "
            "--kind plant|closed-loop|controller"
        )
    kwargs = load_model(args.model)
    kwargs.setdefault("step", DEFAULT_FIXED_STEP if args.fixed_step is None else args.fixed_step)
    interface = args.interface or ("me" if args.fmi == 3 else "cs")
    return export_model(kwargs.pop("ode"), args.out, fmi=args.fmi, interface=interface, **kwargs)


def _plant_model(args: argparse.Namespace) -> Any:
    """``--model NAME|FILE.py:FUNC --kind plant``: the model not closed, its ``--set``/``[parameters]`` values."""
    from ..fmu.export import resolve_plant
    from ..models.user_model import load_model_config

    if controller_from_args(args).given or args.x0 or args.u0 or args.trim:
        raise FMUInputError(
            "--kind plant exports the model without a controller: drop --output/--b0/.../--x0/--u0/--trim"
        )
    sets: dict[str, float] = (
        dict(load_model_config(args.config).parameters) if getattr(args, "config", None) else {}
    )
    for name, value in _pairs(args.set, "--set").items():
        try:
            sets[name] = float(value)
        except ValueError:
            raise FMUInputError(f"--set {name}={value}: not a number") from None
    return resolve_plant(args.model, sets)


def _report_export(args: argparse.Namespace, res: Any) -> int:
    """Print what ``fmu export`` wrote."""
    d = res.to_dict()
    emit(
        args,
        d,
        f"wrote {d['path']} ({d['kind']}, FMI {d['fmi_version']} {d['interface']}, "
        f"{len(d['variables'])} variables); validate_fmu: no problems",
    )
    return 0


def _validate(args: argparse.Namespace) -> int:
    from ..fmu.reader import inspect_fmu

    info = inspect_fmu(args.fmu)

    def text() -> str:
        lines = [
            f"{info['path']}: FMI {info['fmi_version']} {', '.join(info['interfaces'])}; "
            f"platforms {', '.join(info['platforms']) or 'none'}"
        ]
        lines += [f"problem: {p}" for p in info["problems"]] or ["valid: no problems"]
        return "\n".join(lines)

    emit(args, info, text)
    return 0 if info["valid"] else 1


def _final(res: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n in res.dtype.names:
        v = res[n][-1]
        out[n] = v.tolist() if hasattr(v, "tolist") else v
        if isinstance(out[n], bytes):
            out[n] = out[n].decode()
    return out


def _simulate(args: argparse.Namespace) -> int:
    from ..fmu.simulate import result_columns, simulate_with_fmpy

    starts = _pairs(args.set, "--set")
    check_result_file(args)
    res = simulate_with_fmpy(
        args.fmu,
        duration=args.duration,
        step=args.step,
        solver=args.solver,
        tolerance=args.tolerance,
        start_values=starts,
        interface=args.interface,
        timeout=args.timeout or None,
    )
    final = _final(res)
    columns = result_columns(res)
    payload = {
        "fmu": args.fmu,
        "samples": int(res.size),
        "t_start": float(res["time"][0]),
        "t_end": float(res["time"][-1]),
        "final": final,
        "columns": list(columns),
        "csv": args.csv,
    }
    if args.csv:
        write_csv(args.csv, columns)

    def text() -> str:
        lines = [f"{args.fmu}: {res.size} samples to t = {final['time']:g} s"]
        return "\n".join(lines + [f"  {k} = {show_value(v)}" for k, v in final.items() if k != "time"])

    emit(args, payload, text)
    return 0


def _check_plant_solver(args: argparse.Namespace, step: float) -> None:
    """Refuse the master-solver options a plant-mode run would ignore (before any work).

    ``--solver``, ``--tolerance`` and ``--me-step`` drive the master's integration of a
    Model Exchange plant under zero-order-hold coupling: a Co-Simulation plant integrates
    itself, stage coupling is one RK4 over plant and controller, the tolerance is CVODE's,
    and a sub-step longer than the communication step would be cut to it.
    """
    given = [
        f"--{n.replace('_', '-')}" for n in ("solver", "tolerance", "me_step") if getattr(args, n) is not None
    ]
    if not given:
        return
    if args.tolerance is not None and args.solver != "cvode":
        raise FMUInputError("--tolerance is CVODE's relative tolerance: it goes with --solver cvode")
    if args.me_step is not None and args.me_step > step:
        raise FMUInputError(
            f"--me-step {args.me_step:g} s must not exceed the communication step ({step:g} s)"
        )
    names, verb = ", ".join(given), "applies" if len(given) == 1 else "apply"
    if args.coupling == "stage":
        raise FMUInputError(
            f"{names} {verb} to --coupling zoh (stage coupling integrates the plant and the "
            "controller with one RK4 step)"
        )
    from ..fmu.reader import inspect_fmu

    interfaces = inspect_fmu(args.fmu, validate=False)["interfaces"]
    interface = args.interface or "auto"
    used = interface if interface != "auto" else ("CS" if "CoSimulation" in interfaces else "ME")
    if used == "CS":
        raise FMUInputError(
            f"{names} {verb} to a Model Exchange plant; {args.fmu} is used as Co-Simulation "
            "(it integrates itself)"
            + ("; pass --interface ME to integrate it here" if "ModelExchange" in interfaces else "")
        )


def _cosim(args: argparse.Namespace, config: Any) -> int:
    from ..fmu.export import build_closed_loop
    from ..fmu.master import cosimulate

    if args.system:
        for flag in ("period", "method", "form", "delay_samples"):  # the plant mode's discrete controller
            if getattr(args, flag) is not None:
                raise FMUInputError(
                    f"--{flag.replace('_', '-')} applies to the plant mode (dmeda fmu cosim FILE.fmu), not to --system"
                )
        return run_system(args, config)
    if not args.fmu:
        raise FMUInputError("give a plant FMU or --system FILE")
    check_period_args(args)
    if args.record:
        raise FMUInputError("--record applies to --system (the plant mode records the robot's states)")
    for flag in ("export_ssp", "export_ssp_flat"):  # the option given, named
        if getattr(args, flag):
            raise FMUInputError(f"--{flag.replace('_', '-')} applies to --system (a system of FMUs)")
    for flag in ("plot", "out", "force"):
        if getattr(args, flag):
            raise FMUInputError(f"--{flag} applies to --system (dmeda fmu cosim --system FILE)")
    for flag in ("algebraic_loops", "loop_tolerance", "loop_iterations", "threads"):
        if getattr(args, flag) is not None:
            raise FMUInputError(
                f"--{flag.replace('_', '-')} applies to --system (the plant mode couples one plant "
                "FMU with the native controller)"
            )
    mapping = _pairs(args.map, "--map")
    check_result_file(args)
    duration = 10.0 if args.duration is None else args.duration
    step = (1e-3 if args.period is None else args.period) if args.step is None else args.step
    _check_plant_solver(args, step)
    loop = build_closed_loop(args.reference or "circle", config, args.disturbance or "constant")
    ctrl = discrete_controller(args, config, step)
    res = cosimulate(
        args.fmu,
        loop,
        duration=duration,
        step=step,
        coupling=args.coupling,
        interface=args.interface or "auto",
        mapping=mapping,
        solver=args.solver or "rk4",
        order=args.order or "jacobi",
        tolerance=1e-6 if args.tolerance is None else args.tolerance,
        me_step=args.me_step,
        timeout=args.timeout or None,
        controller=ctrl,
    )
    payload = res.to_dict()
    if args.compare:
        payload.update(compare_native(loop, ctrl, res, step, args.me_step))
    if args.csv:
        write_csv(args.csv, dict(res.columns()))
    m = res.metrics
    emit(
        args,
        payload,
        lambda: (
            f"{args.fmu}: co-simulated {res.meta['steps']} steps of h = {step:g} s "
            f"({res.meta['interface']}, {res.meta['coupling']}), {res.meta['steps_per_second']:.0f} steps/s\n"
            + (
                ""
                if ctrl is None
                else f"discrete DME-DA: {res.meta['discretisation']} {res.meta['form']} ESO at T = "
                f"{res.meta['period']:g} s (every {res.meta['steps_per_sample']} steps), delay "
                f"{res.meta['delay_samples']} samples\n"
            )
            + f"position_error_max = {m.position_error_max:.6g} m, "
            f"steady_position_error_max = {m.steady_position_error_max:.6g} m"
            + (
                f"\nmax position difference to native = {payload['native_max_position_difference']:.3g} m"
                if args.compare
                else ""
            )
        ),
    )
    return 0


def run(args: argparse.Namespace) -> int:
    """Run the selected ``dmeda fmu`` action.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status.
    """
    if args.fmu_command == "export":
        return _export(args)
    if args.fmu_command == "validate":
        return _validate(args)
    if args.fmu_command == "simulate":
        return _simulate(args)
    return _cosim(args, config_from_args(args))
