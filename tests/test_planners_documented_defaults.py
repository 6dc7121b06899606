"""Every planner's documented defaults are its real ones.

Each options class states every default in its numpydoc ``Attributes`` section
(``name : type, default VALUE``) and each planner class its default termination
(``Default termination: ``Termination(...)````).  These tests read the docstrings as a user
would and hold the code to them: a changed default must change its documentation too.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re

import pytest

from dmeda_ctrl.planners.base import PLANNERS
from dmeda_ctrl.termination import Termination

NAMES = PLANNERS.names()
_ENTRY = re.compile(r"^(\w+) : [^\n]*?, default (.+)$")
_TERMINATION = re.compile(r"Default termination: ``(Termination\(.*?\))``", re.S)


def _documented(cls: type) -> dict[str, object]:
    """``name -> default`` of the ``Attributes`` section of *cls*'s docstring."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    if "Attributes\n----------\n" not in doc:
        return {}
    section = doc.split("Attributes\n----------\n", 1)[1]
    out: dict[str, object] = {}
    for line in section.splitlines():
        match = _ENTRY.match(line)
        if match:
            out[match.group(1)] = ast.literal_eval(match.group(2))
    return out


def _termination(cls: type) -> dict[str, object]:
    match = _TERMINATION.search(" ".join((cls.__doc__ or "").split()))
    if match is None:
        return {}
    call = ast.parse(match.group(1), mode="eval").body
    assert isinstance(call, ast.Call) and not call.args
    return {k.arg: ast.literal_eval(k.value) for k in call.keywords}


def test_the_docstring_reader_reads_names_values_and_terminations():
    class Example:
        """Example.

        Attributes
        ----------
        a : int, default 3
            Text, default 99 (not a type line).
        b : tuple of float, default ((0.5, 1.0), (2.0, 3.0))
        c : str, default "x"
        d : float
            No default stated.
        """

    class Planner:
        """Default termination: ``Termination(max_evaluations=40,
        stagnation=None)``."""

    assert _documented(Example) == {"a": 3, "b": ((0.5, 1.0), (2.0, 3.0)), "c": "x"}
    assert _termination(Planner) == {"max_evaluations": 40, "stagnation": None}
    assert _termination(Example) == {}


@pytest.mark.parametrize("name", NAMES)
def test_every_option_default_is_documented_and_true(name):
    options = PLANNERS.get(name).Options
    documented = _documented(options)
    fields = {f.name: f.default for f in dataclasses.fields(options)}
    assert set(documented) == set(fields), f"{options.__name__}: undocumented {set(fields) - set(documented)}"
    built = options()  # the validated instance (tuples normalised to floats)
    for field, value in documented.items():
        assert fields[field] == value, f"{options.__name__}.{field}: code {fields[field]!r}, docs {value!r}"
        assert getattr(built, field) == value, field


@pytest.mark.parametrize("name", NAMES)
def test_every_default_termination_is_documented_and_true(name):
    planner = PLANNERS.get(name)
    documented = _termination(planner)
    assert documented, f"{planner.__name__} does not state its default termination"
    assert planner.default_termination == Termination(**documented)
    assert planner().termination == planner.default_termination
