"""models/input_disturbance.py: the ``--disturbance NAME:KIND:AMPLITUDE[:PERIOD]`` of a loop's run."""

from __future__ import annotations

import re

import numpy as np
import pytest

from dmeda_ctrl.errors import ModelError
from dmeda_ctrl.models import input_disturbance, loop_run
from dmeda_ctrl.models.input_disturbance import DISTURBANCE_KINDS, InputDisturbance


@pytest.mark.parametrize(
    "spec, message",
    [
        ("F", "must be NAME:step|square|sine:AMPLITUDE"),
        ("F:step", "must be NAME:step|square|sine:AMPLITUDE"),
        (":step:1", "must be NAME:step"),
        ("F:stpe:1", "unknown kind 'stpe'; did you mean 'step'?"),
        ("F:step:x", "the amplitude 'x' is not a number"),
        ("F:step:nan", "amplitude must be finite"),
        ("F:step:1:2", "a step has no period"),
        ("F:sine:1", "a sine needs a period"),
        ("F:square:1:0", "period must be > 0"),
        ("F:square:1:-2", "period must be > 0"),
        ("F:sine:1:inf", "period must be finite"),
    ],
)
def test_bad_disturbance_strings(spec, message):
    with pytest.raises(ModelError, match=re.escape(message)):
        InputDisturbance.parse(spec)


def test_the_waveforms_and_their_strings():
    """step: A from t = 0; square: +A then −A per half period; sine: A sin(2π t / T)."""
    t = np.array([0.0, 0.1, 0.3, 0.5, 0.7])
    for spec, expected in (
        ("F:step:2", [2.0, 2.0, 2.0, 2.0, 2.0]),
        ("F:square:2:0.4", [2.0, 2.0, -2.0, 2.0, -2.0]),
        ("F:sine:2:0.4", list(2.0 * np.sin(2 * np.pi * t / 0.4))),
    ):
        d = InputDisturbance.parse(spec)
        assert d.describe() == spec and d.kind in DISTURBANCE_KINDS
        values = [float(d.part().expr(tt)) for tt in t]
        np.testing.assert_allclose(values, expected, rtol=0, atol=1e-12)


def test_the_old_import_names_are_the_same_objects():
    assert loop_run.InputDisturbance is input_disturbance.InputDisturbance
    assert loop_run.DISTURBANCE_KINDS is input_disturbance.DISTURBANCE_KINDS


def test_the_option_without_a_disturbance_is_none_and_any_other_is_parsed():
    assert InputDisturbance.from_option(None) is None
    assert InputDisturbance.from_option("none") is None
    assert InputDisturbance.from_option("F:square:2:0.4") == InputDisturbance.parse("F:square:2:0.4")
    with pytest.raises(ModelError, match=re.escape("unknown kind 'stpe'")):
        InputDisturbance.from_option("F:stpe:1")
