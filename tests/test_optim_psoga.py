"""dmeda_ctrl.optim.psoga: the PSO-GA hybrid is PSO plus GA re-breeding of the worst
particles (without the re-breeding: PSO bitwise), it converges on a convex problem, its
options are checked."""

from __future__ import annotations

import numpy as np
import pytest

from dmeda_ctrl.errors import ConfigError
from dmeda_ctrl.optim import optimizer, problem
from dmeda_ctrl.optim.ga import GAOptions
from dmeda_ctrl.optim.pso import PSOOptions
from dmeda_ctrl.optim.psoga import PSOGA, PSOGAOptions


def test_without_rebreeding_it_is_the_plain_swarm_bitwise():
    """replace_fraction = 0: no particle is re-bred, so the run is PSO's, draw for draw."""
    prob = problem("sphere", 4)
    hybrid = optimizer("pso-ga", {"pso": {"particles": 8}, "replace_fraction": 0.0}).minimize(
        prob, 400, seed=3
    )
    plain = optimizer("pso", particles=8).minimize(prob, 400, seed=3)
    np.testing.assert_array_equal(hybrid.x_best, plain.x_best)
    assert hybrid.f_best == plain.f_best and hybrid.evaluations == plain.evaluations == 400
    np.testing.assert_array_equal(hybrid.history, plain.history)


def test_the_hybrid_converges_on_the_sphere_and_repeats_with_its_seed():
    """Sphere in 5-D on [-100, 100]^5, minimum 0 at the origin: 3000 evaluations bring the best
    below 1e-3 (a random point has f ≈ 5·100²/3 ≈ 1.7e4); the re-breeding changes the run."""
    prob = problem("sphere", 5)
    opt = optimizer("pso-ga", {"pso": {"particles": 20}})
    a, b = opt.minimize(prob, 3000, seed=11), opt.minimize(prob, 3000, seed=11)
    assert a.f_best < 1e-3 and a.f_best == pytest.approx(float(np.sum(a.x_best**2)), rel=1e-12, abs=1e-300)
    np.testing.assert_array_equal(a.x_best, b.x_best)
    assert a.algorithm == "pso-ga" and a.evaluations <= 3000
    plain = optimizer("pso", particles=20).minimize(prob, 3000, seed=11)
    assert not np.array_equal(a.x_best, plain.x_best)


def test_nested_options_are_read_from_mappings():
    o = PSOGAOptions(
        pso={"particles": 12, "variant": "inertia"}, ga={"mutation_prob": 0.5}, replace_fraction=0.5
    )
    assert o.pso == PSOOptions(particles=12, variant="inertia") and isinstance(o.ga, GAOptions)
    assert o.ga.mutation_prob == 0.5 and isinstance(optimizer("pso-ga"), PSOGA)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"replace_fraction": 1.5}, r"replace_fraction must be in \[0.0, 1.0\], got 1.5"),
        ({"replace_fraction": -0.1}, "replace_fraction must be in"),
        (
            {"pso": {"particels": 8}},
            "unknown option .particels. in pso-ga pso options; did you mean .particles.",
        ),
        ({"pso": {"particles": 1}}, "particles must be an integer >= 2, got 1"),
    ],
)
def test_bad_options_are_refused(options, match):
    with pytest.raises(ConfigError, match=match):
        optimizer("pso-ga", options)
