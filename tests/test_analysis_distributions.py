"""analysis.distributions: each distribution against its definition, the search boxes, the
specification grammar and its errors.

Written for the mutation run of ``analysis/distributions.py`` (``.ci/mutation``): the quantile
transforms are checked against scipy.stats' own quantile functions, the boxes and messages
against the module's table, not against the code's own arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from dmeda_ctrl.analysis.distributions import (
    DISTRIBUTIONS,
    Distribution,
    parse_distribution,
    parse_distribution_list,
)
from dmeda_ctrl.analysis.robot_sweep import LoopSpec
from dmeda_ctrl.analysis.robustness_design import parse_distributions
from dmeda_ctrl.errors import ConfigError

U = np.array([1e-6, 0.1, 0.25, 0.5, 0.75, 0.9, 1 - 1e-6])


@pytest.mark.parametrize(
    ("dist", "nominal", "ppf"),
    [
        (Distribution("normal", 20.0, 2.0), 7.0, stats.norm(20.0, 2.0).ppf),
        (Distribution("uniform", 1.5, 2.5), 7.0, stats.uniform(1.5, 1.0).ppf),
        (Distribution("scale", 0.8, 1.2), 5.0, lambda u: 5.0 * stats.uniform(0.8, 0.4).ppf(u)),
        (Distribution("scale", 0.8, 1.2), -5.0, lambda u: -5.0 * stats.uniform(0.8, 0.4).ppf(u)),
        (Distribution("loguniform", 0.01, 100.0), 7.0, stats.loguniform(0.01, 100.0).ppf),
    ],
    ids=["normal", "uniform", "scale", "scale-negative-nominal", "loguniform"],
)
def test_values_are_the_quantile_functions_of_scipy_stats(dist, nominal, ppf):
    """Written against a mutation-run survivor of analysis/distributions.py."""
    np.testing.assert_allclose(dist.values(U, nominal), ppf(U), rtol=1e-12, atol=1e-12)


def test_design_points_at_0_and_1_are_clipped_to_finite_values():
    """u = 0 or 1 (a random design can give 0) maps 1e-12 inside (0, 1), so even the normal
    quantile stays finite (about ±7 standard deviations).

    Written against a mutation-run survivor of analysis/distributions.py.
    """
    normal = Distribution("normal", 0.0, 1.0).values(np.array([0.0, 1.0]), 0.0)
    np.testing.assert_allclose(normal, stats.norm.ppf([1e-12, 1.0 - 1e-12]), rtol=1e-12)
    assert -7.1 < normal[0] < -7.0 < 7.0 < normal[1] < 7.1
    uniform = Distribution("uniform", 2.0, 3.0).values(np.array([0.0, 1.0]), 0.0)
    np.testing.assert_allclose(uniform, [2.0 + 1e-12, 3.0 - 1e-12], rtol=0, atol=1e-15)
    assert uniform[0] > 2.0 and uniform[1] < 3.0
    np.testing.assert_allclose(
        Distribution("loguniform", 1.0, math.e).values(np.array([0.0, 1.0]), 0.0),
        np.exp([1e-12, 1.0 - 1e-12]),
        rtol=1e-15,
    )


@pytest.mark.parametrize(
    ("dist", "nominal", "box"),
    [
        (Distribution("normal", 20.0, 2.0), 7.0, (14.0, 26.0)),  # mean ± 3 std
        (Distribution("uniform", 1.5, 2.5), 7.0, (1.5, 2.5)),
        (Distribution("scale", 0.8, 1.2), 5.0, (4.0, 6.0)),
        (Distribution("scale", 0.8, 1.2), -5.0, (-6.0, -4.0)),  # sorted for a negative nominal
        (Distribution("loguniform", 0.01, 100.0), 7.0, (0.01, 100.0)),
    ],
)
def test_the_worst_case_box(dist, nominal, box):
    """Written against a mutation-run survivor of analysis/distributions.py."""
    assert dist.bounds(nominal) == pytest.approx(box, rel=1e-15)


def test_a_distribution_prints_as_it_is_written():
    """Written against a mutation-run survivor of analysis/distributions.py."""
    assert str(Distribution("normal", 20.0, 2.0)) == "normal(20, 2)"
    assert str(Distribution("loguniform", 0.001, 1e6)) == "loguniform(0.001, 1e+06)"


@pytest.mark.parametrize(
    ("kind", "a", "b", "match"),
    [
        ("normal", math.nan, 1.0, r"^normal: mean must be finite, got nan$"),
        ("normal", 1.0, math.inf, r"^normal: std must be finite, got inf$"),
        ("uniform", -math.inf, 1.0, r"^uniform: low must be finite, got -inf$"),
        ("scale", 0.5, math.nan, r"^scale: high must be finite, got nan$"),
        ("normal", 1.0, 0.0, r"^normal: std must be > 0, got 0$"),
        ("uniform", 2.0, 2.0, r"^uniform: low must be < high, got \(2, 2\)$"),
        ("scale", 1.2, 0.8, r"^scale: low must be < high, got \(1.2, 0.8\)$"),
        ("loguniform", 0.0, 1.0, r"^loguniform: low must be > 0, got 0$"),
        ("loguniform", -2.0, 1.0, r"^loguniform: low must be > 0, got -2$"),
    ],
)
def test_invalid_arguments_are_named(kind, a, b, match):
    """Written against a mutation-run survivor of analysis/distributions.py."""
    with pytest.raises(ConfigError, match=match):
        Distribution(kind, a, b)


def test_valid_edge_arguments_are_accepted():
    """A normal needs only std > 0 (its mean may be anything, also negative), the others only
    low < high (negative lows too, except loguniform).

    Written against a mutation-run survivor of analysis/distributions.py.
    """
    assert Distribution("normal", -3.0, 1e-9).bounds(0.0) == pytest.approx((-3.0, -3.0), abs=1e-8)
    assert Distribution("uniform", -2.0, -1.0).bounds(0.0) == (-2.0, -1.0)
    assert Distribution("scale", -1.0, 1.0).bounds(2.0) == (-2.0, 2.0)
    assert Distribution("loguniform", 1e-300, 1e-299).bounds(0.0) == (1e-300, 1e-299)


def test_unknown_kinds_suggest_the_nearest_and_list_the_valid_ones():
    """Written against a mutation-run survivor of analysis/distributions.py."""
    valid = "valid: " + ", ".join(DISTRIBUTIONS)
    with pytest.raises(
        ConfigError, match=r"^unknown distribution 'unifrom'; did you mean 'uniform'\? "
    ) as err:
        Distribution("unifrom", 0.0, 1.0)
    assert str(err.value).endswith(valid)
    with pytest.raises(ConfigError, match=r"^unknown distribution 'xyz' valid: ") as err:  # nothing close
        Distribution("xyz", 0.0, 1.0)
    assert "did you mean" not in str(err.value) and str(err.value).endswith(valid)


def test_the_specification_grammar():
    """Written against a mutation-run survivor of analysis/distributions.py."""
    assert parse_distribution("mass=normal(20,2)") == ("mass", Distribution("normal", 20.0, 2.0))
    assert parse_distribution("  friction_theta = uniform( 1.5 , 2.5 )  ") == (
        "friction_theta",
        Distribution("uniform", 1.5, 2.5),
    )
    assert parse_distribution("_k2=loguniform(1e-3,1E2)") == ("_k2", Distribution("loguniform", 1e-3, 100.0))
    for bad in ("2mass=normal(20,2)", "mass=normal 20,2", "mass=normal((20,2))", "mass=normal(20,2)x", ""):
        with pytest.raises(ConfigError, match=r"^parameter distribution must look like NAME=KIND\(A,B\)"):
            parse_distribution(bad)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "mass=normal(20,2,3)",
            r"^normal takes 2 arguments \(mean, std\), got '20,2,3' in 'mass=normal\(20,2,3\)'$",
        ),
        ("mass=uniform()", r"^uniform takes 2 arguments \(low, high\), got '' in"),
        ("mass=scale(1)", r"^scale takes 2 arguments \(low, high\)"),
        ("mass=gauss(1,2,3)", r"^unknown distribution 'gauss'"),  # the kind first
        ("mass=gauss(1)", r"^unknown distribution 'gauss'"),
        ("mass=normal(twenty,2)", r"^distribution arguments must be numbers, got 'twenty,2' in"),
    ],
)
def test_malformed_arguments(text, match):
    """Written against a mutation-run survivor of analysis/distributions.py."""
    with pytest.raises(ConfigError, match=match):
        parse_distribution(text)


def test_a_list_keeps_its_order_and_names_each_parameter_once():
    """Written against a mutation-run survivor of analysis/distributions.py."""
    out = parse_distribution_list(["b=normal(0,1)", "a=uniform(0,1)", "c=scale(0.5,2)"])
    assert list(out) == ["b", "a", "c"]
    assert out["c"] == Distribution("scale", 0.5, 2.0)
    with pytest.raises(ConfigError, match=r"^parameter 'a' is given twice$"):
        parse_distribution_list(["a=normal(0,1)", "b=normal(0,1)", "a=uniform(0,1)"])
    with pytest.raises(ConfigError, match=r"^give at least one parameter distribution"):
        parse_distribution_list([])


@pytest.mark.parametrize(
    "text, match",
    [
        ("mass=nromal(20,2)", "unknown distribution 'nromal'; did you mean 'normal'"),
        ("mass=normal(20)", "normal takes 2 arguments"),
        ("mass=uniform(3,1)", "low must be < high"),
        ("mass=normal(20,-1)", "std must be > 0"),
        ("mass=loguniform(0,1)", "low must be > 0"),
        ("mass=normal(20,abc)", "must be numbers"),
        ("mass", "must look like NAME=KIND"),
        ("mass=normal(20,inf)", "std must be finite"),
        ("mass=truncnormal(20,2,5)", "truncnormal takes 2 or 4 arguments"),
        ("mass=truncnormal(20,2,5,1)", r"truncnormal: low must be < high, got \(5, 1\)"),
        ("mass=truncnormal(20,2,nan,1)", "truncnormal: low must be < high"),
        ("mass=truncnormal(20,0)", "truncnormal: std must be > 0"),
        ("mass=uniform(1,2,3)", "uniform takes 2 arguments"),
    ],
)
def test_bad_distributions_are_one_line_errors(text, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_distribution(text)
    assert "\n" not in str(info.value)


def test_a_normal_within_the_bounds_at_its_reach_is_taken():
    """mass=normal(20,2) reaches 20 ± 7.03·2 = [5.93, 34.07] kg: within mass > 0, so taken; its
    reach is exactly that of its quantiles (the design points stop 1e-12 from 0 and 1)."""
    from scipy.special import ndtri

    from dmeda_ctrl.analysis.distributions import NORMAL_REACH, U_MARGIN

    assert NORMAL_REACH == float(ndtri(1.0 - U_MARGIN)) >= float(-ndtri(U_MARGIN))
    d = Distribution("normal", 20.0, 2.0)
    lo, hi = d.support(20.0)
    ends = d.values(np.array([0.0, 1.0]), 20.0)
    assert lo <= ends[0] < lo + 1e-4 and ends[1] == pytest.approx(hi, abs=1e-12)
    loop = LoopSpec(reference="line").build()
    assert parse_distributions(["mass=normal(20,2)"], loop)["mass"] == d
