"""``dmeda report --out DIR``: the self-contained HTML analysis report (:ref:`model-analysis`).

``--model robot`` (the default) writes the robot's report (:func:`dmeda_ctrl.analysis.report.write_report`:
the common loop report on the robot's loop with the robot's sections added); another
``--model`` (:mod:`.model_options`) writes the report of that closed loop
(:func:`dmeda_ctrl.analysis.loop_report.write_loop_report`). Both print the same lines and
JSON keys (the verdict line, the margins per cut channel, the responses), the robot its own
besides (ESO gains, velocity-loop margins, the recommended ESO bandwidth). An unstable loop is a result:
exit status 0, the verdict on the report's first line and in ``summary.json``.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from ..cli import add_output_folder, emit
from ..errors import ModelError
from .argtypes import finite_float
from .model_options import RobotOption, add_model_arguments, check_robot_options, model_from_args

if TYPE_CHECKING:
    from ..analysis.report_html import ReportResult
    from ..config import Config

HELP = "write the self-contained HTML analysis report (stability, margins, observer gain study; any --model)"

__all__ = ["HELP", "add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``dmeda report``.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    add_output_folder(
        parser,
        "output folder for report.html, summary.json (new or empty, or earlier dmeda output with --force)",
    )
    parser.add_argument(
        "--eso",
        action=RobotOption,
        choices=("paper", "recommended", "config"),
        default="paper",
        help="robot: observer gains analysed (default: the paper's beta1=160, beta2=110, the gains the "
        "paper's analysis is about; 'recommended' = the toolbox default bandwidth, 'config' = the --config "
        "file's, which is what dmeda demo analyses: the gains its run tracked with)",
    )
    parser.add_argument("--quick", action="store_true", help="coarse sweeps and shorter simulations")
    parser.add_argument("--png", action="store_true", help="also write every figure as a PNG file")
    parser.add_argument("--svg", action="store_true", help="also write every figure as an SVG file")
    parser.add_argument(
        "--no-simulation",
        action="store_true",
        help="skip the nonlinear closed-loop simulations (linear study only)",
    )
    parser.add_argument(
        "--step",
        type=finite_float,
        default=None,
        help="height of the set-point step of the response section (unit of the set-point; default 0.1); "
        "refused for a loop without a set-point input (the robot's: its inputs are disturbances)",
    )
    parser.add_argument(
        "--disturbance",
        type=finite_float,
        default=None,
        help="height of the control-input disturbance steps (default: the peak control effort of the linear step "
        "response; the robot, whose loop has no set-point input: 0.1 N.m on each wheel torque)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_model_arguments(parser)


def _robot(args: argparse.Namespace, config: Config | None) -> ReportResult:
    from ..analysis.report import write_report

    return write_report(
        args.out,
        config=config,
        eso=args.eso,
        quick=args.quick,
        png=args.png,
        svg=args.svg,
        simulate_square=not args.no_simulation,
        force=args.force,
        disturbance=args.disturbance,
    )


def _common(res: ReportResult) -> tuple[dict[str, Any], list[str]]:
    """What every report prints: the verdict line, the files, the margins per cut channel."""
    s = res.summary
    payload = {
        "html": str(res.html),
        "files": [str(f) for f in res.files],
        "seconds": res.seconds,
        "model": s["model"],
        "first_line": s["first_line"],
        "stable": s["stable"],
        "verdict": s["verdict"],
        "reason": s["reason"],
        "channels": s["channels"],
        "responses": {r["name"]: r["status"] for r in s["responses"]},
    }
    lines = [s["first_line"], f"wrote {res.html} ({len(res.files)} files, {res.seconds:.1f} s)"]
    for name, c in s["channels"].items():
        gm = "inf" if c["gain_margin"] is None else f"{c['gain_margin']:.3g}"
        lines.append(f"loop cut at {name}: phase margin {c['phase_margin_deg']:.3g} deg, gain margin {gm}")
    return payload, lines


def run(args: argparse.Namespace) -> int:
    """Write the report and print where it is.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status 0 (also for an unstable loop: the report is the result).
    """
    from ..analysis.loop_response import reference_input

    check_robot_options(args)
    ml = model_from_args(args)
    if args.step is not None and ml.loop is not None and reference_input(ml.loop) is None:
        names = ", ".join(ml.loop.inputs.names)
        raise ModelError(
            f"--step: the loop of {ml.name} has no set-point input (its inputs {names} are disturbances)"
        )
    if ml.is_robot:
        res = _robot(args, ml.config)
        payload, lines = _common(res)
        s = res.summary
        rec = s["recommendation"]["bandwidth_rad_s"]
        payload.update(eso=s["eso"], margins=s["margins"], recommended_eso_bandwidth_rad_s=rec)
        lines.append(f"closed tracking loop: {s['verdict']}; recommended ESO bandwidth {rec:g} rad/s")
    else:
        from ..analysis.loop_report import write_loop_report

        res = write_loop_report(
            args.out,
            ml,
            quick=args.quick,
            simulate=not args.no_simulation,
            step=0.1 if args.step is None else args.step,
            disturbance=args.disturbance,
            png=args.png,
            svg=args.svg,
            force=args.force,
        )
        payload, lines = _common(res)
        rec = res.summary["observer"].get("recommended_bandwidth_rad_s")
        payload["recommended_observer_bandwidth_rad_s"] = rec
        if rec is not None:
            lines.append(f"recommended observer bandwidth {rec:.4g} rad/s")
    emit(args, payload, lambda: "\n".join(lines))
    return 0
