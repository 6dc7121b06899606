"""``dmeda fmu cosim --system FILE``: a system of FMUs and blocks from a TOML or SSP file.

Its options (recording, result files, plots and the summary folder, SSP export, algebraic
loops and threads), the run and its outputs; the plant mode of ``dmeda fmu cosim`` is in
:mod:`.fmu`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..cli import add_output_file, emit
from ..errors import FMUInputError
from .argtypes import positive_float, positive_int

__all__ = [
    "output_arguments",
    "master_arguments",
    "run_system",
    "write_csv",
    "check_result_file",
    "show_value",
]


def output_arguments(p: argparse.ArgumentParser) -> None:
    """The recording, result-file, plot, summary-folder and SSP-export options of ``cosim``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The ``cosim`` parser.
    """
    p.add_argument(
        "--record",
        nargs="+",
        metavar="PATTERN",
        help="--system: FMU outputs to record, as instance.output patterns (default: the connected "
        "outputs and the Float64/Real ones)",
    )
    add_output_file(
        p,
        "--csv",
        metavar="FILE",
        help="write the recorded outputs; the suffix chooses the format: .csv (every float exact), "
        ".npz (NumPy) or .mat (MATLAB v5)",
    )
    add_output_file(
        p,
        "--plot",
        metavar="FILE",
        help="--system: plot the recorded outputs, one axis per unit (.png or .svg, by the suffix)",
    )
    master_arguments(p)
    p.add_argument(
        "--out",
        metavar="DIR",
        help="--system: write a summary folder (index.html, result.csv, signals.png, summary.json)",
    )
    p.add_argument(
        "--force", action="store_true", help="with --out: replace DIR if it holds earlier output of dmeda"
    )
    add_output_file(
        p,
        "--export-ssp",
        metavar="OUT.ssp",
        default=None,
        help="--system: also write the system as an SSP archive (the FMUs, values, step and duration of the run; "
        "a system read from an SSD with nested systems keeps them)",
    )
    p.add_argument(
        "--export-ssp-flat",
        action="store_true",
        help="with --export-ssp: one flat ssd:System (the components of nested systems as robot__plant), "
        "as libcosim reads SSP",
    )


def master_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--system`` options of algebraic loops and parallel stepping.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The ``cosim`` parser.
    """
    p.add_argument(
        "--algebraic-loops",
        choices=("solve", "refuse"),
        default=None,
        help="--system: solve a loop of direct-feedthrough signals by Newton iteration at each "
        "communication point (default), or refuse it before the run",
    )
    p.add_argument(
        "--loop-tolerance",
        type=positive_float,
        default=None,
        help="--system: Newton tolerance of algebraic loops, |r| <= tol * max(1, |x|) (default 1e-10)",
    )
    p.add_argument(
        "--loop-iterations",
        type=positive_int,
        default=None,
        help="--system: Newton iterations allowed per loop and communication point (default 50)",
    )
    p.add_argument(
        "--threads",
        type=positive_int,
        default=None,
        help="--system: threads stepping the FMUs of a communication step concurrently (default 1; "
        "the same numbers; at most DMEDA_MAX_WORKERS)",
    )


def write_csv(path: str, columns: dict[str, Any]) -> None:
    """Write the columns atomically: ``.csv``, ``.npz`` or ``.mat`` by the suffix.

    Parameters
    ----------
    path : str
        The result file.
    columns : dict
        Column name -> 1-D array.
    """
    from ..fmu.results import write_columns

    write_columns(path, columns)


def check_result_file(args: argparse.Namespace) -> None:
    """Refuse an unknown ``--csv`` suffix before any work (exit 2 naming the valid ones).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (its ``csv``, when it has one).
    """
    if getattr(args, "csv", None):
        from ..fmu.results import result_format

        result_format(args.csv, "--csv")


def show_value(v: Any) -> str:
    """A final value as the text output prints it (floats to 9 digits, lists element-wise).

    Parameters
    ----------
    v : object
        The value.

    Returns
    -------
    str
        The printed form.
    """
    if isinstance(v, float):
        return f"{v:.9g}"
    if isinstance(v, list):
        return "[" + ", ".join(show_value(x) for x in v) + "]"
    return str(v)


