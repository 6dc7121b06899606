"""The ``dmeda`` command line: a thin layer mapping arguments to library calls.

Subcommands are registered in one place, :data:`COMMANDS`.  Each command module defines

``HELP``
    one-line description;
``add_arguments(parser)``
    its options (heavy imports must stay inside ``run``);
``run(args)``
    does the work; returns an ``int`` exit status or ``None`` (0).

Conventions, enforced here for every command:

* ``--json`` prints exactly one JSON object on stdout (:func:`emit`), with ``"schema"``
  (:data:`~dmeda_ctrl.io.JSON_SCHEMA`) and a ``"versions"`` block; infinite values are the
  strings ``"inf"``/``"-inf"``, undefined ones ``null`` (:func:`dmeda_ctrl.io.to_jsonable`).
* Bad usage or input prints one line on stderr and exits 2; a failed computation exits 1;
  an interrupt (SIGINT) exits 130, a termination request (SIGTERM) 143; tracebacks only
  with ``-v``; ``--quiet`` silences progress and information on stderr (:func:`info`).
* Options declared with :func:`add_output_file` / :func:`add_input_file` form one
  :class:`~dmeda_ctrl.io.OutputFiles` transaction per run: an output that is one of the
  inputs is refused before any work, and a command that fails writes none of its output
  files.  Output folders follow :func:`dmeda_ctrl.io.check_output_directory`
  (:func:`add_output_folder` adds ``--out`` and ``--force``).
* Numeric options use the argument types below, whose messages name the option
  (``argument --seed: expected non-negative integer, got '-1'``); values that look like
  negative numbers (``--start -1,0``) are values, not options.
* A warning is one line ``dmeda CMD: warning: ...`` on stderr, without the file and line of
  the toolbox's code that raised it, each text once; a failed C compilation (which makes
  every compiled function fall back) is said once (:class:`~dmeda_ctrl.errors.CompilerWarning`).
* Temporaries of killed runs are cleaned by the next run (:func:`dmeda_ctrl.io.clean_stale_fmu_folders`,
  :func:`dmeda_ctrl.io.clean_stale_temporaries`).
"""

from __future__ import annotations

import argparse
import contextlib
import re
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from types import FrameType, ModuleType
from typing import Any, NoReturn, TextIO

from ._version import __version__
from .commands.argtypes import finite_float as finite_float  # the argument types, importable from here too
from .commands.argtypes import nonnegative_float as nonnegative_float
from .commands.argtypes import nonnegative_int as nonnegative_int
from .commands.argtypes import parse_point as parse_point
from .commands.argtypes import positive_float as positive_float
from .commands.argtypes import positive_int as positive_int
from .errors import CompilerWarning, DmedaError, is_input_error
from .io import JSON_SCHEMA, OutputFiles, clean_stale_fmu_folders, dumps_json, versions
from .reference_table import suggest
from .registry import Registry

__all__ = [
    "COMMANDS",
    "main",
    "build_parser",
    "emit",
    "info",
    "ArgumentParser",
    "Terminated",
    "add_output_file",
    "add_input_file",
    "add_output_folder",
    "declared_files",
]

#: Subcommand name -> module implementing it (imported when the parser is built).
COMMANDS: Registry[ModuleType] = Registry("command", normalise_names=False)
for _name in (
    "plan",
    "optimize",
    "track",
    "sweep",
    "analyse",
    "report",
    "fmu",
    "codegen",
    "bench",
    "demo",
    "cache",
):
    COMMANDS.register(_name, f"dmeda_ctrl.commands.{_name}")

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 128 + int(signal.SIGTERM)

_OUTPUT_TAG = "_dmeda_output__"
_INPUT_TAG = "_dmeda_input__"


class ArgumentParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line on stderr and exit status 2.

    Any argument that starts with ``-`` followed by a digit or a point (``-1``, ``-1,0``,
    ``-.5``), or that is ``-inf``/``-nan``, is taken as a value, so ``--start -1,0`` and
    ``--dt -inf`` reach the option's own check.  An option is only its whole name: a prefix
    is not taken for the one option it begins (``--out``, the output folder of ``sweep``,
    would be ``track``'s ``--output``, the controlled state); an unknown option is named with
    the closest of the chosen command's ("did you mean").

    Parameters
    ----------
    *args, **kwargs
        As for :class:`argparse.ArgumentParser`.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\.?\d|inf(inity)?$|nan$)", re.IGNORECASE)

    def parse_args(self, args: Sequence[str] | None = None, namespace: Any = None) -> Any:  # type: ignore[override]
        """As :meth:`argparse.ArgumentParser.parse_args`; arguments left over are refused by the
        chosen (sub)command's parser, an unknown option with the closest of its options.

        Parameters
        ----------
        args : sequence of str, optional
            The arguments (default ``sys.argv[1:]``).
        namespace : argparse.Namespace, optional
            Where to store them.

        Returns
        -------
        argparse.Namespace
            The parsed arguments.
        """
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            _refuse(self._chosen(parsed), extras)
        return parsed

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: Any = None) -> Any:  # type: ignore[override]
        """As :meth:`argparse.ArgumentParser.parse_known_args`, remembering the arguments: an
        unknown option is then named before a missing command or argument (``dmeda --vers``).

        Parameters
        ----------
        args, namespace
            As for :meth:`parse_args`.

        Returns
        -------
        tuple
            The namespace and the arguments left over.
        """
        self._given = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(args, namespace)

    def _unknown_options(self) -> list[str]:
        """The arguments given to this parser that look like options it does not have (up to
        ``--``; values that are negative numbers are not options)."""
        given = getattr(self, "_given", [])
        given = given[: given.index("--")] if "--" in given else given
        known = set(self._option_string_actions)
        return [
            g
            for g in given
            if g.startswith("-")
            and len(g) > 1
            and g.split("=", 1)[0] not in known
            and not self._negative_number_matcher.match(g)
            and (g.startswith("--") or len(g) == 2)
        ]

    def _chosen(self, parsed: argparse.Namespace) -> argparse.ArgumentParser:
        """The innermost parser of the subcommands named in *parsed* (this one without any)."""
        parser: argparse.ArgumentParser = self
        while True:
            subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
            name = getattr(parsed, subs[0].dest, None) if subs else None
            if not subs or name not in subs[0].choices:
                return parser
            parser = subs[0].choices[name]

    def error(self, message: str) -> NoReturn:
        """Print *message* as one line and exit with status 2.

        Parameters
        ----------
        message : str
            The problem.

        Returns
        -------
        NoReturn
            Never returns: raises :class:`SystemExit` with status 2.
        """
        unknown = (
            self._unknown_options() if message.startswith("the following arguments are required") else []
        )
        if unknown:  # argparse checks what is required first; what the user mistyped says more
            self._given = []
            _refuse(self, unknown)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {' '.join(message.split())}\n")


