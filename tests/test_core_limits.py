"""dmeda_ctrl.limits: named resource limits, checked before allocating, raised by their variable."""

from __future__ import annotations

import math

import pytest

from dmeda_ctrl.errors import ConfigError, LimitError
from dmeda_ctrl.limits import LIMITS, check_limit, limit_value


def test_every_limit_has_its_documented_variable_and_default(monkeypatch):
    """The table of the module docstring, entry by entry, and the default in force without a variable."""
    expected = {
        "samples": ("DMEDA_MAX_SAMPLES", 50_000_000),
        "cells": ("DMEDA_MAX_CELLS", 50_000_000),
        "input_bytes": ("DMEDA_MAX_INPUT_BYTES", 256 * 2**20),
        "fmu_bytes": ("DMEDA_MAX_FMU_BYTES", 2**30),
        "fmu_ratio": ("DMEDA_MAX_FMU_RATIO", 200),
        "batch": ("DMEDA_MAX_BATCH", 1_000_000),
        "population": ("DMEDA_MAX_POPULATION", 1_000_000),
        "workers": ("DMEDA_MAX_WORKERS", 64),
    }
    assert sorted(LIMITS[n].name for n in LIMITS.names()) == sorted(expected)  # names() normalised
    for name, (variable, default) in expected.items():
        lim = LIMITS[name]
        assert (lim.variable, lim.default) == (variable, default)
        monkeypatch.delenv(variable, raising=False)
        assert limit_value(name) == default
        monkeypatch.setenv(variable, " ")  # blank: the default
        assert limit_value(name) == default


def test_the_variable_raises_the_limit_and_the_message_names_it(monkeypatch):
    monkeypatch.setenv("DMEDA_MAX_SAMPLES", "1e3")
    assert limit_value("samples") == 1000
    check_limit("samples", 1000, "a run")  # at the limit: allowed
    with pytest.raises(
        LimitError, match=r"^a run needs 1e\+03 samples, more than the limit of 1e\+03"
    ) as info:
        check_limit("samples", 1001, "a run")
    assert str(info.value).endswith("(set DMEDA_MAX_SAMPLES to raise it)")
    assert isinstance(info.value, ValueError)  # typed errors subclass built-ins


@pytest.mark.parametrize("requested", [math.inf, math.nan])
def test_infinite_and_nan_requests_are_over_any_limit(requested):
    with pytest.raises(LimitError, match="more than the limit of 5e\\+07 \\(set DMEDA_MAX_CELLS"):
        check_limit("cells", requested, "a map")


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("lots", "DMEDA_MAX_WORKERS must be a number, got 'lots'"),
        ("0", "DMEDA_MAX_WORKERS must be >= 1, got '0'"),
    ],
)
def test_a_bad_variable_is_a_config_error(monkeypatch, value, message):
    monkeypatch.setenv("DMEDA_MAX_WORKERS", value)
    with pytest.raises(ConfigError, match=message):
        limit_value("workers")


def test_an_unknown_limit_is_refused_with_a_suggestion():
    with pytest.raises(ConfigError, match="did you mean 'samples'"):
        check_limit("sample", 1, "x")
