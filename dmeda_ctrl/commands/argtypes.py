"""Argument types of the ``dmeda`` command line: numbers and grid points checked as they are parsed.

Each is a callable for ``argparse``'s ``type=``: it returns the value, or raises
:class:`argparse.ArgumentTypeError` naming what was expected and what was given, which the
parser reports as one line and exit status 2.  Integers are also accepted in floating-point
form when integral (``1e3``), as the limits of sizes and budgets are usually written.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = [
    "nonnegative_int",
    "positive_int",
    "finite_float",
    "nonnegative_float",
    "positive_float",
    "parse_point",
]


def _integer(text: str) -> int | None:
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value.is_integer() else None


def _int_type(text: str, low: int, expected: str) -> int:
    value = _integer(text)
    if value is None or value < low:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """Argument type: an integer >= 0 (``1e3`` accepted when integral).

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    int
        The value; a bad one raises ``argparse.ArgumentTypeError`` naming it.
    """
    return _int_type(text, 0, "non-negative integer")


def positive_int(text: str) -> int:
    """Argument type: an integer >= 1 (``1e8`` accepted, then checked against the limits).

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    int
        The value; a bad one raises ``argparse.ArgumentTypeError`` naming it.
    """
    return _int_type(text, 1, "positive integer")


def _float_type(text: str, expected: str, ok: Callable[[float], bool]) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """Argument type: a finite number.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
        The value; NaN, ±inf or no number raises ``argparse.ArgumentTypeError``.
    """
    return _float_type(text, "finite number", lambda v: True)


def nonnegative_float(text: str) -> float:
    """Argument type: a finite number >= 0.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
        The value; a bad one raises ``argparse.ArgumentTypeError`` naming it.
    """
    return _float_type(text, "finite number >= 0", lambda v: v >= 0)


def positive_float(text: str) -> float:
    """Argument type: a finite number > 0.

    Parameters
    ----------
    text : str
        The argument.

    Returns
    -------
    float
        The value; a bad one raises ``argparse.ArgumentTypeError`` naming it.
    """
    return _float_type(text, "finite number > 0", lambda v: v > 0)


def parse_point(text: str, name: str = "point") -> tuple[int, ...]:
    """Parse ``"X,Y"`` or ``"X,Y,Z"`` into a tuple of ints (for ``--start``/``--goal``).

    Parameters
    ----------
    text : str
        The argument.
    name : str
        Option name for messages.

    Returns
    -------
    tuple of int
        Two or three grid coordinates (x, y[, z]).
    """
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"{name} must be X,Y or X,Y,Z, got {text!r}")
    try:
        return tuple(int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must be integers, got {text!r}") from None