def _refuse(parser: argparse.ArgumentParser, extras: Sequence[str]) -> NoReturn:
    """Refuse arguments *parser* does not know, with the closest of its options."""
    known = [o for a in parser._actions for o in a.option_strings if o.startswith("--")]
    first = next((e.split("=", 1)[0] for e in extras if e.startswith("--")), None)
    hint = suggest(first, known) if first else ""
    parser.error(f"unrecognized arguments: {' '.join(extras)}{hint}")


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM (handled like SIGINT)."""


# --------------------------------------------------------------------------- file options
def _tag(parser: argparse.ArgumentParser, tag: str, action: argparse.Action) -> argparse.Action:
    label = action.option_strings[-1] if action.option_strings else (action.metavar or action.dest)
    parser.set_defaults(**{f"{tag}{action.dest}": str(label)})
    return action


def add_output_file(parser: argparse.ArgumentParser, *flags: str, **kwargs: Any) -> argparse.Action:
    """Add an option naming an output file (part of the run's output transaction).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The (sub)command's parser.
    *flags : str
        Option strings (``"--csv"``).
    **kwargs
        As for :meth:`argparse.ArgumentParser.add_argument`.

    Returns
    -------
    argparse.Action
        The option's action, tagged as an output.
    """
    return _tag(parser, _OUTPUT_TAG, parser.add_argument(*flags, **kwargs))


def add_input_file(parser: argparse.ArgumentParser, *flags: str, **kwargs: Any) -> argparse.Action:
    """Add an argument naming an input file (no output of the run may be that file).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The (sub)command's parser.
    *flags : str
        Option strings, or the name of a positional argument.
    **kwargs
        As for :meth:`argparse.ArgumentParser.add_argument`.

    Returns
    -------
    argparse.Action
        The argument's action, tagged as an input.
    """
    return _tag(parser, _INPUT_TAG, parser.add_argument(*flags, **kwargs))


def add_output_folder(parser: argparse.ArgumentParser, help: str) -> None:
    """Add ``--out DIR`` (required) and ``--force`` (replace earlier dmeda output).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser.
    help : str
        Help text of ``--out``.
    """
    parser.add_argument("--out", required=True, metavar="DIR", help=help)
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace DIR if it holds earlier output of dmeda (never other files)",
    )


def declared_files(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """The output and input files named on the command line, by option.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.

    Returns
    -------
    (dict, dict)
        ``({"--csv": "x.csv", ...}, {"--config": "c.toml", ...})``; options not given map
        to ``None``.
    """
    found: dict[str, dict[str, Any]] = {_OUTPUT_TAG: {}, _INPUT_TAG: {}}
    for key, label in vars(args).items():
        for tag, into in found.items():
            if key.startswith(tag):
                into[label] = getattr(args, key[len(tag) :], None)
    return found[_OUTPUT_TAG], found[_INPUT_TAG]


# --------------------------------------------------------------------------- parser
def _common_options(config: bool = True) -> ArgumentParser:
    """``-v``, ``-q`` and (for commands that read a configuration) ``--config``."""
    common = ArgumentParser(add_help=False)
    common.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=argparse.SUPPRESS,
        help="show tracebacks and progress details",
    )
    common.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=argparse.SUPPRESS,
        help="no progress or information on stderr (errors are still reported)",
    )
    if config:
        add_input_file(
            common,
            "--config",
            metavar="FILE",
            default=argparse.SUPPRESS,
            help="TOML configuration file (sections robot, kinematic, dynamic, eso)",
        )
    return common


def build_parser() -> ArgumentParser:
    """Build the full ``dmeda`` parser with every registered subcommand.

    Returns
    -------
    ArgumentParser
        The parser; after parsing, ``args._run`` is the chosen subcommand's ``run``.
    """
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


# --------------------------------------------------------------------------- output
def emit(
    args: argparse.Namespace, payload: Mapping[str, Any], text: str | Callable[[], str] | None = None
) -> None:
    """Report *payload*: one JSON object on stdout with ``--json``, else *text*.

    The JSON object carries ``"schema"`` and a ``"versions"`` block besides *payload*.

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
        obj = {"schema": JSON_SCHEMA, **dict(payload)}
        obj.setdefault("versions", versions())
        sys.stdout.write(dumps_json(obj) + "\n")
        return
    if callable(text):
        text = text()
    if text is None:
        text = "\n".join(f"{k}: {v}" for k, v in payload.items())
    sys.stdout.write(text.rstrip("\n") + "\n")


def info(args: argparse.Namespace, message: str) -> None:
    """Write a progress or information line on stderr, unless ``--quiet`` or ``--json``.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments.
    message : str
        The line.
    """
    if getattr(args, "quiet", False) or getattr(args, "json", False):
        return
    sys.stderr.write(message.rstrip("\n") + "\n")
    sys.stderr.flush()


def _one_line(exc: BaseException) -> str:
    msg = str(exc).strip() or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and not isinstance(exc, DmedaError):
        msg = f"{exc.strerror or type(exc).__name__}: {exc.filename}"  # no "[Errno N]"
    return " ".join(msg.split())


def _warning_text(message: Warning | str) -> tuple[str, str]:
    """(key, text) of a warning: one key for every compiler failure of a run."""
    if isinstance(message, CompilerWarning):
        reason = " ".join(message.reason.split())
        return (
            "compiler",
            f"compiled code unavailable ({reason}); running slower without it (set CC to a working C compiler)",
        )
    text = " ".join(str(message).split())
    return text, text


@contextlib.contextmanager
def _plain_warnings(prog: str) -> Iterator[None]:
    """Within the block, each distinct warning is one line ``prog: warning: ...`` on stderr."""
    shown: set[str] = set()

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        key, text = _warning_text(message)
        if key not in shown:
            shown.add(key)
            sys.stderr.write(f"{prog}: warning: {text}\n")

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        raise Terminated(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    outputs, inputs = declared_files(args)
    with OutputFiles(outputs, inputs) as files:
        status = args._run(args)
        status = EXIT_OK if status is None else int(status)
        if status != EXIT_OK:
            files.rollback()
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmeda`` console script.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 success, 1 failed computation, 2 bad usage or input, 130 interrupted,
        143 terminated.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    verbose = bool(getattr(args, "verbose", False))
    prog = parser._chosen(args).prog  # "dmeda fmu cosim": the command as its usage errors name it
    with _sigterm_as_interrupt(), _plain_warnings(prog):
        try:
            clean_stale_fmu_folders()
            return _run(args)
        except Terminated:
            sys.stderr.write(f"{prog}: terminated\n")
            return EXIT_TERMINATED
        except KeyboardInterrupt:
            sys.stderr.write(f"{prog}: interrupted\n")
            return EXIT_INTERRUPTED
        except (DmedaError, ValueError, OSError) as exc:
            if verbose:
                traceback.print_exc()
            sys.stderr.write(f"{prog}: error: {_one_line(exc)}\n")
            return EXIT_USAGE if is_input_error(exc) else EXIT_FAILED
        except RecursionError as exc:
            if verbose:
                traceback.print_exc()
            sys.stderr.write(f"{prog}: error: input nested too deeply ({_one_line(exc)})\n")
            return EXIT_USAGE
        except MemoryError:
            if verbose:
                traceback.print_exc()
            sys.stderr.write(f"{prog}: error: out of memory (a limit of dmeda_ctrl.limits may be too high)\n")
            return EXIT_FAILED
        except Exception as exc:  # noqa: BLE001 - last-resort report, one line unless -v
            if verbose:
                traceback.print_exc()
            sys.stderr.write(f"{prog}: internal error: {type(exc).__name__}: {_one_line(exc)}\n")
            return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
