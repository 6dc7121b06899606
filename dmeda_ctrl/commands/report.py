"""``dmeda report --out DIR``: the self-contained HTML analysis report (:ref:`model-analysis`)."""

from __future__ import annotations

import argparse

from ..cli import add_output_folder, emit
from . import config_from_args

HELP = "write the self-contained HTML analysis report (stability, margins, observer gain study)"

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
        choices=("paper", "recommended", "config"),
        default="paper",
        help="observer gains analysed (default: the paper's beta1=160, beta2=110; "
        "'recommended' = the toolbox default bandwidth, 'config' = the --config file's)",
    )
    parser.add_argument("--quick", action="store_true", help="coarse sweeps and shorter simulations")
    parser.add_argument("--png", action="store_true", help="also write every figure as a PNG file")
    parser.add_argument("--svg", action="store_true", help="also write every figure as an SVG file")
    parser.add_argument(
        "--no-simulation",
        action="store_true",
        help="skip the nonlinear closed-loop simulations (linear study only)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    """Write the report and print where it is.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    int
        Exit status 0.
    """
    from ..analysis.report import write_report

    config = config_from_args(args)
    res = write_report(
        args.out,
        config=config,
        eso=args.eso,
        quick=args.quick,
        png=args.png,
        svg=args.svg,
        simulate_square=not args.no_simulation,
        force=args.force,
    )
    s = res.summary
    payload = {
        "html": str(res.html),
        "files": [str(f) for f in res.files],
        "seconds": res.seconds,
        "stable": s["stable"],
        "verdict": s["verdict"],
        "eso": s["eso"],
        "margins": s["margins"],
        "recommended_eso_bandwidth_rad_s": s["recommendation"]["bandwidth_rad_s"],
    }

    def text() -> str:
        m = s["margins"]
        return (
            f"wrote {res.html} ({len(res.files)} files, {res.seconds:.1f} s)\n"
            f"closed tracking loop: {s['verdict']}; phase margins v {m['v']['phase_margin_deg']:.3g} deg, "
            f"omega {m['omega']['phase_margin_deg']:.3g} deg; recommended ESO bandwidth "
            f"{s['recommendation']['bandwidth_rad_s']:g} rad/s"
        )

    emit(args, payload, text)
    return 0
