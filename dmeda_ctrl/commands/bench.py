"""``dmeda bench``: placeholder registration; the owning issue replaces this module."""

from __future__ import annotations

import argparse

from ..errors import DmedaError

HELP = "bench (under construction)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    raise DmedaError("dmeda bench is not available in this build yet")
