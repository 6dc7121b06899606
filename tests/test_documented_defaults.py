"""Documented defaults are the real ones.

A numpydoc entry ``name : type, default VALUE`` (``Parameters`` or ``Attributes``) states a
default.  Each planner's options class states every one of its defaults so (a field it
inherits from a shared options class, in that class's docstring), and each
planner class its default termination (``Default termination: ``Termination(...)````);
some analysis functions and results state theirs.  These tests read the docstrings as a
user would and hold the code to them: a changed default must change its documentation too.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import re

import numpy as np
import pytest

from dmeda_ctrl.analysis import loops, observer
from dmeda_ctrl.planners import antwalk, grid
from dmeda_ctrl.planners.base import PLANNERS
from dmeda_ctrl.terminations import Termination

NAMES = PLANNERS.names()
_ENTRY = re.compile(r"^(\w+) : [^\n]*?, default (.+)$")
_TERMINATION = re.compile(r"Default termination: ``(Termination\(.*?\))``", re.S)


def _documented(obj: object, section: str = "Attributes") -> dict[str, object]:
    """``name -> default`` of a numpydoc section of *obj*'s docstring."""
    doc = inspect.cleandoc(obj.__doc__ or "")
    head = f"{section}\n{'-' * len(section)}\n"
    if head not in doc:
        return {}
    out: dict[str, object] = {}
    for line in doc.split(head, 1)[1].splitlines():
        match = _ENTRY.match(line)
        if match:
            out[match.group(1)] = ast.literal_eval(match.group(2))
    return out


def _documented_options(cls: type) -> dict[str, object]:
    """``name -> default`` stated by options class *cls* and the option classes it inherits
    from (a subclass's own statement wins, as its field would)."""
    out: dict[str, object] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update(_documented(klass))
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


def test_the_options_reader_takes_an_inherited_default_from_the_class_that_states_it():
    @dataclasses.dataclass(frozen=True)
    class Shared:
        """Shared.

        Attributes
        ----------
        a : int, default 1
        b : int, default 2
        """

        a: int = 1
        b: int = 2

    @dataclasses.dataclass(frozen=True)
    class Own(Shared):
        """Own.

        Attributes
        ----------
        b : int, default 5
        c : str, default "x"
        """

        b: int = 5
        c: str = "x"

    assert _documented_options(Own) == {"a": 1, "b": 5, "c": "x"}
    assert _documented_options(Shared) == {"a": 1, "b": 2}


@pytest.mark.parametrize("name", NAMES)
def test_every_option_default_is_documented_and_true(name):
    options = PLANNERS.get(name).Options
    documented = _documented_options(options)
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


@pytest.mark.parametrize(
    ("function", "names"),
    [
        (observer.recommend_bandwidth, {"candidates"}),
        (grid.grid_map, {"inflate", "cell_size"}),
        (antwalk.heuristic_log_eta, {"epsilon"}),
    ],
)
def test_documented_function_defaults_are_the_signatures(function, names):
    documented = _documented(function, "Parameters")
    assert set(documented) >= names
    signature = inspect.signature(function).parameters
    for name, value in documented.items():
        default = signature[name].default
        assert (tuple(default) if isinstance(value, tuple) else default) == value, name


def test_the_documented_candidate_grid_is_the_module_constant():
    documented = _documented(observer.recommend_bandwidth, "Parameters")
    assert documented["candidates"] == observer.DEFAULT_CANDIDATES


def test_documented_result_defaults_are_the_fields():
    documented = _documented(loops.ChannelLoop)
    assert documented == {"open_loop_rhp_poles": 0}
    fields = {f.name: f.default for f in dataclasses.fields(loops.ChannelLoop)}
    assert fields["open_loop_rhp_poles"] == 0


def test_loop_analysis_default_grid_is_the_documented_one():
    """``omega`` defaults to ``np.logspace(-3, 5, 3000)``: passing that grid gives the same
    numbers, bit for bit."""
    doc = " ".join(loops.loop_analysis.__doc__.split())
    assert "default ``np.logspace(-3, 5, 3000)``" in doc
    default = json.dumps(loops.loop_analysis().to_dict(), sort_keys=True)  # NaN-safe equality
    assert default == json.dumps(
        loops.loop_analysis(omega=np.logspace(-3, 5, 3000)).to_dict(), sort_keys=True
    )


def test_the_heuristic_kernels_default_epsilon_is_the_planners():
    default = inspect.signature(antwalk.heuristic_log_eta).parameters["epsilon"].default
    for name in ("mmas", "de-mmaco", "iaco"):
        assert PLANNERS.get(name).Options().epsilon == default, name
