"""Robustness designs (analysis/robustness_design.py): distributions parsed against the loop's
parameters and physical bounds, the sampled designs (LHS, Sobol, random)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from conftest import ROBUSTNESS_SPECS as SPECS

from dmeda_ctrl.analysis.robustness import (
    Distribution,
    LoopSpec,
    parse_distributions,
    robustness_study,
    sample_parameters,
    worst_case_search,
)
from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.models.tracking_loop import closed_loop


def test_parameter_names_are_checked_with_did_you_mean():
    loop = closed_loop()
    with pytest.raises(ConfigError, match="unknown parameter 'mas'; did you mean 'mass'"):
        parse_distributions(["mas=normal(20,2)"], loop)
    with pytest.raises(ConfigError, match="given twice"):
        parse_distributions(["mass=normal(20,2)", "mass=uniform(1,2)"], loop)
    with pytest.raises(ConfigError, match="unknown sampling 'lhd'; did you mean 'lhs'"):
        sample_parameters(loop, parse_distributions(SPECS), 4, "lhd", 0)


def test_a_scale_of_a_zero_nominal_value_is_refused_everywhere():
    """With ``--disturbance none`` the nominal disturbance amplitudes are 0: a scale would
    give every run 0 (a study that varies nothing); a uniform on the same parameter works."""
    loop = LoopSpec(disturbance="none").build()
    match = r"^disturbance_x=scale\(0.8, 1.2\): the nominal disturbance_x of this loop is 0, so a scale varies nothing"
    scale = {"disturbance_x": Distribution("scale", 0.8, 1.2)}
    with pytest.raises(ConfigError, match=match):
        parse_distributions(["disturbance_x=scale(0.8,1.2)"], loop)
    with pytest.raises(ConfigError, match=match):
        sample_parameters(loop, scale, 4, "lhs", 0)
    with pytest.raises(ConfigError, match=match):
        worst_case_search(LoopSpec(disturbance="none"), scale, evaluations=4, duration=0.1)
    p = sample_parameters(loop, {"disturbance_x": Distribution("uniform", 1.0, 5.0)}, 4, "lhs", 0)
    assert np.all(
        (p[:, loop.parameters.index("disturbance_x")] > 1.0)
        & (p[:, loop.parameters.index("disturbance_x")] < 5.0)
    )


def test_designs_follow_their_distributions():
    loop = closed_loop()
    dists = parse_distributions(SPECS, loop)
    for sampling in ("lhs", "sobol", "random"):
        p = sample_parameters(loop, dists, 512, sampling, 7)
        mass = p[:, loop.parameters.index("mass")]
        fr = p[:, loop.parameters.index("friction_theta")]
        dx = p[:, loop.parameters.index("disturbance_x")] / loop.p0[loop.parameters.index("disturbance_x")]
        assert abs(mass.mean() - 20) < 0.3 and abs(mass.std() - 2) < 0.3  # 512 samples: a few σ/√n
        assert fr.min() >= 1.5 and fr.max() <= 2.5 and dx.min() >= 0.8 and dx.max() <= 1.2
        others = np.delete(p, [loop.parameters.index(n) for n in dists], axis=1)
        np.testing.assert_array_equal(
            others, np.delete(np.tile(loop.p0, (512, 1)), [loop.parameters.index(n) for n in dists], axis=1)
        )
    lhs = sample_parameters(loop, {"friction_theta": Distribution("uniform", 0.0, 1.0)}, 10, "lhs", 3)
    u = np.sort(lhs[:, loop.parameters.index("friction_theta")])
    assert np.all(np.floor(u * 10) == np.arange(10))  # one sample per stratum
    np.testing.assert_array_equal(
        sample_parameters(loop, dists, 8, "lhs", 5), sample_parameters(loop, dists, 8, "lhs", 5)
    )
    assert not np.array_equal(
        sample_parameters(loop, dists, 8, "lhs", 5), sample_parameters(loop, dists, 8, "lhs", 6)
    )


def test_sobol_needs_a_power_of_two_runs():
    """Instead of scipy's UserWarning ("balance properties of Sobol' points require n to be a
    power of 2") and an unbalanced design: refused, naming the nearest valid counts."""
    loop = closed_loop()
    dists = parse_distributions(SPECS, loop)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(
            ConfigError, match=r"sampling 'sobol' needs a power of 2 runs .* got 10: use 8 or 16"
        ):
            sample_parameters(loop, dists, 10, "sobol", 0)
        for runs in (1, 2, 16):
            assert sample_parameters(loop, dists, runs, "sobol", 0).shape == (runs, len(loop.p0))