def run_system(args: argparse.Namespace, config: Any) -> int:
    """``dmeda fmu cosim --system FILE``: load, run, write the outputs, print.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    config : Config
        Configuration of native toolbox blocks.

    Returns
    -------
    int
        Exit status: 0, or 1 when an FMU discarded a step.
    """
    from ..fmu.results import result_format
    from ..fmu.ssp_export import check_ssp_export, check_ssp_name
    from ..fmu.systemfile import load_system

    if args.fmu:
        raise FMUInputError("give either a plant FMU or --system FILE, not both")
    for flag in ("map", "compare", "reference", "disturbance", "interface"):
        if getattr(args, flag):
            raise FMUInputError(
                f"--{flag} applies to the plant mode (dmeda fmu cosim FILE.fmu), not to --system"
                + (" (set the interface per FMU in the system file)" if flag == "interface" else "")
            )
    overrides = {"order": args.order, "solver": args.solver, "me_step": args.me_step}
    overrides.update({"tolerance": args.tolerance, "timeout": args.timeout or None})
    if args.coupling != "zoh":
        overrides["coupling"] = args.coupling
    if args.record:
        overrides["record"] = tuple(args.record)
    check_result_file(args)
    _check_report_options(args)
    if args.export_ssp_flat and not args.export_ssp:
        raise FMUInputError("--export-ssp-flat applies with --export-ssp OUT.ssp")
    if args.export_ssp:
        check_ssp_name(args.export_ssp)  # before the run
    overrides.update({"algebraic_loops": args.algebraic_loops, "threads": args.threads})
    overrides.update({"loop_tolerance": args.loop_tolerance, "loop_iterations": args.loop_iterations})
    system, defaults = load_system(args.system, config, **overrides)
    with system:
        duration = args.duration if args.duration is not None else defaults.get("duration", 10.0)
        step = args.step if args.step is not None else defaults.get("step", 1e-3)
        units = _units(system) if args.plot or args.out else {}
        start_time = float(defaults.get("start_time", 0.0))
        streamed = args.csv if args.csv and result_format(args.csv) == "csv" else None
        nested = False if args.export_ssp_flat else None
        if args.export_ssp:  # what the export would refuse, refused before the run
            check_ssp_export(system, args.export_ssp, duration, step, start_time, nested=nested)
        res = system.run(duration, step, start_time=start_time, csv=streamed)  # .csv: while stepping
        discarded = res.stopped is not None and res.stopped["kind"] == "discard"
        if args.export_ssp and not discarded:
            system.to_ssp(args.export_ssp, duration, step, start_time, nested=nested)
    # a discarded step writes no file: the payload names none (null), not the paths asked for
    files = {"csv": args.csv, "plot": args.plot, "out": args.out, "ssp": args.export_ssp}
    payload = {
        "system": args.system,
        **res.to_dict(),
        **{k: None if discarded else v for k, v in files.items()},
    }
    if not discarded:
        _write_outputs(args, res, units, csv_written=streamed is not None)
    if res.stopped is not None:
        sys.stderr.write(f"dmeda fmu cosim: stopped early: {res.stopped['message']}\n")

    def text() -> str:
        m = res.meta
        head = f"{args.system}: {m['steps']} steps of h = {m['step']:g} s ({m['order']}, {m['coupling']})"
        if m.get("last_step", m["step"]) != m["step"]:
            head += f", the last shortened to {m['last_step']:.6g} s to end at t = {res.time[-1]:g} s"
        sps = m["steps_per_second"]
        lines = [head + (f", {sps:.0f} steps/s" if sps else "")]
        return "\n".join(lines + [f"  {k} = {show_value(v)}" for k, v in res.final().items()])

    emit(args, payload, text)
    return 1 if discarded else 0


def _check_report_options(args: argparse.Namespace) -> None:
    """Refuse an unknown ``--plot`` suffix and an ``--out`` folder that may not be written (exit 2)."""
    if args.plot:
        from ..fmu.cosim_report import plot_format

        plot_format(args.plot, "--plot")
    if args.force and not args.out:
        raise FMUInputError("--force goes with --out DIR (it replaces an earlier dmeda output folder)")
    if args.out:
        from pathlib import Path

        from ..io import check_output_directory

        folder = Path(args.out).resolve()
        for flag in ("csv", "plot"):
            path = getattr(args, flag)
            if path and folder in Path(path).resolve().parents:
                raise FMUInputError(
                    f"--{flag} {path} is inside --out {args.out}: the folder holds only what the summary "
                    "writes (its result.csv and signals.png); write the file elsewhere"
                )
        check_output_directory(args.out, args.force)


def _units(system: Any) -> dict[str, str]:
    from ..fmu.cosim_report import signal_units

    return signal_units(system.blocks.values(), system.connections)


def _write_outputs(args: argparse.Namespace, res: Any, units: dict[str, str], csv_written: bool) -> None:
    """``--csv`` (.npz/.mat; a .csv was written while stepping), ``--plot`` and ``--out`` of a system run."""
    if args.csv and not csv_written:
        write_csv(args.csv, res.columns())
    if args.plot:
        from ..fmu.cosim_report import write_plot

        write_plot(args.plot, res, units, title=args.system)
    if args.out:
        from ..fmu.cosim_report import write_summary
        from ..io import output_directory

        with output_directory(args.out, "dmeda fmu cosim", args.force) as tmp:
            write_summary(tmp, res, units, args.system)
