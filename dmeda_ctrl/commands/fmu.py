"""``dmeda fmu``: export, validate, simulate and co-simulate FMUs.

::

    dmeda fmu export --kind plant|closed-loop|controller [--fmi 3|2] [--interface me|cs]
                     [--reference line|circle|FILE] --out FILE.fmu
    dmeda fmu export --model FILE.py:FUNC [--fmi 3|2] [--interface me|cs] --out FILE.fmu
    dmeda fmu validate FILE.fmu [--json]
    dmeda fmu simulate FILE.fmu [--duration T] [--step H] [--set NAME=VALUE ...] [--json]
    dmeda fmu cosim FILE.fmu [--duration T] [--step H] [--reference ...] [--map NAME=FMUNAME ...] [--json]
"""

from __future__ import annotations

import argparse

from ..cli import ArgumentParser, _common_options, emit
from ..errors import FMUInputError

HELP = "export the plant / closed loop as FMUs, validate, simulate and co-simulate them"

__all__ = ["HELP", "add_arguments", "run"]


def _pairs(items, what: str) -> dict[str, str]:
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise FMUInputError(f"{what} must be NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    common = _common_options()
    sub = parser.add_subparsers(dest="fmu_command", metavar="ACTION", parser_class=ArgumentParser)
    sub.required = True

    p = sub.add_parser("export", parents=[common], help="write a validated FMU (atomically)")
    p.add_argument(
        "--kind",
        choices=("plant", "closed-loop", "controller", "model"),
        default=None,
        help="what to export (default: plant; 'model' with --model)",
    )
    p.add_argument(
        "--model",
        metavar="FILE.py:FUNC",
        help="export your own model: FUNC() returns a MechanicalModel-like object, an ode Function "
        "plus names (a dict of export_model arguments or (ode, states, inputs, parameters))",
    )
    p.add_argument("--fmi", type=int, choices=(3, 2), default=3, help="FMI version 3.0 (default) or 2.0")
    p.add_argument(
        "--interface",
        choices=("me", "cs"),
        default=None,
        help="me: Model Exchange, cs: Co-Simulation (default: me for --fmi 3, cs for --fmi 2)",
    )
    p.add_argument(
        "--reference",
        default="circle",
        help="line, circle or a reference JSON file (closed loop, controller)",
    )
    p.add_argument(
        "--disturbance",
        choices=("constant", "none", "square"),
        default="constant",
        help="plant disturbance inside the closed-loop FMU",
    )
    p.add_argument("--fixed-step", type=float, default=1e-3, help="internal RK4 step of CS FMUs [s]")
    p.add_argument("--out", required=True, metavar="FILE.fmu")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    p = sub.add_parser("validate", parents=[common], help="check an FMU with fmpy.validation")
    p.add_argument("fmu", metavar="FILE.fmu")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    p = sub.add_parser("simulate", parents=[common], help="simulate an FMU with FMPy")
    p.add_argument("fmu", metavar="FILE.fmu")
    p.add_argument("--duration", type=float, default=None, help="stop time minus start time [s]")
    p.add_argument("--step", type=float, default=None, help="output interval / CS step [s]")
    p.add_argument("--solver", choices=("CVode", "Euler"), default="CVode", help="ME solver")
    p.add_argument("--tolerance", type=float, default=1e-8, help="relative tolerance (CVode)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="start value (repeatable)")
    p.add_argument("--csv", metavar="FILE", help="write the result table as CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    p = sub.add_parser("cosim", parents=[common], help="drive a plant FMU with the DME-DA controller")
    p.add_argument("fmu", metavar="FILE.fmu")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    p.add_argument("--reference", default="circle", help="line, circle or a reference JSON file")
    p.add_argument("--disturbance", choices=("constant", "none", "square"), default="constant")
    p.add_argument("--coupling", choices=("zoh", "stage"), default="zoh")
    p.add_argument("--interface", choices=("auto", "ME", "CS"), default="auto")
    p.add_argument(
        "--map",
        action="append",
        metavar="NAME=FMUNAME",
        help="map a canonical name (x, tau_r, mass, ...) to the FMU's (repeatable)",
    )
    p.add_argument(
        "--compare", action="store_true", help="also run the native simulation and report the difference"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _export(args, config) -> int:
    from ..fmu.export import (
        export_closed_loop_fmu,
        export_controller_fmu,
        export_model,
        export_plant_fmu,
        load_model,
    )

    kind = args.kind or ("model" if args.model else "plant")
    if (kind == "model") != bool(args.model):
        raise FMUInputError("--model FILE.py:FUNC goes with --kind model (or no --kind)")
    interface = args.interface or ("me" if args.fmi == 3 else "cs")
    common = {"fmi": args.fmi, "interface": interface}
    if kind == "model":
        kwargs = load_model(args.model)
        kwargs.setdefault("step", args.fixed_step)
        res = export_model(kwargs.pop("ode"), args.out, **common, **kwargs)
    elif kind == "plant":
        res = export_plant_fmu(args.out, config.robot, fixed_step=args.fixed_step, **common)
    elif kind == "controller":
        res = export_controller_fmu(
            args.out, reference=args.reference, config=config, fixed_step=args.fixed_step, **common
        )
    else:
        res = export_closed_loop_fmu(
            args.out,
            reference=args.reference,
            config=config,
            disturbance=args.disturbance,
            fixed_step=args.fixed_step,
            **common,
        )
    d = res.to_dict()
    emit(
        args,
        d,
        f"wrote {d['path']} ({d['kind']}, FMI {d['fmi_version']} {d['interface']}, "
        f"{len(d['variables'])} variables); validate_fmu: no problems",
    )
    return 0


def _validate(args) -> int:
    from ..fmu.reader import inspect_fmu

    info = inspect_fmu(args.fmu)

    def text():
        lines = [
            f"{info['path']}: FMI {info['fmi_version']} {', '.join(info['interfaces'])}; "
            f"platforms {', '.join(info['platforms']) or 'none'}"
        ]
        lines += [f"problem: {p}" for p in info["problems"]] or ["valid: no problems"]
        return "\n".join(lines)

    emit(args, info, text)
    return 0 if info["valid"] else 1


def _simulate(args) -> int:
    import numpy as np

    from ..fmu.simulate import simulate_with_fmpy

    starts = {k: float(v) for k, v in _pairs(args.set, "--set").items()} if args.set else {}
    res = simulate_with_fmpy(
        args.fmu,
        duration=args.duration,
        step=args.step,
        solver=args.solver,
        tolerance=args.tolerance,
        start_values=starts,
    )
    if args.csv:
        from ..io import atomic_path

        names = res.dtype.names
        with atomic_path(args.csv) as tmp:
            np.savetxt(
                tmp,
                np.column_stack([res[n] for n in names]),
                delimiter=",",
                header=",".join(names),
                comments="",
                fmt="%.12g",
            )
    final = {n: float(res[n][-1]) for n in res.dtype.names}
    payload = {
        "fmu": args.fmu,
        "samples": int(res.size),
        "t_start": float(res["time"][0]),
        "t_end": float(res["time"][-1]),
        "final": final,
        "csv": args.csv,
    }
    emit(
        args,
        payload,
        lambda: "\n".join(
            [f"{args.fmu}: {res.size} samples to t = {final['time']:g} s"]
            + [f"  {k} = {v:.9g}" for k, v in final.items() if k != "time"]
        ),
    )
    return 0


def _cosim(args, config) -> int:
    import numpy as np

    from ..fmu.export import build_closed_loop
    from ..fmu.master import cosimulate

    mapping = _pairs(args.map, "--map")
    loop = build_closed_loop(args.reference, config, args.disturbance)
    res = cosimulate(
        args.fmu,
        loop,
        duration=args.duration,
        step=args.step,
        coupling=args.coupling,
        interface=args.interface,
        mapping=mapping,
    )
    payload = res.to_dict()
    if args.compare:
        from ..models.simulate import simulate

        nat = simulate(loop, res.t[-1] - res.t[0], args.step, method="rk4")
        n = min(nat.t.size, res.t.size)
        payload["native_max_position_difference"] = float(
            np.max(np.hypot(nat.states[:n, 0] - res.states[:n, 0], nat.states[:n, 1] - res.states[:n, 1]))
        )
        payload["native_position_error_max"] = nat.metrics.position_error_max
    m = res.metrics
    emit(
        args,
        payload,
        lambda: (
            f"{args.fmu}: co-simulated {res.meta['steps']} steps of h = {args.step:g} s "
            f"({res.meta['interface']}, {res.meta['coupling']}), {res.meta['steps_per_second']:.0f} steps/s\n"
            f"position_error_max = {m.position_error_max:.6g} m, "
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
    from . import config_from_args

    if args.fmu_command == "export":
        return _export(args, config_from_args(args))
    if args.fmu_command == "validate":
        return _validate(args)
    if args.fmu_command == "simulate":
        return _simulate(args)
    return _cosim(args, config_from_args(args))
