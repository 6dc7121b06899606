"""dmeda_ctrl.options: option dataclasses from mappings (unknown names with "did you mean") and the
value checks every option set uses."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dmeda_ctrl.config import KinematicGains
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.options import (
    as_float_tuple,
    field_names,
    from_mapping,
    replace,
    require_bool,
    require_choice,
    require_finite,
    require_in_range,
    require_int,
    require_nonnegative,
    require_positive,
)


def test_from_mapping_and_replace():
    k = from_mapping(KinematicGains, {"kx": 1.0}, ky=2.0)
    assert k == KinematicGains(kx=1.0, ky=2.0)
    with pytest.raises(ConfigError, match="did you mean 'ktheta'"):
        replace(k, kteta=1.0)
    assert replace(k, ktheta=3.0).ktheta == 3.0


@dataclasses.dataclass(frozen=True)
class _Opts:
    rate: float = 1.0
    steps: int = 3


def test_from_mapping_lists_the_valid_names_and_wraps_type_errors():
    assert from_mapping(_Opts, {"rate": 2.0}, steps=5) == _Opts(2.0, 5)
    assert from_mapping(_Opts, {"steps": 1}, steps=4).steps == 4  # the keyword wins
    with pytest.raises(
        ConfigError,
        match=r"unknown option 'rte' in \[solver\]; did you mean 'rate'\? valid names: rate, steps",
    ):
        from_mapping(_Opts, {"rte": 2.0}, where="[solver]")
    with pytest.raises(
        ConfigError, match="unknown option 'zzz' in _Opts valid names"
    ):  # no close match, no hint
        from_mapping(_Opts, zzz=1)
    assert field_names(_Opts) == ["rate", "steps"]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: require_finite("dt", math.nan), "dt must be finite, got nan"),
        (lambda: require_finite("dt", True), "dt must be a number, got True"),
        (lambda: require_finite("dt", "x"), "dt must be a number, got 'x'"),
        (lambda: require_positive("dt", 0), "dt must be > 0, got 0"),
        (lambda: require_nonnegative("dt", -1), "dt must be >= 0, got -1"),
        (lambda: require_in_range("a", 1.0, 0, 1, high_open=True), r"a must be in \[0, 1\), got 1.0"),
        (lambda: require_in_range("a", 0.0, 0, 1, low_open=True), r"a must be in \(0, 1\], got 0.0"),
        (lambda: require_int("n", 2.0), "n must be an integer, got 2.0"),
        (lambda: require_int("n", True), "n must be an integer, got True"),
        (lambda: require_int("n", 0, low=1), "n must be an integer >= 1, got 0"),
        (lambda: require_int("n", 5, high=4), "n must be an integer <= 4, got 5"),
        (lambda: require_bool("b", 1), "b must be true or false, got 1"),
        (
            lambda: require_choice("m", "rk5", ["rk4", "cvodes"]),
            "m must be one of rk4, cvodes, got 'rk5'; did you mean 'rk4'",
        ),
        (lambda: as_float_tuple("f", [1, 2], 3), "f must have 3 entries, got 2"),
        (lambda: as_float_tuple("f", [1, -2, 3], 3, nonnegative=True), r"f\[1\] must be >= 0, got -2"),
    ],
)
def test_value_checks_name_the_value_and_what_was_given(call, message):
    with pytest.raises(ConfigError, match=f"^{message}"):
        call()


def test_value_checks_return_the_checked_value_and_raise_the_given_error():
    assert require_in_range("a", 1.0, 0, 1) == 1.0 and require_in_range("a", 0.0, 0, 1) == 0.0  # closed ends
    assert require_int("n", np.int64(3), low=3, high=3) == 3 and type(require_int("n", np.int64(3))) is int
    assert require_bool("b", np.bool_(True)) is True
    assert as_float_tuple("f", 2, 3) == (2.0, 2.0, 2.0)
    assert require_choice("m", "rk4", ("rk4", "cvodes")) == "rk4"
    with pytest.raises(ValueError, match="dt must be > 0"):
        require_positive("dt", -1.0, error=ValueError)