@pytest.mark.parametrize(
    "spec, match",
    [
        (
            "mass=uniform(-30,-10)",
            r"mass=uniform\(-30, -10\) gives values in \[-30, -10\], outside the physical range of mass, \[1e-09, inf\) kg$",
        ),
        ("inertia=uniform(-1,-0.5)", "outside the physical range of inertia"),
        ("mass=uniform(0,1)", r"\[0, 1\], outside"),  # the bound is > 0
        ("mass=scale(-1,2)", r"gives values in \[-20, 40\]"),  # nominal 20
        ("friction_x=uniform(-1,1)", r"friction_x, \[0, inf\) N$"),
        ("ky=loguniform(1e-12,1)", "outside the physical range of ky"),
        ("eso_beta1=uniform(-5,5)", "outside the physical range of eso_beta1"),
        (
            "mass=normal(20,100)",
            r"reaches \[-683, 723\] \(mean ± 7.03 std\), outside the physical range of mass, "
            r"\[1e-09, inf\) kg; use truncnormal\(20,100\)",
        ),
        ("mass=normal(20,3)", r"reaches \[-1.1, 41.1\]"),  # 7.03 std below 20 is < 0
        ("mass=truncnormal(20,2,-5,30)", "the truncation leaves the physical range of mass"),
        ("mass=truncnormal(-20,1)", r"keeps 2.8e-89 of the normal's probability \(less than 0.01\)"),
    ],
)
def test_a_distribution_leaving_the_physical_bounds_is_refused(spec, match):
    """The bounds are the parameter layout's (those a configuration is checked against); an
    impossible sample is never simulated and counted as "diverged"."""
    spec_loop = LoopSpec(reference="line")
    with pytest.raises(ConfigError, match=match):
        parse_distributions([spec], spec_loop.build())
    dists = parse_distributions([spec]) if "truncnormal(20,2,-5" not in spec else None
    if dists is not None:  # the library entries check them too
        with pytest.raises(ConfigError, match="physical range|probability"):
            sample_parameters(spec_loop.build(), dists, 4, "lhs", 0)
        with pytest.raises(ConfigError, match="physical range|probability"):
            robustness_study(spec_loop, dists, runs=2, duration=0.1)
        with pytest.raises(ConfigError, match="physical range|probability"):
            worst_case_search(spec_loop, dists, evaluations=2, duration=0.1)


def test_unbounded_parameters_take_any_distribution():
    loop = LoopSpec(reference="line").build()
    dists = parse_distributions(["disturbance_x=normal(5,100)", "com_offset=uniform(-0.1,0.1)"], loop)
    assert dists["disturbance_x"] == Distribution("normal", 5.0, 100.0)
    assert loop.parameters.signal("disturbance_x").minimum is None


def test_truncnormal_is_truncated_to_the_bounds_and_reported():
    """truncnormal(20,100) on mass is the normal conditioned on mass > 1e-9: every sample is
    positive, the kept probability is Φ(0.2) and the sample mean is the closed form
    μ + σ φ(α)/(1 − Φ(α)), α = (1e-9 − μ)/σ (2048 LHS samples: σ_trunc/√n ≈ 1.4, tolerance 5)."""
    from scipy.stats import norm

    loop = LoopSpec(reference="line").build()
    d = parse_distributions(["mass=truncnormal(20,100)"], loop)["mass"]
    assert (d.low, d.high) == (1e-9, math.inf) and str(d) == "truncnormal(20, 100, 1e-09, inf)"
    assert d.kept_probability() == pytest.approx(norm.cdf(0.2), rel=1e-9)
    mass = sample_parameters(loop, {"mass": d}, 2048, "lhs", 1)[:, loop.parameters.index("mass")]
    alpha = (1e-9 - 20.0) / 100.0
    mean = 20.0 + 100.0 * norm.pdf(alpha) / (1.0 - norm.cdf(alpha))
    assert mass.min() >= 1e-9 and abs(mass.mean() - mean) < 5.0
    explicit = parse_distributions(["mass=truncnormal(20,2,18,21)"], loop)["mass"]
    m = sample_parameters(loop, {"mass": explicit}, 256, "lhs", 1)[:, loop.parameters.index("mass")]
    assert m.min() >= 18.0 and m.max() <= 21.0 and explicit.bounds(20.0) == (18.0, 21.0)
    res = robustness_study(LoopSpec(reference="line"), ["mass=truncnormal(20,10)"], runs=4, duration=0.5)
    s = res.summary()
    assert s["distributions"]["mass"] == "truncnormal(20, 10, 1e-09, inf)"
    assert s["parameter_bounds"] == {"mass": [1e-9, None]}
    assert s["truncated"]["mass"]["kept_probability"] == pytest.approx(norm.cdf(2.0), rel=1e-9)
    assert not res.batch.diverged.any()
    json.dumps(s, default=str)
