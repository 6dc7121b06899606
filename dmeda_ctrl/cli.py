"""The ``dmeda`` command line: a thin layer mapping arguments to library calls.

Subcommands are registered in one place, :data:`COMMANDS`.  Each command module defines

``HELP``
    one-line description;
``add_arguments(parser)``
    its options (heavy imports must stay inside ``run``);
``run(args)``
    does the work; returns an ``int`` exit status or ``None`` (0).

Conventions: ``--json`` prints exactly one JSON object on stdout (:func:`emit`); bad usage
or input prints one line on stderr and exits 2; a failed computation exits 1; tracebacks
only with ``-v``.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable, Mapping, Sequence
from types import ModuleType
from typing import Any, NoReturn

from ._version import __version__
from .errors import DmedaError, is_input_error
from .io import dumps_json
from .registry import Registry

__all__ = ["COMMANDS", "main", "build_parser", "emit", "parse_point", "ArgumentParser"]

#: Subcommand name -> module implementing it (imported when the parser is built).
COMMANDS: Registry[ModuleType] = Registry("command", normalise_names=False)
for _name in ("plan", "optimize", "track", "sweep", "analyse", "report", "fmu", "bench", "demo"):
    COMMANDS.register(_name, f"dmeda_ctrl.commands.{_name}")

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2


class ArgumentParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _common_options() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show tracebacks and progress details",
    )
    common.add_argument(
        "--config",
        metavar="FILE",
        default=argparse.SUPPRESS,
        help="TOML configuration file (sections robot, kinematic, dynamic, eso)",
    )
    return common


def build_parser() -> ArgumentParser:
    """Build the full ``dmeda`` parser with every registered subcommand."""
    common = _common_options()
    parser = ArgumentParser(
        prog="dmeda",
        parents=[common],
        description="dmeda_ctrl: DE-MMACO planning, ESO-based tracking control, "
        "analysis, FMU co-simulation and paper reproduction.",
    )
    parser.add_argument("--version", action="version", version=f"dmeda {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    sub.required = True
    for name, module in COMMANDS.items():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP, parents=[common])
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def emit(
    args: argparse.Namespace, payload: Mapping[str, Any], text: str | Callable[[], str] | None = None
) -> None:
    """Report *payload*: one JSON object on stdout with ``--json``, else *text*.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments; ``args.json`` selects the JSON form.
    payload : mapping
        The numbers to report.
    text : str or callable, optional
        Human-readable form; defaults to ``key: value`` lines of *payload*.
    """
    if getattr(args, "json", False):
        sys.stdout.write(dumps_json(dict(payload)) + "\n")
        return
    if callable(text):
        text = text()
    if text is None:
        text = "\n".join(f"{k}: {v}" for k, v in payload.items())
    sys.stdout.write(text.rstrip("\n") + "\n")


def parse_point(text: str, name: str = "point") -> tuple[int, ...]:
    """Parse ``"X,Y"`` or ``"X,Y,Z"`` into a tuple of ints (for ``--start``/``--goal``)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"{name} must be X,Y or X,Y,Z, got {text!r}")
    try:
        return tuple(int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must be integers, got {text!r}") from None


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip() or type(exc).__name__
    if isinstance(exc, (FileNotFoundError, PermissionError, IsADirectoryError)) and exc.filename:
        msg = f"{exc.strerror or type(exc).__name__}: {exc.filename}"
    return " ".join(msg.split())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmeda`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    verbose = bool(getattr(args, "verbose", False))
    prog = f"dmeda {args.command}"
    try:
        status = args._run(args)
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    except (DmedaError, ValueError, OSError) as exc:
        if verbose:
            traceback.print_exc()
        sys.stderr.write(f"{prog}: error: {_one_line(exc)}\n")
        return EXIT_USAGE if is_input_error(exc) else EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - last-resort report, one line unless -v
        if verbose:
            traceback.print_exc()
        sys.stderr.write(f"{prog}: internal error: {type(exc).__name__}: {_one_line(exc)}\n")
        return EXIT_FAILED
    return EXIT_OK if status is None else int(status)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
