"""``dmeda codegen``: a designed controller as a verified discrete controller in C99.

::

    dmeda codegen [--model NAME|FILE.py:FUNC] --period T [--method zoh|tustin|euler]
                  [--form predictive|current] [--precision double|float] [--prefix ctrl]
                  [--u-min A] [--u-max B] [--rate-limit R] [--no-anti-windup]
                  [--torque-limit NM] [--delay-samples N] [--verify] --out DIR [--force] [--json]

``--model`` and the options closing a model (``--set``, ``--output``, ``--b0``,
``--controller-bandwidth`` …) are the shared ones (:mod:`.model_options`): a built-in such as
``cartpole``, or FUNC (called without arguments) returning an
:class:`~dmeda_ctrl.models.adrc.ADRCLoop` or a model closed here with ADRC (limits:
``--u-min``, ``--u-max``, ``--rate-limit``, ``--no-anti-windup``).  With ``--model robot`` (the
default) the robot's DME-DA controller of the configuration (``--config``) is generated
(:func:`~dmeda_ctrl.models.discrete_robot.discretise_dme_da`; limit: ``--torque-limit``).
DIR receives ``<prefix>.c``, ``<prefix>.h``, ``README.md`` and ``Makefile``, written as a
whole (a new or empty folder, or earlier dmeda output with ``--force``).  ``--verify``
compiles the code first (``-std=c99 -Wall -Wextra -Werror``) and compares 10⁴ steps with
the toolbox's own discrete step (double: bit for bit; float: the documented bound); a
mismatch fails the run (exit 1) and nothing is written.  An unstable discrete observer is
refused (exit 2).
"""

from __future__ import annotations

import argparse
import tempfile
from typing import Any

from ..cli import add_output_folder, emit
from ..errors import CodegenError, ConfigError, ModelError
from ..io import check_output_directory
from .argtypes import finite_float, positive_float
from .model_options import (
    add_model_arguments,
    add_period_arguments,
    is_robot_args,
    model_from_args,
    period_settings,
    robot_config,
)

HELP = "generate verified C99 code of a discrete controller (the robot's DME-DA, or any --model)"

__all__ = ["HELP", "add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda codegen``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    add_period_arguments(parser, "sample period [s]", True, required=True)
    parser.add_argument("--precision", choices=("double", "float"), default="double", help="default double")
    parser.add_argument(
        "--prefix", default="ctrl", help="name prefix of files, functions, macros (default ctrl)"
    )
    parser.add_argument("--u-min", type=finite_float, default=None, metavar="A", help="lower command limit")
    parser.add_argument("--u-max", type=finite_float, default=None, metavar="B", help="upper command limit")
    parser.add_argument(
        "--rate-limit", type=positive_float, default=None, metavar="R", help="largest |du/dt| [1/s]"
    )
    parser.add_argument(
        "--torque-limit",
        type=positive_float,
        default=None,
        metavar="NM",
        help="robot (--model robot, the default): clip the wheel torques to +-NM",
    )
    parser.add_argument(
        "--no-anti-windup",
        action="store_true",
        help="feed the observer the raw command instead of the applied (limited, delayed) one",
    )
    parser.add_argument(
        "--verify", action="store_true", help="compile and compare 10^4 steps with the toolbox's step first"
    )
    add_output_folder(parser, "output folder: new or empty (or earlier dmeda output with --force)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_model_arguments(parser)


def _text(payload: dict[str, Any]) -> str:
    lines = [
        f"dmeda codegen: {', '.join(payload['files'])} -> {payload['out']}",
        f"  period {payload['period']:g} s, {payload['method']} {payload['form']} observer, "
        f"{payload['precision']}, {payload['n_state']} state entries",
        f"  observer poles placed at {payload['observer_poles'][0][0]:.9g} "
        f"(characteristic polynomial error {payload['observer_polynomial_error']:.2g})",
    ]
    ver = payload.get("verification")
    if ver:
        lines.append(
            f"  verified over {ver['steps']} steps: bitwise {ver['bitwise']}, max {ver['max_ulp']} ulp, "
            f"relative error {ver['relative_error']:.3g}"
        )
    return "\n".join(lines)


def _controller(args: argparse.Namespace) -> Any:
    """The discrete controller the arguments describe (a --model loop, else the robot's)."""
    from ..models.discrete_control import discretise
    from ..models.discrete_robot import discretise_dme_da

    opts = period_settings(args)
    method, form, delay = opts["discretisation"], opts["form"], opts["delay_samples"]
    if is_robot_args(args):
        given = [
            f
            for f, v in (("--u-min", args.u_min), ("--u-max", args.u_max), ("--rate-limit", args.rate_limit))
            if v is not None
        ]
        if given or args.no_anti_windup:
            raise ConfigError(
                f"{', '.join(given) or '--no-anti-windup'} needs --model (the robot takes --torque-limit)"
            )
        return discretise_dme_da(
            args.period,
            method,
            form,
            config=robot_config(args),  # --config, --set on the robot's parameters
            torque_limit=args.torque_limit,
            delay_samples=delay,
        )
    if args.torque_limit is not None:
        raise ConfigError(
            "--torque-limit is for the robot (--model robot); use --u-min/--u-max with another --model"
        )
    return discretise(
        model_from_args(args).loop,
        args.period,
        method,
        form,
        u_min=args.u_min,
        u_max=args.u_max,
        rate_limit=args.rate_limit,
        anti_windup=not args.no_anti_windup,
        delay_samples=delay,
    )


def run(args: argparse.Namespace) -> int:
    """Discretise the controller, generate (and optionally verify) the C, write DIR.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        0.
    """
    import numpy as np

    from ..models.codegen_c import generate_c, write_c
    from ..models.codegen_run import load_c, verify_c

    check_output_directory(args.out, args.force)
    ctrl = _controller(args)
    obs = ctrl.observer
    if not obs.is_stable:
        raise ModelError(
            f"the {obs.method} observer is unstable at --period {args.period:g} (pole modulus "
            f"{obs.spectral_radius:.3g}); use --method zoh or a shorter period"
        )
    code = generate_c(ctrl, args.precision, args.prefix)
    payload: dict[str, Any] = {
        "period": obs.period,
        "method": obs.method,
        "form": obs.form,
        "precision": code.precision,
        "prefix": code.prefix,
        "n_state": code.n_state,
        "ny": code.ny,
        "nr": code.nr,
        "nu": code.nu,
        "libm": code.libm,
        "observer_poles": [[float(p.real), float(p.imag)] for p in obs.target_poles],
        "observer_polynomial_error": float(
            np.max(np.abs(obs.characteristic_polynomial() - obs.target_polynomial()))
        ),
        "observer_spectral_radius": obs.spectral_radius,
    }
    if args.verify:
        with tempfile.TemporaryDirectory(prefix="dmeda_codegen_") as tmp:
            ver = verify_c(ctrl, load_c(code, tmp))
        if not ver.passed:
            raise CodegenError(
                f"generated C differs from the design: bitwise {ver.bitwise}, relative error {ver.relative_error:.3g}"
            )
        payload["verification"] = ver.to_dict()
    out = write_c(
        code, args.out, args.force, meta={k: payload[k] for k in ("period", "method", "form", "precision")}
    )
    payload = {"out": str(out), "files": sorted(code.files()), **payload}
    emit(args, payload, lambda: _text(payload))
    return 0
