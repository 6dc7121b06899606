"""dmeda_ctrl.commands.argtypes: each argument type returns the value, or refuses it with
argparse's error naming what was expected and what was given."""

from __future__ import annotations

import argparse

import pytest

from dmeda_ctrl import cli
from dmeda_ctrl.commands.argtypes import (
    finite_float,
    nonnegative_float,
    nonnegative_int,
    parse_point,
    positive_float,
    positive_int,
)


@pytest.mark.parametrize(
    ("kind", "text", "value"),
    [
        (nonnegative_int, "0", 0),
        (nonnegative_int, "1e3", 1000),  # integral floating-point form
        (positive_int, "7", 7),
        (positive_int, "2.0", 2),
        (finite_float, "-1.5", -1.5),
        (nonnegative_float, "0", 0.0),
        (positive_float, "1e-9", 1e-9),
    ],
)
def test_a_good_value_is_returned(kind, text, value):
    got = kind(text)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize(
    ("kind", "text", "expected"),
    [
        (nonnegative_int, "-1", "non-negative integer"),
        (nonnegative_int, "2.5", "non-negative integer"),
        (nonnegative_int, "inf", "non-negative integer"),
        (positive_int, "0", "positive integer"),
        (positive_int, "ten", "positive integer"),
        (finite_float, "nan", "finite number"),
        (finite_float, "-inf", "finite number"),
        (nonnegative_float, "-1e-300", "finite number >= 0"),
        (positive_float, "0", "finite number > 0"),
        (positive_float, "x", "finite number > 0"),
    ],
)
def test_a_bad_value_is_refused_naming_what_was_expected_and_given(kind, text, expected):
    with pytest.raises(argparse.ArgumentTypeError, match=f"^expected {expected}, got '{text}'$"):
        kind(text)


def test_parse_point():
    assert parse_point("3,4") == (3, 4)
    assert parse_point("1, 2, 3") == (1, 2, 3)
    with pytest.raises(argparse.ArgumentTypeError, match="X,Y"):
        parse_point("1")
    with pytest.raises(argparse.ArgumentTypeError, match="integers"):
        parse_point("a,b")


def test_the_types_are_still_importable_from_cli():
    assert (cli.nonnegative_int, cli.positive_float, cli.parse_point) == (
        nonnegative_int,
        positive_float,
        parse_point,
    )
